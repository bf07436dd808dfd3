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
from pathlib import Path

import pytest
import rclpy
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.parameter import Parameter
from rclpy.parameter_client import AsyncParameterClient

from snakeboard_gaits.drives.remote_bus import read_output

REPO = Path(__file__).resolve().parents[1]
CONFIG = REPO / 'config'
ROBOT_YAML = CONFIG / 'robot.yaml'
BIN = Path(sys.executable).parent            # the venv's bin/, where the console scripts are
DISCOVERY_TIMEOUT = 10.0                     # >= 5 s: a lost first discovery reply costs ~3 s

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
        self._thread = threading.Thread(target=self.executor.spin, daemon=True)
        self._thread.start()
        self._nodes = [self.node]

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

    def call(self, srv_type, name, request=None, timeout=DISCOVERY_TIMEOUT):
        """Call a service (waiting for it first) and return the response."""
        client = self.node.create_client(srv_type, name)
        try:
            if not client.wait_for_service(timeout_sec=timeout):
                raise AssertionError(f'service {name} did not appear within {timeout} s')
            future = client.call_async(request if request is not None else srv_type.Request())
            wait_until(future.done, timeout, what=f'the response of {name}')
            return future.result()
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
        self.executor.shutdown()
        self._thread.join(timeout=5.0)
        for node in self._nodes:
            if hasattr(node, 'close'):
                node.close()
            node.destroy_node()
        rclpy.try_shutdown(context=self.context)


@pytest.fixture
def harness():
    """A :class:`RosHarness` for one test, closed afterwards."""
    ros = RosHarness()
    yield ros
    ros.close()
