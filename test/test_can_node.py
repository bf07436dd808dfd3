"""Topic-level tests of the can_bridge lifecycle node against simulated controllers (virtual bus).

The node, a test node and the simulated controllers share one process (python-can's virtual bus
does not cross processes; test_can_remote.py does that part).
"""
import itertools
import math
from types import SimpleNamespace

import can
import pytest
import rclpy
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from lifecycle_msgs.msg import State as LifecycleState
from rclpy.context import Context
from rclpy.lifecycle import TransitionCallbackReturn
from rclpy.parameter import Parameter
from sensor_msgs.msg import JointState
from std_srvs.srv import Trigger

from snakeboard_gaits.drives.config import BridgeConfig, load_parameters
from snakeboard_gaits.drives.sim import SimControllers, SimRunner
from snakeboard_gaits.nodes.can_bridge import CanBridgeNode
from snakeboard_gaits.nodes.common import LATCHED_QOS, SETPOINT_QOS

from ros_helpers import ROBOT_YAML, lifecycle_set, wait_until

JOINTS = ['front_joint', 'rear_joint']
_channels = itertools.count()
# Wider watchdog, staleness and heartbeat-loss margins than on the robot: here the bridge, the
# simulated drives and two executors share one interpreter on a loaded 2-core machine, where a thread
# can wait a few hundred ms for the interpreter.
MARGINS = {'can.drive_heartbeat_timeout': 1.0, 'can.feedback_timeout_periods': 100,
           'can.cia402.drive_heartbeat_period': 0.2, 'can.odrive.heartbeat_period': 0.2,
           'can.cia402.sdo_timeout': 2.0, 'can.answer_timeout': 5.0, 'can.enable_timeout': 5.0}


def bridge_parameters(channel, protocol):
    values = {'can_channel': channel, 'protocol': protocol, 'can_interface': 'virtual', **MARGINS}
    return [Parameter(name, value=value) for name, value in values.items()]


@pytest.fixture
def simulated(request):
    """Simulated controllers of the given protocol on a fresh virtual channel: (channel, sims)."""
    protocol = getattr(request, 'param', 'cia402')
    channel = f'node-test-{next(_channels)}'
    params = load_parameters(ROBOT_YAML)
    params.update({'protocol': protocol, 'can_interface': 'virtual', 'can_channel': channel, **MARGINS})
    bus = can.Bus(interface='virtual', channel=channel)
    sims = SimControllers(BridgeConfig.from_parameters(params), bus)
    runner = SimRunner(sims)
    runner.start()
    yield channel, protocol, sims
    runner.stop()
    bus.shutdown()


def bridge_status(diagnostics):
    """The bridge's own DiagnosticStatus of the newest DiagnosticArray, or None."""
    for array in reversed(diagnostics):
        for status in array.status:
            if status.name == 'can_bridge':
                return status
    return None


def wait_for_state(node, state, timeout=10.0):
    try:
        wait_until(lambda: node.core.state.value == state, timeout, what=f'the bridge {state}')
    except AssertionError as error:
        raise AssertionError(f'{error}; events: {node.core.snapshot().events}') from None


def value_of(status, key):
    return next((kv.value for kv in status.values if kv.key == key), None)


@pytest.mark.parametrize('simulated', ['cia402', 'odrive'], indirect=True)
def test_setpoints_in_joint_states_out_estop_recover(harness, simulated):
    channel, protocol, sims = simulated
    node = harness.add(CanBridgeNode(context=harness.context,
                                     parameter_overrides=bridge_parameters(channel, protocol)))
    assert node.trigger_configure() == TransitionCallbackReturn.SUCCESS
    assert node.trigger_activate() == TransitionCallbackReturn.SUCCESS
    states = harness.collect(JointState, 'joint_states')
    diagnostics = harness.collect(DiagnosticArray, '/diagnostics')
    publisher = harness.node.create_publisher(JointState, 'joint_setpoints', SETPOINT_QOS)
    harness.wait_for_subscribers(publisher)
    harness.wait_for_publishers('joint_states')
    wait_for_state(node, 'active')

    # A slow ramp to (0.3, -0.2) rad, streamed as fast as the test thread goes (>= 100 Hz here).
    target = (0.3, -0.2)

    def publish(fraction):
        msg = JointState(name=list(reversed(JOINTS)),
                         position=[target[1] * fraction, target[0] * fraction], velocity=[0.0, 0.0])
        publisher.publish(msg)

    steps = iter(range(10_000))

    def ramp_done():
        k = next(steps)
        publish(min(1.0, k / 200))
        return k > 250 and states and all(abs(p - t) < 0.01 for p, t in zip(states[-1].position, target))
    try:
        wait_until(ramp_done, 20.0, interval=0.005, what='joint_states to reach the setpoint')
    except AssertionError as error:
        raise AssertionError(f'{error}: last {states[-1:]}; events {node.core.snapshot().events}') from None
    assert states[-1].name == JOINTS and len(states[-1].effort) == 2
    assert all(math.isfinite(v) for v in states[-1].velocity)

    publisher.publish(JointState(name=['front_joint', 'elbow'], position=[0.0, 0.0]))
    wait_until(lambda: node.core.counters['setpoints_rejected'] >= 1, 5.0, what='the bad setpoint refused')

    response = harness.call(Trigger, '/can_bridge/estop')
    assert response.success
    wait_until(lambda: all(sims.stopped()), 5.0, what='both motors stopped')
    wait_until(lambda: (s := bridge_status(diagnostics)) is not None and value_of(s, 'state') == 'estop',
               10.0, what='diagnostics reporting the estop')
    assert bridge_status(diagnostics).level == DiagnosticStatus.WARN
    drives = {status.name: status for status in diagnostics[-1].status if status.name != 'can_bridge'}
    assert set(drives) == {'can_bridge: front_joint', 'can_bridge: rear_joint'}
    assert [value_of(drives[f'can_bridge: {j}'], 'node_id') for j in JOINTS] == ['1', '2']
    assert all(float(value_of(d, 'feedback_age_ms')) < 1000 for d in drives.values())
    assert float(value_of(bridge_status(diagnostics), 'frames_per_s')) > 0

    response = harness.call(Trigger, '/can_bridge/recover')
    assert response.success, response.message
    wait_for_state(node, 'active')
    assert not any(sims.stopped())
    zero = harness.call(Trigger, '/can_bridge/zero')
    assert not zero.success and 'disabled' in zero.message

    # The bridge loop thread dies: the diagnostics timer notices, faults (both stop) and restarts it.
    dead = node.runner
    dead.stop()
    wait_until(lambda: node.runner is not dead and node.runner.is_alive(), 5.0, what='a new loop thread')
    assert node.core.state.value == 'fault' and 'thread died' in node.core.reason
    wait_until(lambda: all(sims.stopped()), 5.0, what='both motors stopped after the loop died')
    wait_until(lambda: node.core.bus_ok, 5.0, what='the bus reopened')
    assert harness.call(Trigger, '/can_bridge/recover').success
    wait_for_state(node, 'active')

    # As `ros2 lifecycle set` does: the transition runs in the node's executor, not beside its spin
    # (a cleanup in this thread once destroyed publishers under the executor's wait set)
    assert lifecycle_set(harness, '/can_bridge', 'deactivate')[0]
    wait_until(lambda: all(sims.stopped()), 5.0, what='both motors disabled by deactivate')
    assert lifecycle_set(harness, '/can_bridge', 'cleanup')[0]
    assert node.core is None


def test_configure_fails_and_names_the_missing_controller(harness):
    """No controller on the bus: configure fails within the answer timeout, the node stays
    unconfigured and the services say so."""
    channel = f'node-test-empty-{next(_channels)}'
    params = bridge_parameters(channel, 'cia402') + [Parameter('can.cia402.sdo_timeout', value=0.05)]
    node = harness.add(CanBridgeNode(context=harness.context, parameter_overrides=params))
    assert node.trigger_configure() == TransitionCallbackReturn.FAILURE
    assert node.core is None
    assert node._state_machine.current_state[0] == LifecycleState.PRIMARY_STATE_UNCONFIGURED
    response = harness.call(Trigger, '/can_bridge/estop')
    assert not response.success and 'not configured' in response.message


def test_bad_parameters_refuse_configure(harness):
    params = [Parameter('protocol', value='ethercat'), Parameter('can_interface', value='virtual')]
    node = harness.add(CanBridgeNode(context=harness.context, parameter_overrides=params))
    assert node.trigger_configure() == TransitionCallbackReturn.FAILURE
    assert node.core is None


def test_bus_parameters_come_from_robot_yaml_and_the_command_line():
    """The issue's flat names: robot.yaml sets them for every node, ``-p name:=value`` overrides."""
    context = Context()
    rclpy.init(context=context, args=['--ros-args', '--params-file', str(ROBOT_YAML), '-p', 'protocol:=odrive',
                                      '-p', 'can_interface:=remote', '-p', 'can_channel:=ws://127.0.0.1:1/'])
    try:
        node = CanBridgeNode(context=context)
        values = {name: node.get_parameter(name).value
                  for name in ('protocol', 'can_interface', 'can_channel', 'can_bitrate', 'can_node_ids',
                               'can.control_rate', 'autostart')}
        node.destroy_node()
    finally:
        rclpy.shutdown(context=context)
    from_file = load_parameters(ROBOT_YAML)
    assert values == {'protocol': 'odrive', 'can_interface': 'remote', 'can_channel': 'ws://127.0.0.1:1/',
                      'can_bitrate': from_file['can_bitrate'], 'can_node_ids': list(from_file['can_node_ids']),
                      'can.control_rate': from_file['can.control_rate'], 'autostart': False}


def test_state_topic_is_latched_and_names_each_change_and_its_reason(harness, simulated):
    """~/state: what the generator's interlock and an operator read. A late subscriber gets the newest
    state (latched); a fault says which drive and why, at ERROR, and is logged once."""
    channel, protocol, sims = simulated
    node = harness.add(CanBridgeNode(context=harness.context,
                                     parameter_overrides=bridge_parameters(channel, protocol)))
    early = harness.collect(DiagnosticStatus, '/can_bridge/state', LATCHED_QOS)
    wait_until(lambda: early, 10.0, what='the unconfigured state')
    assert value_of(early[-1], 'state') == 'unconfigured' and value_of(early[-1], 'enabled') == 'false'
    assert node.trigger_configure() == TransitionCallbackReturn.SUCCESS
    assert node.trigger_activate() == TransitionCallbackReturn.SUCCESS
    wait_for_state(node, 'active')
    wait_until(lambda: value_of(early[-1], 'state') == 'active', 5.0, what='active on ~/state')
    assert value_of(early[-1], 'enabled') == 'true' and early[-1].level == DiagnosticStatus.OK
    assert {value_of(early[-1], f'{j}.state') for j in JOINTS} <= {'operation enabled', 'CLOSED_LOOP_CONTROL'}

    late = harness.collect(DiagnosticStatus, '/can_bridge/state', LATCHED_QOS)
    wait_until(lambda: late, 10.0, what='the latched state for a late subscriber')
    assert value_of(late[0], 'state') == 'active'

    sims.inject('silent', 'rear_joint')
    wait_until(lambda: value_of(early[-1], 'state') == 'fault', 10.0, what='the fault on ~/state')
    fault = early[-1]
    assert fault.level == DiagnosticStatus.ERROR and value_of(fault, 'enabled') == 'false'
    assert 'rear_joint' in fault.message and 'stale' in fault.message, fault.message
    assert int(value_of(fault, 'since_ns')) <= node.get_clock().now().nanoseconds
    faults = [s for s in early if value_of(s, 'state') == 'fault']
    assert len(faults) == 1, [s.message for s in faults]


def test_joint_states_are_stamped_at_the_measurement_and_sent_once_every_drive_answered(harness):
    # The snapshot is taken 4 ms after the older feedback arrived: the stamp is that receive time, not
    # the time of publishing (against motion capture a lag of the joints). A message goes out only once
    # both drives have answered since the last one: the same measurement is not published twice (the
    # estimator would hold a repeated stamp as an outlier), nor one whose stamp is a drive's old answer
    # while the other joint moved on (over the relay: 18 us apart, 56 rad/s to whoever integrates it).
    node = harness.add(CanBridgeNode(context=harness.context))
    sent = []

    def snapshot(feedback_stamps, position):
        return SimpleNamespace(have_feedback=True, stamp=10.0, measured_at=min(feedback_stamps),
                               feedback_stamps=feedback_stamps, names=tuple(JOINTS), position=position,
                               velocity=(0.0, 0.0), effort=(0.0, 0.0))
    snaps = iter([snapshot((9.996, 9.997), (0.1, -0.2)), snapshot((9.996, 9.997), (0.1, -0.2)),
                  snapshot((9.998, 9.997), (0.11, -0.2)), snapshot((9.998, 9.999), (0.11, -0.21))])
    node.core, node.joint_states = SimpleNamespace(snapshot=lambda: next(snaps)), SimpleNamespace(publish=sent.append)
    try:
        before = node.get_clock().now().nanoseconds
        for _ in range(4):
            node._publish_joint_states()
        after = node.get_clock().now().nanoseconds
    finally:
        node.core = node.joint_states = None
    assert [list(m.position) for m in sent] == [[0.1, -0.2], [0.11, -0.21]]
    stamps = [m.header.stamp.sec * 10**9 + m.header.stamp.nanosec for m in sent]
    assert before - 4_000_000 <= stamps[0] <= after - 4_000_000
    assert before - 2_000_000 <= stamps[1] <= after - 2_000_000
