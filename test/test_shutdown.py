"""Stop requests and a stuck process's stacks.

A stop request during a node's start-up (seconds of numba compiling when its cache is cold, minutes
under load) ends the process at once with status 0, as launch expects within its 5 s before SIGTERM;
a node whose start-up has enabled drives (the CAN bridge's autostart) finishes it and goes through
its close() instead. Each case runs a node in a process of its own, started as a console script is.
SIGUSR1 prints every thread's stack of a console script and changes nothing else."""
import signal
import subprocess
import sys
import textwrap
import time

import pytest

from ros_helpers import BIN

NODE = textwrap.dedent('''
    import sys, time
    from rclpy.node import Node
    from snakeboard_gaits import shutdown
    from snakeboard_gaits.nodes.common import run

    class SlowStart(Node):
        """A node whose constructor takes {start} s."""
        PARAMETERS = []

        def __init__(self):
            super().__init__('slow_start')
            if {holds_drives}:
                shutdown.end_abortable()
            print('constructing', flush=True)
            deadline = time.monotonic() + {start}
            while time.monotonic() < deadline:
                sum(range(1000))        # Python work, as numba's compiler mostly is
            print('constructed', flush=True)

        def close(self):
            print('closed', flush=True)

    try:
        sys.exit(run(SlowStart, ['slow_start']))
    finally:
        shutdown.ignore_from_now_on()       # as snakeboard_gaits.console does
''')


def start_node(start, holds_drives=False):
    process = subprocess.Popen([sys.executable, '-c', NODE.format(start=start, holds_drives=holds_drives)],
                               stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    assert process.stdout.readline().strip() == 'constructing'
    return process


@pytest.mark.processes
@pytest.mark.parametrize('signals', [(signal.SIGINT,), (signal.SIGTERM,), (signal.SIGINT, signal.SIGINT)],
                         ids=['SIGINT', 'SIGTERM', 'SIGINT twice 50 ms apart'])
def test_a_stop_request_during_start_up_ends_the_node_at_once_with_status_0(signals):
    process = start_node(start=60.0)
    sent = time.monotonic()
    for k, sig in enumerate(signals):
        if k:
            time.sleep(0.05)
        process.send_signal(sig)
    output = process.communicate(timeout=30)[0]
    took = time.monotonic() - sent
    assert process.returncode == 0, output
    assert took < 5.0, (took, output)                 # launch's SIGTERM comes 5 s after its SIGINT
    assert f'stopped on request ({signal.Signals(signals[0]).name}' in output, output
    assert 'Traceback' not in output and 'constructed' not in output and 'closed' not in output, output


@pytest.mark.processes
def test_a_start_up_that_holds_drives_finishes_and_closes_on_a_stop_request():
    process = start_node(start=1.0, holds_drives=True)
    process.send_signal(signal.SIGINT)
    output = process.communicate(timeout=30)[0]
    assert process.returncode == 0, output
    assert output.index('constructed') < output.index('closed'), output
    assert 'stopped on request (SIGINT)' in output and 'Traceback' not in output, output


@pytest.mark.processes
def test_sigusr1_prints_the_stacks_of_a_console_script_and_it_runs_on():
    process = subprocess.Popen([str(BIN / 'can_remote_server'), '--port', '0'], stdout=subprocess.PIPE,
                               stderr=subprocess.STDOUT, text=True)
    try:
        assert 'listening on 127.0.0.1' in process.stdout.readline()
        process.send_signal(signal.SIGUSR1)
        time.sleep(0.5)
        assert process.poll() is None
        process.send_signal(signal.SIGINT)
        output = process.communicate(timeout=30)[0]
    finally:
        process.kill()
    assert process.returncode == 0, output
    assert 'most recent call first' in output and 'remote_bus.py", line' in output, output
