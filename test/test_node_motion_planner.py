"""The motion planner node over real rclpy, in one process: goals in another frame refused, and the real
chain (a GaitGenerator whose setpoints a stand-in bridge feeds back as joint_states to the PlantSim
twin: full dynamics, motion-capture noise, a centre-link mass the planner's model lacks) driven to a
goal in closed loop, cancelled, and refused by the generator's interlock."""
import math
import subprocess
import sys

import pytest
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PoseStamped
from nav_msgs.msg import Path
from rclpy.node import Node
from rclpy.parameter import Parameter
from sensor_msgs.msg import JointState
from std_srvs.srv import Trigger

from snakeboard_gaits.drives.sim.lockstep import SimClock
from snakeboard_gaits.mechanics.se2 import quaternion_to_yaw
from snakeboard_gaits.nodes.common import DIAGNOSTICS_QOS, JOINT_STATE_QOS, PATH_QOS, SETPOINT_QOS
from snakeboard_gaits.nodes.estimator import Estimator
from snakeboard_gaits.nodes.gait_generator import GaitGenerator
from snakeboard_gaits.nodes.motion_planner import MotionPlanner, goal_message
from snakeboard_gaits.nodes.plant_sim import PlantSim
from snakeboard_gaits.nodes.sim_time import SimulatedTime

from ros_helpers import DISCOVERY_TIMEOUT as DISCOVERY

GOAL = (0.05, 0.0, 0.0)
FEEDBACK_RATE = 100.0          # [Hz] the stand-in bridge's joint_states, as the CAN bridge's feedback
STEP = 0.005                   # [s] simulated time per step: the generator's setpoint period


def overrides(values):
    return [Parameter(name, value=value) for name, value in values.items()]


def planner_status(diagnostics):
    """The values of the newest ``motion_planner: goal`` status, or {}."""
    for array in reversed(list(diagnostics)):
        for status in array.status:
            if status.name == 'motion_planner: goal':
                return {kv.key: kv.value for kv in status.values}
    return {}


def generator_phases(diagnostics):
    return [kv.value for array in list(diagnostics) for status in array.status
            if status.name == 'gait_generator: motion' for kv in status.values if kv.key == 'phase']


class BridgeStandIn(Node):
    """A CAN bridge whose drives track exactly: the newest setpoint is the measured state, published as
    joint_states at the bridge's feedback rate (home before the first setpoint, as drives at rest)."""

    def __init__(self, **kwargs):
        super().__init__('bridge_stand_in', **kwargs)
        self._setpoint = ([0.0, 0.0], [0.0, 0.0])
        self.create_subscription(JointState, 'joint_setpoints', self._on_setpoint, SETPOINT_QOS)
        self._publisher = self.create_publisher(JointState, 'joint_states', JOINT_STATE_QOS)
        self.create_timer(1.0 / FEEDBACK_RATE, self._publish)

    def _on_setpoint(self, msg):
        self._setpoint = (list(msg.position), list(msg.velocity))

    def close(self):
        """Nothing to release."""

    def _publish(self):
        msg = JointState(name=['front_joint', 'rear_joint'], position=self._setpoint[0], velocity=self._setpoint[1])
        msg.header.stamp = self.get_clock().now().to_msg()
        self._publisher.publish(msg)


class Chain:
    """Bridge stand-in, GaitGenerator, PlantSim and/or Estimator, and MotionPlanner on a simulated clock
    (nodes/sim_time.py): time waits for the planner's seconds of identification and planning, as
    separate processes would not need, so the twin sees the joints without gaps however busy the
    machine is. The harness's node (wall clock, its own thread) publishes goals and collects."""

    def __init__(self, harness, generator=None, plant=True, estimator=False, **planner):
        self.harness = harness
        sim = [Parameter('use_sim_time', value=True)]
        context = harness.context
        self.generator = GaitGenerator(context=context, parameter_overrides=sim + overrides(
            {'ramp_time': 0.2, 'require_bridge': False, **(generator or {})}))
        self.plant = PlantSim(context=context, parameter_overrides=sim) if plant else None
        self.planner = MotionPlanner(context=context, parameter_overrides=sim + overrides({'period': 2.0, **planner}))
        self.nodes = [BridgeStandIn(context=context, parameter_overrides=sim), self.generator, self.planner]
        self.nodes += [self.plant] if plant else []
        self.nodes += [Estimator(context=context, parameter_overrides=sim)] if estimator else []
        self.diagnostics = harness.collect(DiagnosticArray, '/diagnostics', DIAGNOSTICS_QOS)
        self.paths = harness.collect(Path, 'planned_path', PATH_QOS)
        self.goals = harness.node.create_publisher(PoseStamped, 'goal_pose', 10)
        clock = SimClock()
        self.time = SimulatedTime(self.nodes, clock, lambda: clock.advance(STEP))
        self.time.start()
        clients = (self.planner._set_client, self.planner._start_client, self.planner._stop_client)
        self.time.until(lambda: all(c.service_is_ready() for c in clients), DISCOVERY, "the generator's services")
        harness.wait_for_subscribers(self.goals)

    def send_goal(self, *goal, frame='odom'):
        """Publish a goal and run the chain until the planner has taken it in."""
        before = self.planner._last_event
        self.goals.publish(goal_message(*goal, frame_id=frame))
        self.time.until(lambda: self.planner._last_event != before, DISCOVERY, 'the goal received')

    def until(self, predicate, timeout, what):
        self.time.until(predicate, timeout, what)

    def call(self, name):
        """Call a Trigger service of the chain while the simulation runs; returns the response."""
        client = self.harness.node.create_client(Trigger, name)
        future = client.call_async(Trigger.Request())
        self.time.until(future.done, DISCOVERY, f'the answer of {name}')
        self.harness.node.destroy_client(client)
        return future.result()

    def state(self):
        return self.planner.state

    def close(self):
        self.time.close()
        for node in self.nodes:
            node.close()
            node.destroy_node()


@pytest.fixture
def chain(harness):
    """``chain(**options)`` makes a :class:`Chain`; each is closed after the test."""
    made = []

    def make(**options):
        made.append(Chain(harness, **options))
        return made[-1]
    yield make
    for item in made:
        item.close()


def test_goal_in_another_frame_or_not_finite_is_refused_and_nothing_moves(harness, chain):
    chain = chain(plant=False)
    setpoints = harness.collect(JointState, 'joint_setpoints', SETPOINT_QOS)
    chain.send_goal(*GOAL, frame='map')
    chain.until(lambda: "frame 'map'" in planner_status(chain.diagnostics).get('last_event', ''), DISCOVERY,
                'the refusal in the diagnostics')
    status = planner_status(chain.diagnostics)
    assert status['state'] == 'idle'
    assert "the planner plans in 'odom'" in status['last_event']
    chain.send_goal(math.nan, 0.0, 0.0)
    assert 'non-finite' in chain.planner._last_event
    chain.time.sleep(1.0)
    assert chain.state() == 'idle' and chain.planner.pursuit is None
    assert not setpoints and not chain.paths            # nothing commanded, nothing planned


def test_closed_loop_drives_the_twin_to_the_goal(harness, chain):
    chain = chain()
    chain.send_goal(*GOAL)
    chain.until(lambda: chain.state() != 'running', 60.0, 'the end of the pursuit')
    true = chain.plant._twin.pose                       # when the planner decided (the board coasts on)
    chain.until(lambda: planner_status(chain.diagnostics).get('state') != 'running', DISCOVERY, 'diagnostics')
    status = planner_status(chain.diagnostics)
    assert status['state'] == 'reached', status
    distance, heading = math.hypot(true[0] - GOAL[0], true[1] - GOAL[1]), abs(true[2] - GOAL[2])
    assert distance <= 0.01 and heading <= 0.05, (true, status)
    assert 1 <= len(chain.planner.pursuit.run.cycles) <= 4, status
    assert status['pose_source'] == 'measured' and 'm0=' in status['model']
    assert chain.paths and all(p.header.frame_id == 'odom' for p in chain.paths)
    end = chain.paths[0].poses[-1].pose                 # the first plan ends at the goal
    assert abs(end.position.x - GOAL[0]) < 1e-6 and abs(end.position.y - GOAL[1]) < 1e-6
    assert abs(quaternion_to_yaw(end.orientation) - GOAL[2]) < 1e-6


def test_cancel_stops_the_generator_and_reports_cancelled(harness, chain):
    chain = chain()
    chain.send_goal(0.1, 0.05, 0.3)
    chain.until(lambda: chain.generator._scheduler.sample(chain.generator._now()).phase == 'gait'
                if chain.generator._scheduler.active else False, 20.0, 'the first cycle in its gait')
    response = chain.call('/motion_planner/cancel')
    assert response.success and 'cancelled' in response.message, response.message
    chain.until(lambda: chain.state() == 'cancelled' and planner_status(chain.diagnostics).get('state') == 'cancelled',
                DISCOVERY, 'diagnostics: cancelled')
    count = len(generator_phases(chain.diagnostics))
    chain.until(lambda: len(generator_phases(chain.diagnostics)) > count, 5.0, "the generator's next diagnostics")
    assert generator_phases(chain.diagnostics)[-1] in ('ramp_out', 'holding')
    assert chain.call('/motion_planner/cancel').message.startswith('no goal to cancel')


def test_a_start_the_interlock_refuses_abandons_the_goal_with_its_reason(harness, chain):
    chain = chain(generator={'require_bridge': True})
    chain.send_goal(*GOAL)
    chain.until(lambda: chain.state() != 'running', 20.0, 'the goal abandoned')
    chain.until(lambda: planner_status(chain.diagnostics).get('state') == 'failed', DISCOVERY, 'diagnostics: failed')
    assert 'no state from the CAN bridge yet' in planner_status(chain.diagnostics)['last_event']
    assert not chain.generator._scheduler.active        # nothing commanded


def test_help_lists_the_parameters():
    result = subprocess.run([sys.executable, '-m', 'snakeboard_gaits.nodes.motion_planner', '--help'],
                            capture_output=True, text=True, timeout=120)
    assert result.returncode == 0, result.stderr
    assert 'goal_pose' in result.stdout and 'pose_timeout' in result.stdout and 'tolerance_heading' in result.stdout


def in_gait(generator):
    scheduler = generator._scheduler
    return scheduler.active and scheduler.sample(generator._now()).phase == 'gait'


def true_error(chain, goal):
    pose = chain.plant._twin.pose
    return math.hypot(pose[0] - goal[0], pose[1] - goal[1]), abs(pose[2] - goal[2])


def test_a_new_goal_while_a_cycle_runs_is_pursued_from_where_it_ends(harness, chain):
    chain = chain()
    chain.send_goal(0.1, 0.05, 0.3)
    chain.until(lambda: in_gait(chain.generator), 20.0, 'the first cycle in its gait')
    second = (0.1, 0.04, 0.15)
    chain.send_goal(*second)
    assert 'pursued from where the current cycle ends' in chain.planner._last_event
    assert chain.state() == 'running' and in_gait(chain.generator)        # the cycle goes on
    chain.until(lambda: chain.state() != 'running', 60.0, 'the end of the pursuit')
    distance, heading = true_error(chain, second)
    run = chain.planner.pursuit.run
    assert chain.state() == 'reached' and tuple(run.goal) == second, chain.planner._last_event
    assert distance <= 0.01 and heading <= 0.05
    assert [p.poses[-1].pose.position.x for p in chain.paths][-1] == pytest.approx(second[0], abs=1e-6)


def test_a_cycle_the_generator_interrupts_abandons_the_goal(harness, chain):
    chain = chain()
    chain.send_goal(0.1, 0.05, 0.3)
    chain.until(lambda: in_gait(chain.generator), 20.0, 'the first cycle in its gait')
    assert chain.call('/gait_generator/stop').success                      # someone else stops it
    chain.until(lambda: chain.state() != 'running', 5.0, 'the interruption noticed')
    assert chain.state() == 'failed'
    event = chain.planner._last_event
    assert 'interrupted the cycle (ramp_out): stopped' in event or 'interrupted the cycle (holding): stopped' in event


def test_without_motion_capture_the_estimators_prediction_is_used(harness, chain):
    chain = chain(plant=False, estimator=True)
    chain.send_goal(*GOAL)
    chain.until(lambda: chain.state() != 'running', 30.0, 'the end of the pursuit')
    chain.until(lambda: planner_status(chain.diagnostics).get('state') != 'running', DISCOVERY, 'diagnostics')
    status = planner_status(chain.diagnostics)
    assert status['state'] == 'reached' and status['pose_source'] == 'predicted', status
    assert 'm0=0,' in status['model']          # not re-identified from the model's own prediction


def test_a_generator_running_a_gait_of_its_own_is_not_taken_over(harness, chain):
    chain = chain(generator={'autostart': True})           # the named gait until stopped, as sim.launch.py
    chain.until(lambda: 'gait' in generator_phases(chain.diagnostics), 10.0, 'the generator in its gait')
    chain.send_goal(*GOAL)
    chain.until(lambda: chain.state() != 'running', 20.0, 'the goal abandoned')
    assert chain.state() == 'failed' and 'runs a gait of its own (gait): stop it first' in chain.planner._last_event
    assert chain.generator.params['phi1'] == '' and chain.generator._gait.name == 'KD_VS_1'    # untouched
