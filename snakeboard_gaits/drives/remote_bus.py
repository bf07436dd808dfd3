"""One simulated CAN bus shared by several processes: a python-can-remote server, on loopback only.

python-can's ``virtual`` bus does not cross processes and this machine class has no kernel vcan, so
the simulated robot (launch/sim.launch.py), the cross-process tests and the benchmark run a
python-can-remote server and connect to it with ``interface='remote'``. Its own default is to listen
on every interface: :func:`server_command` always binds 127.0.0.1.
"""
import os
import socket
import subprocess
import sys
import tempfile
import time

LOOPBACK = '127.0.0.1'
DEFAULT_PORT = 54701
# The server logs this (on stderr) once it accepts connections: a launch file starts its clients then.
READY_TEXT = 'Server listening on'


def server_command(port=DEFAULT_PORT, channel='snakeboard', python=sys.executable):
    """The command line of a python-can-remote server sharing one virtual channel on loopback.

    Parameters
    ----------
    port : int
        TCP port on 127.0.0.1.
    channel : str
        Name of the python-can ``virtual`` channel inside the server that every client shares.
    python : str
        Interpreter that has python-can-remote installed (default: this one).

    Returns
    -------
    list of str
    """
    return [python, '-m', 'can_remote', '-i', 'virtual', '-c', str(channel), '-H', LOOPBACK, '-p', str(int(port))]


def channel_url(port=DEFAULT_PORT):
    """The python-can ``channel`` of a client of the server on ``port`` (with ``interface='remote'``)."""
    return f'ws://{LOOPBACK}:{int(port)}/'


def read_output(log):
    """Everything a child process has written to the file ``log`` so far.

    The child writes at the file offset it shares with this process; seek(0) + read() would move it,
    and a write landing in between then overwrites the start of the file (the server's ready line,
    a motor_sim status line). pread leaves the offset alone.
    """
    fd = log.fileno()
    return os.pread(fd, os.fstat(fd).st_size, 0).decode(errors='replace')


def free_port():
    """A TCP port on 127.0.0.1 that nothing listens on now."""
    with socket.socket() as probe:
        probe.bind((LOOPBACK, 0))
        return probe.getsockname()[1]


class RemoteBusServer:
    """A python-can-remote server process on loopback, ready once constructed; a context manager.

    Parameters
    ----------
    port : int, optional
        TCP port (default: a free one).
    channel : str
        The shared virtual channel's name inside the server.
    timeout : float
        Seconds to wait for :data:`READY_TEXT` in the server's output.

    Raises
    ------
    RuntimeError
        If the server exits or does not announce itself within ``timeout`` (its output is quoted).
    """

    def __init__(self, port=None, channel='snakeboard', timeout=10.0):
        self.port = free_port() if port is None else int(port)
        self.url = channel_url(self.port)
        self._log = tempfile.TemporaryFile(mode='w+')
        self.process = subprocess.Popen(server_command(self.port, channel), stdout=self._log,
                                        stderr=subprocess.STDOUT, text=True)
        deadline = time.monotonic() + timeout
        while READY_TEXT not in self.output():
            if self.process.poll() is not None or time.monotonic() > deadline:
                self.close()
                raise RuntimeError(f'python-can-remote server on port {self.port} not ready: {self.output()}')
            time.sleep(0.02)

    def output(self):
        """Everything the server has logged so far."""
        return read_output(self._log)

    def close(self):
        """Terminate the server (killed if it does not exit within 10 s)."""
        if self.process.poll() is None:
            self.process.terminate()
            try:
                self.process.wait(10)
            except subprocess.TimeoutExpired:
                self.process.kill()
                self.process.wait()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
