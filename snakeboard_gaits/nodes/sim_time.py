"""Time for a chain of nodes in one process: the wall clock, or a simulated clock this process owns.

- :class:`WallTime`: the executor spins in a thread of its own; waiting polls the wall clock.
- :class:`SimulatedTime`: the nodes run with ``use_sim_time``. Each step runs the messages delivered
  since the last one, advances the simulation by one period (the CAN bridge core and the simulated
  controllers in lockstep), publishes ``/clock`` and runs every callback that has become ready. Time
  waits for the callbacks, so nothing falls behind however busy the machine is, and the chain runs
  as fast as the machine allows (or at a chosen real-time factor).

Both offer ``start``, ``until(predicate, timeout, what)``, ``sleep(seconds)`` and ``close``;
:class:`SimulatedTime` also ``elapsed`` (wall and simulated seconds).
"""
import threading
import time

from rclpy.executors import ShutdownException, SingleThreadedExecutor, TimeoutException
from rclpy.task import Future
from rosgraph_msgs.msg import Clock

# The wait that ends a step lasts this long [s], letting DDS's delivery threads run. Deliveries
# within the process take 0.2-1 ms, so most messages of a step's last callbacks arrive after it: the
# next step runs them first, before the simulation moves (waiting 1 ms instead halved the speed).
SETTLE = 0.0002
POLL = 0.02


class SteppedExecutor(SingleThreadedExecutor):
    """A single-threaded executor that can run everything that is ready, then return."""

    def run_ready(self, settle=SETTLE):
        """Run callbacks until none becomes ready within ``settle`` seconds; return how many ran."""
        count, wakes = 0, 0
        while True:
            try:
                handler, _, _ = self.wait_for_ready_callbacks(timeout_sec=settle)
            except TimeoutException:
                # A ROS-time timer made due by /clock may not be reported by the waits that follow
                # until something wakes the executor (rclpy 7.1.6, several nodes with timers: the
                # timers fired a step late, the simulation already a step ahead of their time).
                wakes += 1
                if wakes > 2 or not any(timer.is_ready() for node in self.get_nodes() for timer in node.timers):
                    return count
                self.wake()
                continue
            except ShutdownException:
                return count
            handler()
            if handler.exception() is not None:
                raise handler.exception()
            count += 1
            wakes = 0


def _single_thread_executor(nodes, executor_class):
    # One thread: rclpy 7.1.6's MultiThreadedExecutor busy-waits with a reliable publisher and its
    # subscriber in one process, starving the timers (see test/ros_helpers.py).
    executor = executor_class(context=nodes[0].context)
    for node in nodes:
        executor.add_node(node)
    return executor


class WallTime:
    """The nodes on the wall clock, spun by one executor in a thread of its own."""

    def __init__(self, nodes):
        self.executor = _single_thread_executor(nodes, SingleThreadedExecutor)
        self._done = Future()
        self._spinner = None

    def start(self):
        """Start spinning."""
        # Spinning until a future completes lets close() end the spin before the executor shuts down.
        self._spinner = threading.Thread(target=self.executor.spin_until_future_complete,
                                         args=(self._done,), daemon=True)
        self._spinner.start()

    def until(self, predicate, timeout, what):
        """Wait until ``predicate()``; TimeoutError naming ``what`` after ``timeout`` seconds."""
        deadline = time.monotonic() + timeout
        while not predicate():
            if time.monotonic() > deadline:
                raise TimeoutError(f'timed out after {timeout:g} s waiting for {what}')
            time.sleep(POLL)

    def sleep(self, seconds):
        """Let the chain run for ``seconds``."""
        time.sleep(seconds)
    def close(self):
        """End the spin (callbacks finish first), then shut the executor down."""
        if self._spinner is not None:
            self._done.set_result(True)
            self._spinner.join(timeout=10.0)
        self.executor.shutdown()


class SimulatedTime:
    """The nodes on a simulated clock that moves one ``step()`` at a time, when they are done.

    Parameters
    ----------
    nodes : list of rclpy.node.Node
        Every node of the chain, all with ``use_sim_time``; ``/clock`` is published by the first.
    clock : snakeboard_gaits.drives.sim.lockstep.SimClock
        The simulation's clock [s from the start]; ``/clock`` is ``epoch_ns`` plus its time.
    step : callable
        Advances the simulation (and ``clock``) by one period.
    real_time_factor : float
        Simulated seconds per wall second at most; 0 runs as fast as the machine allows.
    epoch_ns : int, optional
        ROS time of the simulation's start [ns]; default the wall clock's now, to a millisecond.
    """

    def __init__(self, nodes, clock, step, real_time_factor=0.0, epoch_ns=None):
        if not real_time_factor >= 0.0:
            raise ValueError(f'real-time factor must be >= 0, got {real_time_factor}')
        self.nodes = list(nodes)
        self.executor = _single_thread_executor(self.nodes, SteppedExecutor)
        self.clock, self.step, self.real_time_factor = clock, step, real_time_factor
        self.epoch_ns = time.time_ns() // 1_000_000 * 1_000_000 if epoch_ns is None else int(epoch_ns)
        self._publisher = self.nodes[0].create_publisher(Clock, '/clock', 10)
        self._msg = Clock()
        self._start = None                  # (wall, simulated) time of the first step
        self.steps = 0

    def now_ns(self):
        """The simulated ROS time [ns]."""
        return self.epoch_ns + round(self.clock.now * 1e9)

    def _publish_clock(self):
        self._msg.clock.sec, self._msg.clock.nanosec = divmod(self.now_ns(), 1_000_000_000)
        self._publisher.publish(self._msg)

    def start(self, timeout=10.0):
        """Publish the start time until every node's clock has it (the /clock subscriptions match)."""
        deadline = time.monotonic() + timeout
        while not all(node.get_clock().now().nanoseconds >= self.epoch_ns for node in self.nodes):
            if time.monotonic() > deadline:
                raise TimeoutError(f'the nodes did not receive /clock within {timeout:g} s')
            self._publish_clock()
            self.executor.run_ready(POLL)
        self._start = (time.monotonic(), self.clock.now)

    def advance(self):
        """One step: the simulation moves, /clock follows, every callback that became ready runs."""
        self.executor.run_ready(0.0)        # what arrived after the last step's final wait
        self.step()
        self._publish_clock()
        self.executor.run_ready()
        self.steps += 1
        if self.real_time_factor > 0.0:
            wall0, sim0 = self._start
            ahead = wall0 + (self.clock.now - sim0) / self.real_time_factor - time.monotonic()
            if ahead > 0.0:
                time.sleep(ahead)

    def elapsed(self):
        """(wall, simulated) seconds since :meth:`start`."""
        wall0, sim0 = self._start
        return time.monotonic() - wall0, self.clock.now - sim0

    def until(self, predicate, timeout, what):
        """Step until ``predicate()``; TimeoutError naming ``what`` once ``timeout`` seconds have passed
        on both clocks (some waits, like DDS discovery, take wall time however fast the simulation)."""
        wall0, sim0 = time.monotonic(), self.clock.now
        while not predicate():
            if self.clock.now - sim0 > timeout and time.monotonic() - wall0 > timeout:
                raise TimeoutError(f'timed out after {timeout:g} s waiting for {what}')
            self.advance()

    def sleep(self, seconds):
        """Let the chain run for ``seconds`` of simulated time."""
        end = self.clock.now + seconds
        while self.clock.now < end:
            self.advance()

    def close(self):
        """Shut the executor down (nothing spins between steps)."""
        self.executor.shutdown()
