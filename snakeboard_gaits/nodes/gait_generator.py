"""The gait generator node: publishes `joint_setpoints` of a gait, started and stopped by services.

A thin shell around :class:`snakeboard_gaits.gaits.scheduler.SetpointScheduler`: parameters choose
the gait, limits and ramps; a timer samples the schedule at the node clock's time (so it runs with
``use_sim_time``), passes each sample through the scheduler's last gate and stamps it with that time.
Before the first start nothing is published (the drives hold where they are); after a stop the
generator keeps commanding home.

Interlock (``require_bridge``, default true): ``~/start`` is refused, with the bridge's own reason,
unless the CAN bridge's latched ``can_bridge/state`` says ``enabled`` and ``joint_setpoints`` has a
subscriber (the bridge hears them); when the bridge leaves enabled
the plan is dropped and nothing is commanded until the next ``~/start``, which begins at the measured
joints. ``autostart`` then waits for the bridge.
"""
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from rclpy.node import Node
from sensor_msgs.msg import JointState

from snakeboard_gaits.config import package_parameters
from snakeboard_gaits.gaits.feasibility import Limits
from snakeboard_gaits.gaits.scheduler import InfeasibleMotionError, SetpointScheduler
from snakeboard_gaits.nodes.common import (COMMON_PARAMETERS, DIAGNOSTICS_QOS, JOINT_STATE_QOS, LATCHED_QOS, ROBOT,
                                           SETPOINT_QOS, JointMessageError, Param, Rejections, ValidatedParameters,
                                           build_model, diagnostic_status, finite_list, flag, integer, match_joints,
                                           non_negative, ns_stamp, number, number_list, positive, publish_diagnostics,
                                           run, trigger_service)

# Setpoint rate [Hz]. At least two setpoints inside the bridge's hold timeout (can.command_hold_periods
# control periods: 50 ms at 200 Hz), so one late message never makes it hold; at most what one
# executor's timer sustains (benchmarks/bench_nodes.py: ~1 kHz; the bridge uses one per control period).
HOLD_TIMEOUT = ROBOT['can.command_hold_periods'] / ROBOT['can.control_rate']
MIN_RATE, MAX_RATE = 2.0 / HOLD_TIMEOUT, 1000.0
# A cycle spans at least this many setpoints: fewer do not represent a loop, and by the acceleration
# limit a loop of period T is at most a_max T^2 / 16 wide (25 mrad for 0.1 s at 40 rad/s^2).
SETPOINTS_PER_PERIOD = 20
# The shortest blend tried (half the ramp time) spans at least two setpoints.
SETPOINTS_PER_RAMP = 4
MAX_PERIOD = 1e6           # s (11.6 days): no cycle or ramp is longer; whole cycles fit the schedule
BRIDGE_STATE = 'can_bridge/state'
LATE_START = 0.05          # [s] a start whose plan begins this much after the request says so


def rate_check(value):
    if MIN_RATE <= value <= MAX_RATE:
        return None
    return (f'must be between {MIN_RATE:g} and {MAX_RATE:g} Hz (two setpoints within the CAN bridge\'s hold '
            f'timeout of {HOLD_TIMEOUT * 1e3:g} ms, at most what one executor\'s timer sustains), got {value}')


def gait_name_check(value):
    """A name of the library, checked when set even while a user gait is in effect (it returns)."""
    from snakeboard_gaits.gaits.library import UnknownGaitError, get_spec
    try:
        get_spec(value)
    except UnknownGaitError as error:
        return str(error)
    return None


def expression_check(value):
    """A phi1/phi2 value: empty, or an expression the whitelist parser accepts."""
    if not value:
        return None
    from snakeboard_gaits.gaits.expression import ExpressionError, parse_expression
    try:
        parse_expression(value)
    except ExpressionError as error:
        return f'refused: {error}'
    return None


# Defaults: config/gait_generator.yaml's (the one place they are written, with their comments).
OWN = package_parameters('gait_generator.yaml')
GENERATOR_PARAMETERS = [
    Param('gait', OWN['gait'], 'Name of a gait of the library (in effect unless both phi1 and phi2 are set)',
          gait_name_check),
    Param('phi1', OWN['phi1'], 'User gait: phi1 as an expression in t (whitelisted, never eval). Set phi1 and phi2 one '
          'at a time (ros2 param set, ros2 param load): the user gait takes effect once both are non-empty, '
          'until then the named gait stays; clearing one returns to it', expression_check),
    Param('phi2', OWN['phi2'], 'User gait: phi2 as an expression in t (see phi1)', expression_check),
    Param('expression_period', OWN['expression_period'],
          f'Period of the phi1/phi2 expressions in t [s], {SETPOINTS_PER_PERIOD} setpoint periods .. '
          f'{MAX_PERIOD:g} s', positive, number),
    Param('period', OWN['period'],
          f'Duration of one cycle [s], {SETPOINTS_PER_PERIOD} setpoint periods .. {MAX_PERIOD:g} s; '
          '0 keeps the gait\'s own period', non_negative, number),
    Param('cycles', OWN['cycles'], 'Cycles to run, then ramp home; 0 = until ~/stop',
          lambda v: None if v >= 0 else f'must be >= 0, got {v}', integer),
    Param('amplitude_scale', OWN['amplitude_scale'], 'Scale of the gait loop about its centre', positive, number),
    Param('ramp_time', OWN['ramp_time'],
          f'Preferred duration of every blend (start, switch, stop) [s], {SETPOINTS_PER_RAMP} '
          f'setpoint periods .. {MAX_PERIOD:g} s', positive, number),
    Param('home', OWN['home'], 'Joint positions a stop returns to [rad]', finite_list(2), number_list),
    Param('rate', OWN['rate'], f'Setpoint rate [Hz], {MIN_RATE:g} .. {MAX_RATE:g}', rate_check, number),
    Param('autostart', OWN['autostart'], 'Start the gait as soon as the node is up (simulation); with require_bridge, '
          'once the bridge reports enabled and the joints are measured', flag),
    Param('require_bridge', OWN['require_bridge'],
          f'Interlock: ~/start only while the CAN bridge reports enabled on {BRIDGE_STATE}, '
          'and drop the plan when it leaves enabled; false for tests and setups without a bridge', flag),
]
# Changing these while a gait runs would move the goal posts of the running plan.
FIXED_WHILE_MOVING = ('joint_names', 'home', 'ramp_time', 'system', 'm', 'j', 'R', 'H', 'm0', 'j0', 'M',
                      'Jr', 'Jw', 'limits.position', 'limits.velocity', 'limits.acceleration',
                      'limits.singular_margin', 'require_bridge')


def user_gait(values):
    """True when phi1 and phi2 are both set: the user gait is in effect."""
    return bool(values['phi1'] and values['phi2'])


def staged(values):
    """The one of phi1/phi2 that is set while the other is empty ('' when none is)."""
    return '' if user_gait(values) else 'phi1' if values['phi1'] else 'phi2' if values['phi2'] else ''


def gait_key(values):
    """What the configured gait is made of: a change of anything else switches nothing."""
    source = (values['phi1'], values['phi2'], values['expression_period']) if user_gait(values) else (values['gait'],)
    return source + (values['period'], values['amplitude_scale'], values['cycles'])


def load_gait(values, allow_staged=False):
    """Build the configured gait (named or from expressions), retimed and scaled.

    Parameters
    ----------
    values : dict
        The generator's parameter values.
    allow_staged : bool
        Accept one of phi1/phi2 alone (the generator stages it and keeps the named gait); otherwise
        that is an error.

    Raises
    ------
    ValueError
        Unknown name (the message lists the known ones), refused expression or bad option.
    """
    if user_gait(values):
        from snakeboard_gaits.gaits.expression import ExpressionGait
        gait = ExpressionGait(values['phi1'], values['phi2'], period=values['expression_period'], name='user')
    elif staged(values) and not allow_staged:
        raise ValueError('a user gait needs both phi1 and phi2')
    else:
        from snakeboard_gaits.gaits.library import get_gait
        try:
            gait = get_gait(values['gait'])
        except KeyError as error:
            raise ValueError(error.args[0] if error.args else str(error)) from None
    if values['period']:
        gait = gait.with_period(values['period'])
    return gait.with_amplitude(values['amplitude_scale']) if values['amplitude_scale'] != 1.0 else gait


def check_timing(values):
    """Raise ValueError unless periods and ramps fit the setpoint rate and the schedule (see above).

    A gait's period is ``period``, else ``expression_period`` or a library gait's own (2 pi s).
    """
    rate = values['rate']
    shortest = SETPOINTS_PER_PERIOD / rate
    periods = [('expression_period', values['expression_period'])]
    for name, period in periods + ([('period', values['period'])] if values['period'] else []):
        if period < shortest:
            width = values['limits.acceleration'] * period**2 / 16
            raise ValueError(f'{name} {period:g} s is shorter than {SETPOINTS_PER_PERIOD} setpoint periods '
                             f'({shortest:g} s at {rate:g} Hz): fewer setpoints do not represent a loop, and '
                             f'within the acceleration limit such a loop is at most {width:.3g} rad wide')
        if period > MAX_PERIOD:
            raise ValueError(f'{name} {period:g} s is longer than {MAX_PERIOD:g} s: no gait cycle is')
    ramp = values['ramp_time']
    if not SETPOINTS_PER_RAMP / rate <= ramp <= MAX_PERIOD:
        raise ValueError(f'ramp_time must be between {SETPOINTS_PER_RAMP} setpoint periods '
                         f'({SETPOINTS_PER_RAMP / rate:g} s at {rate:g} Hz: the shortest blend tried, half of '
                         f'it, spans two) and {MAX_PERIOD:g} s, got {ramp:g}')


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
        self._bridge = None                 # (enabled, '<state>: <reason>') from the newest can_bridge/state
        self._published = 0
        self._gate_holds = 0
        self._rejections = Rejections(self.get_logger(), 'joint_states')
        self._last_event, self._event_level = 'idle', DiagnosticStatus.OK
        self._rate_timer = None
        self._epoch_ns = self.get_clock().now().nanoseconds
        self.params = ValidatedParameters(self, self.PARAMETERS, self._apply)
        self._apply(self.params.values)
        self._publisher = self.create_publisher(JointState, 'joint_setpoints', SETPOINT_QOS)
        self._diagnostics = self.create_publisher(DiagnosticArray, '/diagnostics', DIAGNOSTICS_QOS)
        self.create_subscription(JointState, 'joint_states', self._on_joint_states, JOINT_STATE_QOS)
        self._bridge_topic = self.create_subscription(DiagnosticStatus, BRIDGE_STATE, self._on_bridge_state,
                                                      LATCHED_QOS).topic_name
        trigger_service(self, '~/start', self.start)
        trigger_service(self, '~/stop', self.stop)
        self.create_timer(1.0, self._publish_diagnostics)
        if staged(self.params.values):
            self._log_staged(self.params.values)
        self._autostart = self.params['autostart']
        if self._autostart and self.params['require_bridge']:
            self.get_logger().info(f'autostart: starting once the CAN bridge reports enabled on {self._bridge_topic} '
                                   'and joint_states have arrived')
        self._autostart_when_ready()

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
        check_timing(values)
        gait = load_gait(values, allow_staged=True)
        scheduler = self._scheduler
        if scheduler is None or changed.intersection(FIXED_WHILE_MOVING):
            scheduler = self._new_scheduler(values)
        try:
            scheduler.check_gait(gait, values['cycles'])
            if moving and gait_key(values) != gait_key(old):
                scheduler.start(t, gait, cycles=values['cycles'])
        except InfeasibleMotionError as error:
            raise ValueError(str(error)) from None
        self._scheduler, self._gait = scheduler, gait
        if 'rate' in changed:
            if self._rate_timer is not None:
                self.destroy_timer(self._rate_timer)
            self._rate_timer = self.create_timer(1.0 / values['rate'], self._tick)
        if old and changed.intersection(('phi1', 'phi2')) and staged(values):
            self._log_staged(values)

    def _log_staged(self, values):
        given = staged(values)
        missing = 'phi2' if given == 'phi1' else 'phi1'
        self.get_logger().info(f'{given} staged: the user gait takes effect once {missing} is set too; until then '
                               f'{values["gait"]!r} stays in effect')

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

        With ``require_bridge`` only while the CAN bridge reports enabled.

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
        if not self.bridge_ready:
            return self._refused(self._bridge_refusal())
        try:
            t_gait = self._scheduler.start(t, self._gait, cycles=self.params['cycles'], measured=self._measured,
                                           ready=self._now)
        except InfeasibleMotionError as error:
            return self._refused(str(error))
        begins = self._scheduler.begins
        late = f' (begins {begins - t:.3f} s after the request: the limit checks took that long)' if (
            begins - t > LATE_START) else ''
        self._event(DiagnosticStatus.OK, f'started {self._gait.name}{late}')
        return True, (f'started {self._gait.name!r}: ramp of {t_gait - begins:.3f} s, gait phase 0 at '
                      f'stamp {self._stamp_ns(t_gait)} ns{late}')

    def _refused(self, reason):
        self._event(DiagnosticStatus.WARN, f'start refused: {reason}')
        return False, f'refused, nothing moves: {reason}'

    def stop(self):
        """Ramp from the commanded joints to home and hold there; returns ``(ok, message)``."""
        t = self._now()
        if not self._scheduler.moving(t):
            return True, 'not running'
        compromise = self._scheduler.stop(t)
        if compromise is None:
            self._event(DiagnosticStatus.OK, 'stopped')
        else:
            self._event(DiagnosticStatus.WARN, f'stopped beyond a limit: {compromise}')
            self.get_logger().warning(f'no stop ramp within every limit, least violating used (the last gate '
                                      f'holds where it would leave them): {compromise}')
        return True, f'ramping home to {self._scheduler.home.tolist()}'

    # --- the bridge interlock --------------------------------------------------------------------
    @property
    def bridge_ready(self):
        """True when a start may drive the joints: the bridge reports enabled, or it is not required."""
        # The bridge's state arriving does not mean the bridge hears the setpoints yet: discovery matches
        # each pair of endpoints on its own, and a gait started before that match begins unheard (the
        # drives hold, then catch up with the ramp half done).
        return not self.params['require_bridge'] or (self._bridge is not None and self._bridge[0]
                                                     and self._publisher.get_subscription_count() > 0)

    def _bridge_refusal(self):
        if self._bridge is None:
            return (f'no state from the CAN bridge yet on {self._bridge_topic}: start, configure and activate '
                    'the bridge, or set require_bridge:=false to run without one')
        if not self._bridge[0]:
            return f'the CAN bridge is not enabled: {self._bridge[1]}'
        return (f'nothing subscribes to {self._publisher.topic_name} yet (the bridge is enabled; discovery '
                'takes up to a few seconds): try again')

    def _on_bridge_state(self, msg):
        values = {kv.key: kv.value for kv in msg.values}
        self._bridge = (values.get('enabled') == 'true', msg.message or values.get('state', 'unknown'))
        if not self.params['require_bridge']:
            return
        if not self._bridge[0] and self._scheduler.active:
            self._bridge_left()
        self._autostart_when_ready()

    def _bridge_left(self):
        """Drop the plan (a bridge that recovers by itself must not be driven on), say so once."""
        phase = self._scheduler.sample(self._now()).phase
        self._scheduler.release()
        text = (f'stopped: the CAN bridge left enabled during {phase} ({self._bridge[1]}); nothing is commanded, '
                '~/start begins again at the measured joints')
        if phase == 'holding':
            self._event(DiagnosticStatus.WARN, text)
            self.get_logger().warning(text)
        else:
            self._event(DiagnosticStatus.ERROR, text)
            self.get_logger().error(text)

    def _autostart_when_ready(self):
        """``autostart``: start once, as soon as the bridge (if required) and the joints allow."""
        if not self._autostart or not self.bridge_ready:
            return
        if self.params['require_bridge'] and self._measured is None:
            return
        self._autostart = False
        ok, message = self.start()
        if ok:
            self.get_logger().info(f'autostart: {message}')
        else:
            self.get_logger().error(f'autostart: {message}')

    # --- topics ----------------------------------------------------------------------------------
    def _on_joint_states(self, msg):
        try:
            self._measured, _ = match_joints(msg, self.params['joint_names'], need_velocity=False)
        except JointMessageError as error:
            self._rejections.add(str(error))
            return
        self._autostart_when_ready()

    def _tick(self):
        now_ns = self.get_clock().now().nanoseconds
        setpoint, reason = self._scheduler.emit((now_ns - self._epoch_ns) * 1e-9)
        if reason is not None:
            self._gate_holds += 1
            what = 'holding at the last setpoint' if setpoint is not None else 'nothing commanded'
            self._event(DiagnosticStatus.ERROR, f'last gate, {what}: {reason}')
            self.get_logger().error(f'setpoint withheld by the last gate, {what}: {reason}')
        if setpoint is None:
            return
        msg = JointState(name=list(self.params['joint_names']), position=setpoint.r.tolist(),
                         velocity=setpoint.rdot.tolist())
        msg.header.stamp = ns_stamp(now_ns)
        self._publisher.publish(msg)
        self._published += 1

    def _event(self, level, text):
        self._last_event, self._event_level = text, level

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
            'gate_holds': self._gate_holds,
            'bridge': (self._bridge[1] if self._bridge else f'no state on {self._bridge_topic}')
            + ('' if self.params['require_bridge'] else ' (not required)'),
            'staged': staged(self.params.values),
            'last_event': self._last_event,
        }
        publish_diagnostics(self, self._diagnostics, [diagnostic_status(
            f'{self.get_name()}: motion', self._event_level, values['phase'], values)])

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
