"""Helpers every node shares: QoS profiles, joint matching, validated parameters, diagnostics, main().

Only wiring lives here; the math stays in the pure layers.
"""
import argparse
import logging
import math
import os
import sys
from dataclasses import dataclass
from typing import Callable, Optional

import rclpy
from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from lifecycle_msgs.msg import State as LifecycleState
from rcl_interfaces.msg import ParameterDescriptor, SetParametersResult
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.utilities import remove_ros_args
from std_srvs.srv import Trigger

from snakeboard_gaits import shutdown
from snakeboard_gaits.config import model_from_parameters, package_parameters

# Setpoints: only the newest matters, a stale one is worse than a lost one. Reliable, so that a
# subscriber with the default (reliable) QoS matches.
SETPOINT_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1,
                          reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.VOLATILE)
# Measured joints: a short queue; the estimator rejects (and counts) what is too late to integrate.
JOINT_STATE_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10,
                             reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.VOLATILE)
# Predicted poses, odometry and internals: reliable (recorded and compared offline).
POSE_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10,
                      reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.VOLATILE)
# The path: the newest one is kept for a late-joining RViz.
PATH_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1,
                      reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL)
# Motion capture drivers publish best effort or reliable; a best-effort reader matches both.
MEASURED_POSE_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10,
                               reliability=ReliabilityPolicy.BEST_EFFORT,
                               durability=DurabilityPolicy.VOLATILE)
# A state others act on (the bridge's): the newest is kept for every subscriber that joins later.
LATCHED_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1, reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.TRANSIENT_LOCAL)
DIAGNOSTICS_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10,
                             reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.VOLATILE)

class JointMessageError(ValueError):
    """A JointState that cannot be used; the text is ``'<kind>: <detail>'``."""


def match_joints(msg, joint_names, need_velocity=True):
    """Pick the configured joints out of a JointState by name.

    Names may come in any order; extra names are ignored.

    Parameters
    ----------
    msg : sensor_msgs.msg.JointState
    joint_names : sequence of str
        The joints wanted, in model order.
    need_velocity : bool
        Refuse a message without velocities.

    Returns
    -------
    positions, velocities : list of float
        In the order of ``joint_names``; ``velocities`` is None when absent and not needed.

    Raises
    ------
    JointMessageError
        Missing or duplicated names, position/velocity arrays whose length differs from the names,
        or non-finite values.
    """
    names = list(msg.name)
    if len(set(names)) != len(names):
        raise JointMessageError(f'duplicated names: {names}')
    missing = [n for n in joint_names if n not in names]
    if missing:
        raise JointMessageError(f'missing joints: {missing} not in {names}')
    if len(msg.position) != len(names):
        raise JointMessageError(f'length mismatch: {len(msg.position)} positions for {len(names)} names')
    has_velocity = len(msg.velocity) > 0
    if has_velocity and len(msg.velocity) != len(names):
        raise JointMessageError(f'length mismatch: {len(msg.velocity)} velocities for {len(names)} names')
    if need_velocity and not has_velocity:
        raise JointMessageError('no velocities: the estimator integrates measured velocities')
    index = [names.index(n) for n in joint_names]
    positions = [float(msg.position[i]) for i in index]
    velocities = [float(msg.velocity[i]) for i in index] if has_velocity else None
    if not all(math.isfinite(v) for v in positions + (velocities or [])):
        raise JointMessageError(f'non-finite: positions {positions}, velocities {velocities}')
    return positions, velocities


def stamp_ns(stamp):
    """Return a builtin_interfaces/Time as integer nanoseconds."""
    return stamp.sec * 1_000_000_000 + stamp.nanosec


def ns_stamp(ns):
    """Return integer nanoseconds as a builtin_interfaces/Time (inverse of :func:`stamp_ns`)."""
    sec, nanosec = divmod(int(ns), 1_000_000_000)
    return Time(sec=sec, nanosec=nanosec)


def joint_sample(msg, joint_names, need_velocity=True):
    """A stamped measurement from a JointState: ``(stamp_ns, positions, velocities)``.

    As :func:`match_joints`, and an unstamped message (stamp zero) is refused: its measurement time
    is unknown.
    """
    positions, velocities = match_joints(msg, joint_names, need_velocity)
    stamp = stamp_ns(msg.header.stamp)
    if stamp == 0:
        raise JointMessageError('unstamped: header.stamp is zero')
    return stamp, positions, velocities


# Longest reason Rejections keeps and logs: a message can make a reason of any length (10,000
# duplicated joint names once made one of 140 kB, in the log and in every diagnostics message).
MAX_REASON = 300


class Rejections:
    """Counts rejected inputs by kind (the text before the first ':') and logs them, throttled.

    Parameters
    ----------
    logger : rclpy logger
    what : str
        What is rejected, for the log line (e.g. ``'joint_states sample'``).
    """

    def __init__(self, logger, what):
        self._logger, self._what = logger, what
        self.counts = {}
        self.last = ''

    def add(self, reason, count=True):
        """Record ``reason``, cut to MAX_REASON characters; ``count=False`` only logs and remembers it
        (counted elsewhere)."""
        if len(reason) > MAX_REASON:
            reason = f'{reason[:MAX_REASON]}... ({len(reason)} characters)'
        if count:
            kind = reason.split(':')[0]
            self.counts[kind] = self.counts.get(kind, 0) + 1
        self.last = reason
        self._logger.warning(f'{self._what} rejected: {reason}', throttle_duration_sec=2.0)


# --- parameters ----------------------------------------------------------------------------------
@dataclass(frozen=True)
class Param:
    """A declared parameter: default, description and a check returning a reason when invalid.

    ``check`` receives the value already converted by ``convert`` (e.g. an int from YAML to float).
    """

    name: str
    default: object
    description: str
    check: Optional[Callable[[object], Optional[str]]] = None
    convert: Callable[[object], object] = lambda value: value


def number(value):
    """Convert an int or float parameter value to float; refuse anything else."""
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise TypeError(f'expected a number, got {value!r}')
    return float(value)


def integer(value):
    """Convert an int (or an integral float) parameter value to int; refuse anything else."""
    if isinstance(value, bool) or not isinstance(value, (int, float)) or value != int(value):
        raise TypeError(f'expected an integer, got {value!r}')
    return int(value)


def number_list(value):
    """Convert a list of ints/floats to a list of float; refuse anything else."""
    return [number(v) for v in value]


def positive(value):
    return None if math.isfinite(value) and value > 0 else f'must be positive and finite, got {value}'


def non_negative(value):
    return None if math.isfinite(value) and value >= 0 else f'must be >= 0 and finite, got {value}'


def finite(value):
    return None if math.isfinite(value) else f'must be finite, got {value}'


def flag(value):
    return None if isinstance(value, bool) else f'must be true or false, got {value!r}'


def one_of(*choices):
    """A check that accepts only ``choices``."""
    return lambda value: None if value in choices else f'must be one of {list(choices)}, got {value!r}'


def finite_list(length):
    """A check for a list of ``length`` finite numbers."""
    def check(value):
        if len(value) != length or not all(math.isfinite(v) for v in value):
            return f'must be {length} finite numbers, got {list(value)}'
        return None
    return check


def joint_name_list(value):
    names = list(value)
    if len(names) != 2 or len(set(names)) != 2 or not all(names):
        return f'must be two distinct non-empty joint names, got {names}'
    return None


# Robot-wide parameters every node shares; their defaults are robot.yaml's (its single source).
ROBOT = package_parameters('robot.yaml')
COMMON_PARAMETERS = [
    Param('joint_names', list(ROBOT['joint_names']), 'Joint names of phi1 and phi2, in that order',
          joint_name_list, list),
    Param('system', ROBOT['system'], 'Model: vis (variable inertia snakeboard) or os (original snakeboard)',
          one_of('vis', 'os')),
    Param('m', ROBOT['m'], 'VIS outer-link distal mass [kg]', positive, number),
    Param('j', ROBOT['j'], 'VIS outer-link inertia [kg m^2]', non_negative, number),
    Param('R', ROBOT['R'], 'VIS outer-link length, wheel axle to joint [m]', positive, number),
    Param('H', ROBOT['H'], 'Half length of the centre link (VIS) or the board (OS) [m]', positive, number),
    Param('m0', ROBOT['m0'], 'VIS centre-link mass [kg]', non_negative, number),
    Param('j0', ROBOT['j0'], 'VIS centre-link inertia about its middle [kg m^2]', non_negative, number),
    Param('M', ROBOT['M'], 'OS board mass [kg]', positive, number),
    Param('Jr', ROBOT['Jr'], 'OS rotor inertia [kg m^2]', non_negative, number),
    Param('Jw', ROBOT['Jw'], 'OS wheel-set inertia [kg m^2]', non_negative, number),
    Param('limits.position', ROBOT['limits.position'], 'Joint angle limit |phi_i| [rad]', positive, number),
    Param('limits.velocity', ROBOT['limits.velocity'], 'Joint velocity limit [rad/s]', positive, number),
    Param('limits.acceleration', ROBOT['limits.acceleration'], 'Joint acceleration limit [rad/s^2]', positive,
          number),
    Param('limits.singular_margin', ROBOT['limits.singular_margin'],
          'Smallest allowed sine of the angle between the wheel constraints', positive, number),
]


class ValidatedParameters:
    """Declares parameters on a node and validates every later change before it is accepted.

    Start-up values (YAML, ``--ros-args -p``) are checked like later ones; an invalid start-up value
    raises ``ValueError`` so the node does not come up with it. A change is accepted only if every
    changed value passes its check and ``apply(values)`` (the node's reaction, given the complete new
    set of values) does not raise ``ValueError``; otherwise it is rejected with the reason and
    nothing changes.

    Parameters
    ----------
    node : rclpy.node.Node
    params : list of Param
    apply : callable(dict) or None
        Called with all values (converted) whenever a change passed the checks; raising
        ``ValueError`` rejects the change with its message.
    """

    def __init__(self, node, params, apply=None):
        self._params = {p.name: p for p in params}
        self._apply = apply
        self.values = {}
        for p in params:
            descriptor = ParameterDescriptor(description=p.description, dynamic_typing=True)
            raw = node.declare_parameter(p.name, p.default, descriptor).value
            self.values[p.name] = self._checked(p, raw)
        node.add_on_set_parameters_callback(self._on_set)

    def __getitem__(self, name):
        return self.values[name]

    def _checked(self, param, raw):
        try:
            value = param.convert(raw)
        except (TypeError, ValueError) as error:
            raise ValueError(f'parameter {param.name}: {error}') from None
        reason = param.check(value) if param.check else None
        if reason:
            raise ValueError(f'parameter {param.name} {reason}')
        return value

    def _on_set(self, parameters):
        candidate = dict(self.values)
        try:
            for parameter in parameters:
                if parameter.name in self._params:
                    candidate[parameter.name] = self._checked(self._params[parameter.name], parameter.value)
            if self._apply is not None:
                self._apply(candidate)
        except ValueError as error:
            return SetParametersResult(successful=False, reason=str(error))
        self.values = candidate
        return SetParametersResult(successful=True)


def build_model(values):
    """Build the mechanics model named by the parameters; raise ``ValueError`` with the reason."""
    try:
        return model_from_parameters(values)
    except (TypeError, ValueError) as error:
        raise ValueError(f'model {values["system"]}: {error}') from None


# --- diagnostics ---------------------------------------------------------------------------------
def diagnostic_status(name, level, message, values, hardware_id='snakeboard'):
    """Build a DiagnosticStatus whose key/values are the items of ``values`` as text."""
    return DiagnosticStatus(level=level, name=name, message=message, hardware_id=hardware_id,
                            values=[KeyValue(key=str(k), value=str(v)) for k, v in values.items()])


def trigger_service(node, name, action):
    """Serve a std_srvs/Trigger ``name`` on ``node`` that answers with ``action()``.

    Parameters
    ----------
    node : rclpy.node.Node
    name : str
        Service name, e.g. ``'~/reset'``.
    action : callable() -> (bool, str)
        Does the work and returns ``(success, message)``; the message is logged (a warning when
        the action did not succeed).

    Returns
    -------
    rclpy.service.Service
    """
    def handle(request, response):
        response.success, response.message = action()
        # Two call sites: rclpy refuses one logging call site that changes severity.
        if response.success:
            node.get_logger().info(response.message)
        else:
            node.get_logger().warning(response.message)
        return response
    return node.create_service(Trigger, name, handle)


def publish_diagnostics(node, publisher, statuses):
    """Publish ``statuses`` (DiagnosticStatus) as one DiagnosticArray stamped with ``node``'s clock."""
    array = DiagnosticArray(status=list(statuses))
    array.header.stamp = node.get_clock().now().to_msg()
    publisher.publish(array)


# The primary state a lifecycle node is in after a successful transition of each label: what tells,
# when its ChangeState answer got lost, whether the transition happened (the goal state that
# GetAvailableTransitions names is the transitional one, e.g. 'configuring').
LIFECYCLE_RESULT = {'configure': LifecycleState.PRIMARY_STATE_INACTIVE, 'activate': LifecycleState.PRIMARY_STATE_ACTIVE,
                    'deactivate': LifecycleState.PRIMARY_STATE_INACTIVE,
                    'cleanup': LifecycleState.PRIMARY_STATE_UNCONFIGURED,
                    'shutdown': LifecycleState.PRIMARY_STATE_FINALIZED}


# --- logging -------------------------------------------------------------------------------------
class RosLogHandler(logging.Handler):
    """Forwards the library's ``logging`` records (``snakeboard_gaits.*`` loggers) to a node's logger.

    The pure layers log through ``logging`` (no ROS there); a node attaches this so their lines reach
    the console and /rosout like the node's own.
    """

    def __init__(self, node):
        super().__init__(logging.DEBUG)
        self._logger = node.get_logger()

    def emit(self, record):
        text = f'[{record.name.rsplit(".", 1)[-1]}] {record.getMessage()}'
        logger, level = self._logger, record.levelno
        # One call site per severity: rclpy identifies a call site by its line and refuses one whose
        # severity changes between calls.
        try:
            if level >= logging.ERROR:
                logger.error(text)
            elif level >= logging.WARNING:
                logger.warning(text)
            elif level >= logging.INFO:
                logger.info(text)
            else:
                logger.debug(text)
        except Exception:  # noqa: BLE001 - a log line must never break the caller (e.g. the CAN loop)
            self.handleError(record)


def forward_library_logging(node, name):
    """Route the records of library logger ``name`` (e.g. ``'snakeboard_gaits.drives'``, the layer the
    node wraps: one node per layer, so nodes sharing a process print each line once) to ``node``'s
    logger; returns a function that undoes it."""
    library = logging.getLogger(name)
    handler = RosLogHandler(node)
    library.addHandler(handler)
    library.setLevel(logging.DEBUG)
    library.propagate = False       # no second copy through the root logger's handlers
    return lambda: library.removeHandler(handler)


# --- main ----------------------------------------------------------------------------------------
STOP_POLL = 0.1      # [s] longest a node spins on before it sees a stop request


def run(node_class, args=None):
    """Console entry: ``--help``, init, construct ``node_class()``, spin until SIGINT/SIGTERM, clean up.

    ``--help`` lists ``node_class.PARAMETERS``. A configuration error (``ValueError`` while
    constructing) is printed and exits with status 2. Stop requests (SIGINT, SIGTERM, however many
    and whenever they come: see :mod:`snakeboard_gaits.shutdown`) end the spin; the node's ``close()``
    then runs to its end before the node is destroyed, and the exit status is 0.

    Returns
    -------
    int
        Exit status.
    """
    argv = list(sys.argv if args is None else args)
    parameters = '\n'.join(f'  {p.name} (default {p.default!r}): {p.description}'
                           for p in node_class.PARAMETERS)
    parser = argparse.ArgumentParser(
        prog=os.path.basename(argv[0]) if argv else node_class.__name__,
        description=node_class.__doc__.strip().splitlines()[0],
        epilog=f'ROS parameters (set with --ros-args -p NAME:=VALUE or --params-file):\n{parameters}',
        formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.parse_args(remove_ros_args(argv)[1:])
    shutdown.install()          # before rclpy.init: rclpy's own handler then chains to it
    if shutdown.requested():
        return shutdown.stopped(parser.prog)
    rclpy.init(args=argv)
    # Before the node: made after a stop request (rclpy's handler shuts the context down), the
    # executor's constructor fails and its __del__ prints a traceback.
    executor = SingleThreadedExecutor()
    node = None
    try:
        try:
            with shutdown.abortable():      # seconds of start-up (numba kernels) end at a stop request
                node = node_class()
        except ValueError as error:
            print(f'{parser.prog}: {error}', file=sys.stderr)
            return 2
        executor.add_node(node)
        # Our own check of the stop request too, not only rclpy's wake-up on its signal handler's
        # shutdown: that wake-up was lost now and then (1 CI run in 4: a node still spinning 5 s
        # after SIGINT and SIGTERM, killed by launch with -9).
        while rclpy.ok() and not shutdown.requested():
            executor.spin_once(timeout_sec=STOP_POLL)
    except (ExternalShutdownException, KeyboardInterrupt):
        pass
    except Exception:
        if rclpy.ok() and not shutdown.requested():
            raise
        # a stop request while starting up (the context shut down under the constructor): clean exit
    finally:
        if node is not None:
            node.close()
            node.destroy_node()
        rclpy.try_shutdown()
    return shutdown.stopped(parser.prog) if shutdown.requested() else 0
