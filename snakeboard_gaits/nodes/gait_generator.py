"""The gait generator node: publishes `joint_setpoints` of a gait, started and stopped by services.

A thin shell around :class:`snakeboard_gaits.gaits.scheduler.SetpointScheduler`: parameters choose
the gait, limits and ramps; a timer samples the schedule at the node clock's time (so it runs with
``use_sim_time``) and stamps each setpoint with that time. Before the first start nothing is
published (the drives hold where they are); after a stop the generator keeps commanding home.
"""
import numpy as np
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from rclpy.node import Node
from sensor_msgs.msg import JointState

from snakeboard_gaits.gaits.feasibility import Limits
from snakeboard_gaits.gaits.scheduler import InfeasibleMotionError, SetpointScheduler
from snakeboard_gaits.nodes.common import (COMMON_PARAMETERS, DIAGNOSTICS_QOS, JOINT_STATE_QOS,
                                           SETPOINT_QOS, JointMessageError, Param, Rejections, ValidatedParameters,
                                           build_model, diagnostic_status, finite_list, integer,
                                           match_joints, non_negative, ns_stamp, number, number_list, positive,
                                           publish_diagnostics, run, trigger_service)

GENERATOR_PARAMETERS = [
    Param('gait', 'KD_VS_1', 'Name of a gait of the library (ignored when phi1 and phi2 are set)'),
    Param('phi1', '', 'User gait: phi1 as an expression in t (with phi2; whitelisted, never eval)'),
    Param('phi2', '', 'User gait: phi2 as an expression in t'),
    Param('expression_period', 2.0 * np.pi, 'Period of the phi1/phi2 expressions in t [s]', positive, number),
    Param('period', 0.0, 'Duration of one cycle [s]; 0 keeps the gait\'s own period', non_negative, number),
    Param('cycles', 0, 'Cycles to run, then ramp home; 0 = until ~/stop',
          lambda v: None if v >= 0 else f'must be >= 0, got {v}', integer),
    Param('amplitude_scale', 1.0, 'Scale of the gait loop about its centre', positive, number),
    Param('ramp_time', 2.0, 'Preferred duration of every blend (start, switch, stop) [s]', positive, number),
    Param('home', [0.0, 0.0], 'Joint positions a stop returns to [rad]', finite_list(2), number_list),
    Param('rate', 200.0, 'Setpoint rate [Hz]', positive, number),
    Param('autostart', False, 'Start the gait as soon as the node is up (simulation)',
          lambda v: None if isinstance(v, bool) else f'must be true or false, got {v!r}'),
]
# Changing these while a gait runs would move the goal posts of the running plan.
FIXED_WHILE_MOVING = ('joint_names', 'home', 'ramp_time', 'system', 'm', 'j', 'R', 'H', 'm0', 'j0', 'M',
                      'Jr', 'Jw', 'limits.position', 'limits.velocity', 'limits.acceleration',
                      'limits.singular_margin')
GAIT_PARAMETERS = ('gait', 'phi1', 'phi2', 'expression_period', 'period', 'cycles', 'amplitude_scale')


def load_gait(values):
    """Build the configured gait (named or from expressions), retimed and scaled.

    Raises
    ------
    ValueError
        Unknown name (the message lists the known ones), refused expression or bad option.
    """
    if values['phi1'] or values['phi2']:
        if not (values['phi1'] and values['phi2']):
            raise ValueError('a user gait needs both phi1 and phi2')
        from snakeboard_gaits.gaits.expression import ExpressionGait
        gait = ExpressionGait(values['phi1'], values['phi2'], period=values['expression_period'], name='user')
    else:
        from snakeboard_gaits.gaits.library import get_gait
        try:
            gait = get_gait(values['gait'])
        except KeyError as error:
            raise ValueError(error.args[0] if error.args else str(error)) from None
    if values['period']:
        gait = gait.with_period(values['period'])
    return gait.with_amplitude(values['amplitude_scale']) if values['amplitude_scale'] != 1.0 else gait


class GaitGenerator(Node):
    """Publishes the setpoints of the configured gait; ``~/start``, ``~/stop`` (std_srvs/Trigger).

    Parameters
    ----------
    **kwargs
        Passed to :class:`rclpy.node.Node` (e.g. ``parameter_overrides``, ``context``).
    """

    PARAMETERS = COMMON_PARAMETERS + GENERATOR_PARAMETERS

    def __init__(self, node_name='gait_generator', **kwargs):
        super().__init__(node_name, **kwargs)
        self._scheduler = None
        self._measured = None
        self._published = 0
        self._rejections = Rejections(self.get_logger(), 'joint_states')
        self._last_event = 'idle'
        self._rate_timer = None
        self._epoch_ns = self.get_clock().now().nanoseconds
        self.params = ValidatedParameters(self, self.PARAMETERS, self._apply)
        self._apply(self.params.values)
        self._publisher = self.create_publisher(JointState, 'joint_setpoints', SETPOINT_QOS)
        self._diagnostics = self.create_publisher(DiagnosticArray, '/diagnostics', DIAGNOSTICS_QOS)
        self.create_subscription(JointState, 'joint_states', self._on_joint_states, JOINT_STATE_QOS)
        trigger_service(self, '~/start', self.start)
        trigger_service(self, '~/stop', self.stop)
        self.create_timer(1.0, self._publish_diagnostics)
        if self.params['autostart']:
            ok, message = self.start()
            (self.get_logger().info if ok else self.get_logger().error)(message)

    # --- configuration ---------------------------------------------------------------------------
    def _apply(self, values):
        """Take a validated set of parameter values into effect, or raise ValueError with the reason."""
        old = self.params.values if self._scheduler is not None else {}
        changed = {name for name in values if values[name] != old.get(name)}
        t = self._now()
        moving = self._scheduler is not None and self._scheduler.moving(t)
        locked = sorted(changed.intersection(FIXED_WHILE_MOVING)) if moving else []
        if locked:
            raise ValueError(f'cannot change {locked} while a gait runs; call ~/stop first')
        gait = load_gait(values)
        scheduler = self._scheduler
        if scheduler is None or changed.intersection(FIXED_WHILE_MOVING):
            scheduler = self._new_scheduler(values)
        try:
            scheduler.check_gait(gait)
            if moving and changed.intersection(GAIT_PARAMETERS):
                scheduler.start(t, gait, cycles=values['cycles'])
        except InfeasibleMotionError as error:
            raise ValueError(str(error)) from None
        self._scheduler, self._gait = scheduler, gait
        if 'rate' in changed:
            if self._rate_timer is not None:
                self.destroy_timer(self._rate_timer)
            self._rate_timer = self.create_timer(1.0 / values['rate'], self._tick)

    def _new_scheduler(self, values):
        """A scheduler for the new limits; a hold in progress is carried over so nothing jumps."""
        scheduler = SetpointScheduler(Limits.from_parameters(values), home=values['home'],
                                      ramp_time=values['ramp_time'], model=build_model(values))
        if self._scheduler is not None and self._scheduler.active:
            scheduler.hold(self._now(), self._scheduler.sample(self._now()).r)
        return scheduler

    # --- services --------------------------------------------------------------------------------
    def start(self):
        """Ramp from the commanded (else measured, else home) joints into the configured gait.

        Returns
        -------
        ok : bool
        message : str
            What happens, with the stamp (ns) at which the gait's phase 0 is entered, or the reason
            of a refusal (then nothing moves).
        """
        t = self._now()
        if self._scheduler.moving(t):
            return False, f'already running {self._gait.name!r}; set the gait parameters to switch'
        try:
            t_gait = self._scheduler.start(t, self._gait, cycles=self.params['cycles'], measured=self._measured)
        except InfeasibleMotionError as error:
            self._last_event = f'start refused: {error}'
            return False, f'refused, nothing moves: {error}'
        self._last_event = f'started {self._gait.name}'
        return True, (f'started {self._gait.name!r}: ramp of {t_gait - t:.3f} s, gait phase 0 at '
                      f'stamp {self._stamp_ns(t_gait)} ns')

    def stop(self):
        """Ramp from the commanded joints to home and hold there; returns ``(ok, message)``."""
        t = self._now()
        if not self._scheduler.moving(t):
            return True, 'not running'
        compromise = self._scheduler.stop(t)
        self._last_event = 'stopped' if compromise is None else f'stopped beyond a limit: {compromise}'
        if compromise:
            self.get_logger().warning(f'no stop ramp within every limit, least violating used: {compromise}')
        return True, f'ramping home to {self._scheduler.home.tolist()}'

    # --- topics ----------------------------------------------------------------------------------
    def _on_joint_states(self, msg):
        try:
            self._measured, _ = match_joints(msg, self.params['joint_names'], need_velocity=False)
        except JointMessageError as error:
            self._rejections.add(str(error))

    def _tick(self):
        now_ns = self.get_clock().now().nanoseconds
        setpoint = self._scheduler.sample((now_ns - self._epoch_ns) * 1e-9)
        if setpoint is None:
            return
        msg = JointState(name=list(self.params['joint_names']), position=setpoint.r.tolist(),
                         velocity=setpoint.rdot.tolist())
        msg.header.stamp = ns_stamp(now_ns)
        self._publisher.publish(msg)
        self._published += 1

    def _publish_diagnostics(self):
        t = self._now()
        setpoint = self._scheduler.sample(t)
        gait_start = self._scheduler.gait_start
        values = {
            'gait': self._gait.name,
            'phase': setpoint.phase if setpoint else 'idle',
            'cycle': setpoint.cycle if setpoint else 0,
            'cycles': self.params['cycles'] or 'until stopped',
            'gait_start_ns': self._stamp_ns(gait_start) if gait_start is not None else '',
            'period': f'{self._gait.period:.9g}',
            'published': self._published,
            'rejected_joint_states': sum(self._rejections.counts.values()),
            'last_event': self._last_event,
        }
        level = DiagnosticStatus.WARN if 'refused' in self._last_event else DiagnosticStatus.OK
        publish_diagnostics(self, self._diagnostics,
                            [diagnostic_status(f'{self.get_name()}: motion', level, values['phase'], values)])

    # --- time ------------------------------------------------------------------------------------
    def _now(self):
        """Node-clock time in seconds since this node was created (keeps float resolution)."""
        return (self.get_clock().now().nanoseconds - self._epoch_ns) * 1e-9

    def _stamp_ns(self, t):
        return self._epoch_ns + int(round(t * 1e9))

    def close(self):
        """Before exit: say what the drives will see (setpoints stop, the bridge's timeout holds)."""
        if self._scheduler is not None and self._scheduler.moving(self._now()):
            self.get_logger().warning('exiting while a gait runs: setpoints stop, the bridge holds position')


def main(args=None):
    """Console entry point: ``gait_generator [--ros-args ...]``."""
    return run(GaitGenerator, args)
