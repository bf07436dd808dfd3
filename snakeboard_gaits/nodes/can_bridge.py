"""can_bridge: the lifecycle node between joint setpoints and the two motor controllers on CAN.

A thin shell over :class:`snakeboard_gaits.drives.bridge_core.BridgeCore`, whose real-time loop runs
in its own thread (:class:`BridgeRunner`); ROS callbacks only hand values over.

- configure: open the bus (``can_interface``, ``can_channel``, ``can_bitrate``) and check that both
  controllers answer within ``can.answer_timeout`` (CiA 402: SDO configuration); otherwise stay
  unconfigured and log which one is missing. This transition waits (bounded) for the answers;
  nothing else does: the control loop has its own thread.
- activate: clear faults, enable, hold the measured position; deactivate: disable; cleanup: close.
- ``joint_setpoints`` (sensor_msgs/JointState, matched by name) in; ``joint_states`` (position,
  velocity, effort from current) at ``can.feedback_rate`` and ``/diagnostics`` out;
  ``~/estop``, ``~/recover``, ``~/zero`` (std_srvs/Trigger).
- ``~/state`` (diagnostic_msgs/DiagnosticStatus, latched): the bridge's state whenever it changes —
  ``values`` ``state``, ``enabled`` (``true`` while setpoints are followed), ``since_ns``, each drive's
  state and fault; ``message`` the reason. Each change is also logged once (ERROR for a fault). The
  gait generator starts only while ``enabled`` is true.
- SIGINT / SIGTERM: both drives are disabled before the process exits.
"""
import gc
import sys
import time

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from rcl_interfaces.msg import ParameterDescriptor
from rclpy.duration import Duration
from rclpy.lifecycle import LifecycleNode, TransitionCallbackReturn
from sensor_msgs.msg import JointState

from snakeboard_gaits import shutdown
from snakeboard_gaits.drives.bridge_core import (ENABLED_STATES, Bridge, BridgeCore, BridgeRunner, SetpointRejected,
                                                 State)
from snakeboard_gaits.drives.config import DEFAULTS, BridgeConfig
from snakeboard_gaits.drives.interface import DriveNotAnswering
from snakeboard_gaits.nodes.common import (DIAGNOSTICS_QOS, JOINT_STATE_QOS, LATCHED_QOS, SETPOINT_QOS, Param,
                                           diagnostic_status, forward_library_logging, publish_diagnostics, run,
                                           trigger_service)

DIAGNOSTICS_PERIOD = 0.5
STATE_POLL_PERIOD = 0.02    # how soon a change of the core's state reaches ~/state [s]
UNCONFIGURED = 'unconfigured'
LEVEL_OF_STATE = {State.CLOSED: DiagnosticStatus.WARN, State.INACTIVE: DiagnosticStatus.OK,
                  State.RECOVERING: DiagnosticStatus.OK, State.ENABLING: DiagnosticStatus.OK,
                  State.ACTIVE: DiagnosticStatus.OK, State.HOLD: DiagnosticStatus.WARN,
                  State.TIMED_OUT: DiagnosticStatus.WARN, State.ESTOP: DiagnosticStatus.WARN,
                  State.FAULT: DiagnosticStatus.ERROR, State.STOPPING: DiagnosticStatus.OK}


class CanBridgeNode(LifecycleNode):
    """Lifecycle node bridging joint setpoints to the CiA 402 or ODrive controllers on CAN.

    Parameters
    ----------
    core_clock : callable
        Monotonic time [s] of the bridge core: the wall clock on the robot, the simulation's clock
        when a simulation steps the loop.
    loop : callable
        ``loop(core)`` -> the object that runs the core's loop (``start``, ``stop``, ``is_alive``):
        :class:`BridgeRunner`'s real-time thread, or a simulation's
        :class:`~snakeboard_gaits.drives.sim.lockstep.SteppedLoop`.
    **kwargs
        Passed to :class:`rclpy.lifecycle.LifecycleNode`.
    """

    PARAMETERS = [Param('autostart', False, 'configure and activate at start-up (simulated robot)')] + [
        Param(name, default, 'see config/robot.yaml') for name, default in DEFAULTS.items()]

    def __init__(self, core_clock=time.monotonic, loop=BridgeRunner, **kwargs):
        super().__init__('can_bridge', **kwargs)
        self._core_clock, self._loop = core_clock, loop
        for param in self.PARAMETERS:
            self.declare_parameter(param.name, param.default,
                                   ParameterDescriptor(description=param.description, dynamic_typing=True))
        self.core = None
        self.runner = None
        self.joint_states = None
        self.diagnostics = None
        self._active_timers = []    # not `_timers`: rclpy 7.1.6 keeps the node's own timer list under that name
        self._undo_logging = forward_library_logging(self, 'snakeboard_gaits.drives')
        self._state_publisher = self.create_publisher(DiagnosticStatus, '~/state', LATCHED_QOS)
        self._published_change = None
        self._published_stamps = ()            # feedback_stamps of the latest joint_states (this core's)
        self._unconfigured('not configured yet', DiagnosticStatus.WARN)
        self.create_timer(STATE_POLL_PERIOD, self._publish_state_if_changed)
        self.create_subscription(JointState, 'joint_setpoints', self._on_setpoint, SETPOINT_QOS)
        trigger_service(self, '~/estop', self._with_core(lambda core: core.estop()))
        trigger_service(self, '~/recover', self._with_core(lambda core: Bridge(core, self.runner).enable('recover')))
        trigger_service(self, '~/zero', self._with_core(lambda core: core.zero()))
        if self.get_parameter('autostart').value:
            shutdown.end_abortable()        # the drives get enabled: a stop must go through close()
            try:
                if self.trigger_configure() == TransitionCallbackReturn.SUCCESS:
                    self.trigger_activate()
            except Exception:
                # e.g. a stop request shut the context down meanwhile: this node is never closed
                self._release()
                raise

    # ---- lifecycle --------------------------------------------------------------------------------

    def on_configure(self, state):
        names = list(DEFAULTS)
        values = {name: self.get_parameter(name).value for name in names}
        try:
            config = BridgeConfig.from_parameters(values)
        except (ValueError, TypeError) as error:
            return self._configure_failed(f'configuration refused: {error}')
        core = BridgeCore(config, self._core_clock)
        try:
            core.open()
        except Exception as error:  # noqa: BLE001 - python-can backends raise many types
            return self._configure_failed(f'cannot open CAN bus {config.bus}: {error}')
        runner = self._loop(core)
        runner.start()
        try:
            Bridge(core, runner).configure()
        except DriveNotAnswering as error:
            runner.stop()
            core.close()
            return self._configure_failed(f'staying unconfigured: {error}')
        self.core, self.runner, self._published_stamps = core, runner, ()
        self.joint_states = self.create_lifecycle_publisher(JointState, 'joint_states', JOINT_STATE_QOS)
        self.diagnostics = self.create_lifecycle_publisher(DiagnosticArray, '/diagnostics', DIAGNOSTICS_QOS)
        self._active_timers = [self.create_timer(config.feedback_period, self._publish_joint_states),
                        self.create_timer(DIAGNOSTICS_PERIOD, self._publish_diagnostics)]
        self.get_logger().info(f'{config.protocol} drives {config.node_ids} answer on {config.bus}')
        # Process-wide, for the control loop's thread (measured: benchmarks/bench_bridge_loop.py)
        sys.setswitchinterval(config.switch_interval)
        if config.gc_freeze:
            gc.freeze()
        return TransitionCallbackReturn.SUCCESS

    def on_activate(self, state):
        # Succeeds only with both drives enabled (else back to inactive, the reason logged): a bridge
        # that faults while enabling must not look active to the operator.
        ok, message = Bridge(self.core, self.runner).enable('activate')
        if not ok:
            # the core stays as it failed (e.g. fault: drives stopped, the reason on ~/state)
            self.get_logger().error(f'activate failed: {message}')
            return TransitionCallbackReturn.FAILURE
        self.get_logger().info(message)
        return super().on_activate(state)

    def on_deactivate(self, state):
        self.core.deactivate()
        return super().on_deactivate(state)

    def on_cleanup(self, state):
        self._release()
        return TransitionCallbackReturn.SUCCESS

    def on_shutdown(self, state):
        self._release()
        return TransitionCallbackReturn.SUCCESS

    def on_error(self, state):
        self.get_logger().error('lifecycle error: disabling both drives')
        self._release()
        return TransitionCallbackReturn.SUCCESS

    def _configure_failed(self, reason):
        self.get_logger().error(reason)
        self._unconfigured(reason, DiagnosticStatus.ERROR)
        return TransitionCallbackReturn.FAILURE

    def _release(self):
        """Disable both drives, release them (a clean stop, not a heartbeat fault), stop the loop and
        close the bus, then drop publishers and timers. Bounded: about ``can.enable_timeout`` plus
        two SDO timeouts, well within the 5 s launch waits before its SIGTERM."""
        if self.core is not None:
            Bridge(self.core, self.runner).shutdown()
            self._unconfigured('bus closed', DiagnosticStatus.WARN)
        self.core = self.runner = None
        self._published_change = None
        for timer in self._active_timers:
            self.destroy_timer(timer)
        self._active_timers = []
        for publisher in (self.joint_states, self.diagnostics):
            if publisher is not None:
                self.destroy_lifecycle_publisher(publisher)
        self.joint_states = self.diagnostics = None

    def close(self):
        """Disable the drives and close the bus (process exit)."""
        self._release()
        self._undo_logging()

    # ---- ~/state ----------------------------------------------------------------------------------

    def _unconfigured(self, reason, level):
        """Publish the state of a bridge without a bus (not configured, refused, cleaned up)."""
        if not self.context.ok():
            return      # process exit after SIGINT: nobody can receive it any more
        stamp = self.get_clock().now().nanoseconds
        self._state_publisher.publish(diagnostic_status(
            self.get_name(), level, f'{UNCONFIGURED}: {reason}',
            {'state': UNCONFIGURED, 'enabled': 'false', 'reason': reason, 'since_ns': stamp}))

    def _publish_state_if_changed(self):
        core = self.core
        if core is None or core.changes == self._published_change:
            return
        with core.lock:
            change, state, reason = core.changes, core.state, core.reason
            age = core.clock() - core.since
            drives = [(d.joint, d.status()) for d in core.drives]
        since_ns = self.get_clock().now().nanoseconds - int(age * 1e9)
        values = {'state': state.value, 'enabled': str(state in ENABLED_STATES).lower(), 'reason': reason,
                  'since_ns': since_ns}
        for joint, status in drives:
            values[f'{joint}.state'] = status.state
            values[f'{joint}.fault'] = status.text if status.fault else ''
        self._state_publisher.publish(diagnostic_status(self.get_name(), LEVEL_OF_STATE[state],
                                                        f'{state.value}: {reason}', values))
        self._published_change = change

    # ---- callbacks (none of them blocks) ----------------------------------------------------------

    def _on_setpoint(self, msg):
        core = self.core
        if core is None:
            self.get_logger().warning('setpoint ignored: bridge not configured', throttle_duration_sec=2.0)
            return
        try:
            core.set_setpoint(msg.name, msg.position, msg.velocity)
        except SetpointRejected as refused:
            self.get_logger().warning(f'setpoint rejected: {refused}', throttle_duration_sec=1.0)

    def _with_core(self, action):
        """``action(core)`` as a service action, refused while the bridge is not configured."""
        def call():
            core = self.core
            if core is None:
                return False, 'bridge not configured'
            answer = action(core)
            # The new state goes out before the answer: a client that calls the generator's ~/start
            # right after ~/estop finds the generator already told.
            self._publish_state_if_changed()
            return answer
        return call

    def _publish_joint_states(self):
        core, publisher = self.core, self.joint_states
        if core is None or publisher is None:
            return
        snap = core.snapshot()
        # Stamped when measured, not when published (up to a control period later): against motion
        # capture a late stamp is a lag of the joints. Sent only once every drive has answered since the
        # last message: over a relay the two answers arrive apart, and a message stamped at the older one
        # while the other joint had moved on since the last would be a joint velocity of tens of rad/s
        # (the twin and the estimator integrate it).
        if not snap.have_feedback or not all(new > old for new, old in zip(snap.feedback_stamps,
                                                                            self._published_stamps)):
            return
        self._published_stamps = snap.feedback_stamps
        msg = JointState()
        # Rounded: 0.005 s of float clock differences truncated to 4999999 ns would shift the stamps off their grid.
        age = Duration(nanoseconds=round((snap.stamp - snap.measured_at) * 1e9))
        msg.header.stamp = (self.get_clock().now() - age).to_msg()
        msg.name = list(snap.names)
        msg.position, msg.velocity, msg.effort = list(snap.position), list(snap.velocity), list(snap.effort)
        publisher.publish(msg)

    def _publish_diagnostics(self):
        core, publisher = self.core, self.diagnostics
        if core is None or publisher is None:
            return
        if self.runner is not None and not self.runner.is_alive():
            core.bus_failed('the bridge loop thread died; restarting it')
            self.runner = self._loop(core)
            self.runner.start()
        snap = core.snapshot()
        values = {'state': snap.state.value, 'frames_per_s': f'{snap.frames_per_s:.0f}',
                  'bus_load_percent': f'{snap.bus_load_percent:.1f}', **snap.counters}
        with core.lock:
            values.update(core.timing.summary())
        if snap.events:
            values['last_event'] = snap.events[-1][1]
        statuses = [diagnostic_status('can_bridge', LEVEL_OF_STATE[snap.state], snap.reason, values)]
        for drive in snap.drives:
            level = DiagnosticStatus.ERROR if drive.fault else DiagnosticStatus.OK
            statuses.append(diagnostic_status(
                f'can_bridge: {drive.joint}', level, drive.text or drive.state,
                {'node_id': drive.node_id, 'state': drive.state, 'enabled': drive.enabled,
                 'error_code': f'0x{drive.error_code:X}', 'feedback_age_ms': f'{drive.feedback_age * 1e3:.1f}'}))
        publish_diagnostics(self, publisher, statuses)


def main(args=None):
    """Run the node until SIGINT / SIGTERM (which disable both drives before the exit)."""
    return run(CanBridgeNode, args)


if __name__ == '__main__':
    sys.exit(main())
