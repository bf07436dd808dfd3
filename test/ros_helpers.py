"""Helpers for topic-level tests: nodes as subprocesses on loopback, a spinning test node, waits.

Importing this module (before rclpy initializes) points Fast DDS at ``fastdds_loopback.xml`` (faster
discovery announcements, nothing else) for this process and every subprocess. DDS stays on loopback:
``test/conftest.py`` sets ``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST`` and a domain id of the run's own.
Never wait with fixed sleeps for discovery: use :func:`wait_until` with the counts below.
"""
import os
import signal
import subprocess
import sys
import tempfile
import threading
import time
import traceback
from pathlib import Path

import pytest
import rclpy
from rclpy.context import Context
from rclpy.exceptions import InvalidHandle
from rclpy.executors import SingleThreadedExecutor
from rclpy.parameter import Parameter
from rclpy.parameter_client import AsyncParameterClient

from snakeboard_gaits.drives.remote_bus import read_output
from snakeboard_gaits.nodes.common import LIFECYCLE_RESULT

REPO = Path(__file__).resolve().parents[1]
CONFIG = REPO / 'config'
ROBOT_YAML = CONFIG / 'robot.yaml'
BIN = Path(sys.executable).parent            # the venv's bin/, where the console scripts are
DISCOVERY_TIMEOUT = 10.0                     # >= 5 s: a lost first discovery reply costs ~3 s
RESEND = 3.0                                 # [s] before a query whose answer got lost is asked again

os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
os.environ.setdefault('FASTRTPS_DEFAULT_PROFILES_FILE', str(Path(__file__).with_name('fastdds_loopback.xml')))


def wait_until(predicate, timeout=DISCOVERY_TIMEOUT, interval=0.005, what='condition'):
    """Poll ``predicate()`` (while executors spin elsewhere) until true; fail after ``timeout`` s."""
    deadline = time.monotonic() + timeout
    while not predicate():
        if time.monotonic() > deadline:
            raise AssertionError(f'timed out after {timeout} s waiting for {what}')
        time.sleep(interval)


class NodeProcess:
    """A console script run as ``<exe> --ros-args --params-file robot.yaml ... -p k:=v`` in a subprocess.

    Output goes to a temporary file (a pipe could fill up and block the node); :meth:`stop` sends a
    signal and returns the exit status and the output.
    """

    def __init__(self, executable, params_files=(), parameters=None, remap=None):
        args = [str(BIN / executable), '--ros-args', '--params-file', str(ROBOT_YAML)]
        for path in params_files:
            args += ['--params-file', str(path)]
        for name, value in (parameters or {}).items():
            args += ['-p', f'{name}:={value}']
        for old, new in (remap or {}).items():
            args += ['-r', f'{old}:={new}']
        self.args = args
        self._output = tempfile.TemporaryFile(mode='w+')
        self.process = subprocess.Popen(args, stdout=self._output, stderr=subprocess.STDOUT, text=True,
                                        env=dict(os.environ))

    def alive(self):
        return self.process.poll() is None

    def output(self):
        return read_output(self._output)

    def stop(self, sig=signal.SIGINT, timeout=10.0):
        """Send ``sig``, wait for the exit; returns ``(returncode, output)`` (killed after ``timeout``)."""
        if self.alive():
            self.process.send_signal(sig)
            try:
                self.process.wait(timeout)
            except subprocess.TimeoutExpired:
                self.process.kill()
                self.process.wait()
        return self.process.returncode, self.output()


class RosHarness:
    """An rclpy context of its own with one test node and a background executor.

    Add more nodes (e.g. the package's node classes, in one executor) with :meth:`add`.
    """

    def __init__(self, name='test_harness'):
        self.context = Context()
        rclpy.init(context=self.context)
        self.node = rclpy.create_node(name, context=self.context)
        # One thread: with rclpy 7.1.6 a MultiThreadedExecutor serving a reliable publisher and its
        # subscriber in the same process was seen to busy-wait holding the GIL, starving the
        # publisher's timer to ~3 ticks/s (a 200 Hz timer, measured); a single thread runs at rate.
        # Upstream: ros2/rclpy#1452, fixed by ros2/rclpy#1547.
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        # Stopped by our own flag, not Executor.shutdown() from this thread: rclpy 7.1.6's shutdown
        # does not wait for the spin (its wait is skipped once _is_shutdown is set) and destroys the
        # wake-up guard under it; a node destroyed right after crashed the interpreter once in CI.
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._spin, daemon=True)
        self._thread.start()
        self._nodes = [self.node]

    def _spin(self):
        while not self._stop.is_set() and self.context.ok():
            try:
                self.executor.spin_once(timeout_sec=0.05)
            except InvalidHandle as error:
                # An entity this test's thread destroyed (a call's client, ...) between the executor's
                # snapshot of the entities and its wait set: the next spin leaves it out. Seen once in
                # CI, the spin thread died of it. Anywhere else (a callback) it is the test's failure.
                if 'add_to_wait_set' not in (frame.name for frame in traceback.extract_tb(error.__traceback__)):
                    raise

    def add(self, node):
        self.executor.add_node(node)
        self._nodes.append(node)
        return node

    def collect(self, msg_type, topic, qos=10):
        """Subscribe to ``topic``; returns the list that receives every message (appended in order)."""
        received = []
        self.node.create_subscription(msg_type, topic, received.append, qos)
        return received

    def wait_for_subscribers(self, publisher, count=1, timeout=DISCOVERY_TIMEOUT):
        wait_until(lambda: publisher.get_subscription_count() >= count, timeout,
                   what=f'{count} subscriber(s) of {publisher.topic_name}')

    def wait_for_publishers(self, topic, count=1, timeout=DISCOVERY_TIMEOUT):
        wait_until(lambda: self.node.count_publishers(topic) >= count, timeout,
                   what=f'{count} publisher(s) of {topic}')

    def call(self, srv_type, name, request=None, timeout=DISCOVERY_TIMEOUT, idempotent=False):
        """Call a service (waiting for it first) and return the response.

        ``idempotent``: ask again every RESEND s until ``timeout`` when no answer comes. Between two
        processes a response is lost if the server's response writer has not yet matched the client's
        reader (rmw_fastrtps waits only briefly for that; seen on a loaded machine); a query may be
        asked again, a command must not.
        """
        client = self.node.create_client(srv_type, name)
        try:
            if not client.wait_for_service(timeout_sec=timeout):
                raise AssertionError(f'service {name} did not appear within {timeout} s')
            request = request if request is not None else srv_type.Request()
            deadline = time.monotonic() + timeout
            while True:
                future = client.call_async(request)
                wait = max(0.0, deadline - time.monotonic())
                try:
                    wait_until(future.done, min(wait, RESEND) if idempotent else wait,
                               what=f'the response of {name}')
                    return future.result()
                except AssertionError:
                    client.remove_pending_request(future)
                    if not idempotent or time.monotonic() >= deadline:
                        raise
        finally:
            self.node.destroy_client(client)

    def set_parameters(self, remote_node, values, timeout=DISCOVERY_TIMEOUT):
        """Set parameters of ``remote_node`` one at a time; returns ``[(successful, reason), ...]``."""
        client = AsyncParameterClient(self.node, remote_node)
        if not client.wait_for_services(timeout_sec=timeout):
            raise AssertionError(f'parameter services of {remote_node} did not appear within {timeout} s')
        results = []
        for name, value in values.items():
            future = client.set_parameters([Parameter(name, value=value)])
            wait_until(future.done, timeout, what=f'setting {name} on {remote_node}')
            result = future.result().results[0]
            results.append((result.successful, result.reason))
        return results

    def close(self):
        """Stop spinning first (nothing may use an entity while it is destroyed), then clean up."""
        self._stop.set()
        self._thread.join(timeout=60.0)
        if self._thread.is_alive():
            # Destroying nodes under a running spin crashes the interpreter (seen once in CI, killing
            # the whole suite): leave them to the process exit and fail this test alone.
            raise AssertionError('the test executor still spins 60 s after the stop; nodes left alive')
        self.executor.shutdown()
        for node in self._nodes:
            if hasattr(node, 'close'):
                node.close()
            node.destroy_node()
        rclpy.try_shutdown(context=self.context)




INSTALL_PREFIX = REPO / 'install' / 'snakeboard_gaits'
LAUNCH_EMULATOR = Path(__file__).with_name('launch_emulator.py')


class EmulatedLaunch:
    """``ros2 launch snakeboard_gaits FILE name:=value ...`` through :mod:`launch_emulator`, in a
    process group of its own, as a terminal runs it; ``prefixes`` are further install prefixes on
    ``AMENT_PREFIX_PATH`` (packages of a full ROS 2 install, stood in for).

    :meth:`ctrl_c` is a terminal's Ctrl-C: SIGINT to the whole group (every node at once), after which
    the emulated launch sends its own SIGINT to each process and escalates as Jazzy's does.
    """

    def __init__(self, file_name, arguments=None, prefixes=()):
        if not (INSTALL_PREFIX / 'lib' / 'snakeboard_gaits').is_dir():
            pytest.skip('install/ not built (run scripts/setup)')
        words = [f'{name}:={value}' for name, value in (arguments or {}).items()]
        ament_prefixes = os.pathsep.join(str(prefix) for prefix in (INSTALL_PREFIX, *prefixes))
        env = dict(os.environ, AMENT_PREFIX_PATH=ament_prefixes, PYTHONUNBUFFERED='1')
        self._output = tempfile.TemporaryFile(mode='w+')
        self.process = subprocess.Popen([sys.executable, str(LAUNCH_EMULATOR), 'snakeboard_gaits', file_name, *words],
                                        stdout=self._output, stderr=subprocess.STDOUT, env=env,
                                        start_new_session=True)

    def output(self):
        return read_output(self._output)

    def alive(self):
        return self.process.poll() is None

    def ctrl_c(self, then=None, delay=0.05, timeout=30.0):
        """SIGINT to the group; ``then`` (a signal) to the group ``delay`` s later; wait for the end.

        Returns the launch's output.
        """
        group = os.getpgid(self.process.pid)
        os.killpg(group, signal.SIGINT)
        if then is not None:
            time.sleep(delay)
            try:
                os.killpg(group, then)
            except ProcessLookupError:
                pass
        try:
            self.process.wait(timeout)
        except subprocess.TimeoutExpired:
            os.killpg(group, signal.SIGKILL)
            self.process.wait()
            raise AssertionError(f'the launch did not end within {timeout} s:\n{self.output()}')
        return self.output()

    def close(self):
        """Kill whatever is left (a failed test), never leaving processes behind."""
        if self.alive():
            try:
                os.killpg(os.getpgid(self.process.pid), signal.SIGKILL)
            except ProcessLookupError:
                pass
            self.process.wait()


def process_reports(output):
    """launch's exit lines: ``{label: 'finished cleanly' | 'died (exit code N)'}``."""
    reports = {}
    for line in output.splitlines():
        if 'process has finished cleanly' in line or 'process has died' in line:
            label = line.split('] [', 1)[1].split(']', 1)[0]
            code = line.split('exit code ', 1)[1].split(',', 1)[0] if 'died' in line else None
            reports[label] = 'finished cleanly' if code is None else f'died (exit code {code})'
    return reports


def lifecycle_set(harness, node, label, timeout=DISCOVERY_TIMEOUT):
    """``ros2 lifecycle set NODE LABEL``: the transition of that label among the available ones.

    Returns ``(success, available_labels)``.
    """
    from lifecycle_msgs.srv import ChangeState, GetAvailableTransitions, GetState
    available = harness.call(GetAvailableTransitions, f'{node}/get_available_transitions', timeout=timeout,
                             idempotent=True)
    labels = [t.transition.label for t in available.available_transitions]
    match = [t for t in available.available_transitions if t.transition.label == label]
    if not match:
        return False, labels
    try:
        return harness.call(ChangeState, f'{node}/change_state', ChangeState.Request(transition=match[0].transition),
                            timeout=timeout).success, labels
    except AssertionError:
        # no answer (a lost response, see RosHarness.call): the state the node is in says
        state = harness.call(GetState, f'{node}/get_state', timeout=timeout, idempotent=True).current_state
        return state.id == LIFECYCLE_RESULT[label], labels


def param_get(harness, node, names, timeout=DISCOVERY_TIMEOUT):
    """``ros2 param get NODE NAME`` for each name: ``{name: value}`` (None where undeclared)."""
    from rcl_interfaces.srv import GetParameters
    from rclpy.parameter import parameter_value_to_python
    request = GetParameters.Request(names=list(names))
    response = harness.call(GetParameters, f'{node}/get_parameters', request, timeout=timeout, idempotent=True)
    return {name: (None if value.type == 0 else parameter_value_to_python(value))
            for name, value in zip(names, response.values)}
