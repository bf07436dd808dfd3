"""Simulated time for the one-process chain: timers fire on the simulated clock at their exact
times with the simulation at that time, every message follows in order, nothing is lost however slow
the callbacks, a chosen real-time factor is an upper bound, and waits end with an error naming what
they waited for."""
import time

import pytest
import rclpy
from rclpy.context import Context
from rclpy.parameter import Parameter
from std_msgs.msg import Int64

from snakeboard_gaits.drives.sim.lockstep import SimClock
from snakeboard_gaits.nodes.sim_time import SimulatedTime

STEP = 0.005
EPOCH_NS = 1_700_000_000_000_000_000


class Chain:
    """A driver node, a 100 Hz timer node publishing its clock, a subscriber recording (stamp, now),
    and four more nodes with timers (with several timer nodes rclpy 7.1.6 reports some due timers
    only a step late, unless the executor is woken)."""

    def __init__(self, context, callback_cost=0.0, timer_period=0.01):
        sim = [Parameter('use_sim_time', value=True)]
        self.driver = rclpy.create_node('sim_driver', context=context, parameter_overrides=sim)
        self.talker = rclpy.create_node('talker', context=context, parameter_overrides=sim)
        self.listener = rclpy.create_node('listener', context=context, parameter_overrides=sim)
        self.fired, self.heard = [], []
        self.behind = set()                 # simulation time minus node time when the timer fires
        publisher = self.talker.create_publisher(Int64, 'stamps', 1000)

        def tick():
            now = self.talker.get_clock().now().nanoseconds
            self.fired.append(now)
            self.behind.add(EPOCH_NS + round(self.clock.now * 1e9) - now)
            time.sleep(callback_cost)
            publisher.publish(Int64(data=now))
        self.talker.create_timer(timer_period, tick)
        self.listener.create_subscription(
            Int64, 'stamps', lambda msg: self.heard.append((msg.data, self.listener.get_clock().now().nanoseconds)),
            1000)
        self.others = [rclpy.create_node(f'ticker_{k}', context=context, parameter_overrides=sim) for k in range(4)]
        for k, node in enumerate(self.others):
            node.create_timer(STEP * (1 + k % 2), lambda node=node: self.behind.add(
                EPOCH_NS + round(self.clock.now * 1e9) - node.get_clock().now().nanoseconds))
        self.clock = SimClock()
        self.steps = 0

    def step(self):
        self.clock.advance(STEP)
        self.steps += 1

    def nodes(self):
        return [self.driver, self.talker, self.listener, *self.others]


@pytest.fixture
def context():
    context = Context()
    rclpy.init(context=context)
    yield context
    rclpy.try_shutdown(context=context)


def make_time(chain, **kwargs):
    sim = SimulatedTime(chain.nodes(), chain.clock, chain.step, epoch_ns=EPOCH_NS, **kwargs)
    sim.start()
    return sim


def run_for(chain, seconds):
    """Run the chain for ``seconds`` of simulated time; the stamps fired by then, all of them heard."""
    sim = make_time(chain)
    sim.sleep(seconds)
    fired = list(chain.fired)
    sim.until(lambda: len(chain.heard) >= len(fired), 1.0, 'the last messages')
    sim.close()
    return fired


def test_timers_fire_at_their_simulated_times_and_every_message_follows_in_order(context):
    chain = Chain(context)
    fired = run_for(chain, 1.01)
    # The timer fires at its due times on the simulated clock, from the start every 10 ms to the
    # 1.01 s reached, none late, missed or twice.
    assert fired == [EPOCH_NS + 10_000_000 * k for k in range(102)]
    # ... while the simulation is at that time too, not a step ahead.
    assert chain.behind == {0}
    # Every message arrives, in order, on the step grid (in which step depends on DDS's delivery
    # threads: measured, the one published or the next).
    assert [stamp for stamp, _ in chain.heard][:len(fired)] == fired
    assert all((now - stamp) % 5_000_000 == 0 for stamp, now in chain.heard)


def test_time_waits_for_slow_callbacks(context):
    # A callback ten times slower than real time loses nothing: time moves when it is done.
    chain = Chain(context, callback_cost=0.02, timer_period=0.002)
    fired = run_for(chain, 0.2)
    # A 2 ms timer on 5 ms steps fires once per step from the start (rcl timers skip missed
    # periods, as on a busy robot), always at its step's time, and every message arrives.
    assert fired == [EPOCH_NS + 5_000_000 * k for k in range(41)]
    assert [stamp for stamp, _ in chain.heard][:len(fired)] == fired


def test_real_time_factor_is_an_upper_bound(context):
    chain = Chain(context)
    sim = make_time(chain, real_time_factor=2.0)
    sim.sleep(0.5)
    wall, simulated = sim.elapsed()
    sim.close()
    assert simulated == pytest.approx(0.5) and wall >= simulated / 2.0


def test_waits_end_with_an_error_naming_what_they_waited_for(context):
    chain = Chain(context)
    sim = make_time(chain)
    with pytest.raises(TimeoutError, match='the impossible'):
        sim.until(lambda: False, 0.1, 'the impossible')
    wall, simulated = sim.elapsed()
    sim.close()
    # Both clocks passed the timeout (discovery and the like take wall time however fast the steps).
    assert simulated > 0.1 and wall > 0.1
    with pytest.raises(ValueError, match='real-time factor'):
        SimulatedTime(chain.nodes(), chain.clock, chain.step, real_time_factor=-1.0)
