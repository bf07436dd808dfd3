"""The estimator node: predicts the board's motion from the measured joints with the reduced model.

A thin shell around :class:`snakeboard_gaits.estimation.ReducedEstimator`. Time is the stamp of the
`joint_states` messages (measurement time), never the arrival time. Outputs are stamped with the
measurement time of the last integrated sample: `predicted_pose`, `predicted_odom`, `predicted_path`
and `estimator_internals` (a JointState whose names say which number is which). With motion capture
on `measured_pose` the prediction starts at (and `~/reset` returns to) the measured pose, and
`pose_error` is measured minus predicted, in the odom frame, at the measured pose's stamp.
Screening, the outlier rule, the comparison with motion capture and the count of messages the
subscription dropped are the library's (`snakeboard_gaits.estimation`); the node turns messages into
calls and results into messages.
"""
import math
import time
from collections import deque

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from geometry_msgs.msg import PoseStamped
from nav_msgs.msg import Odometry, Path
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from sensor_msgs.msg import JointState

from snakeboard_gaits.config import package_parameters
from snakeboard_gaits.estimation import PoseComparison, ReducedEstimator, SampleBounds, SequenceGaps, warm_up
from snakeboard_gaits.mechanics.se2 import quaternion_to_yaw, yaw_to_quaternion
from snakeboard_gaits.nodes.common import (COMMON_PARAMETERS, DIAGNOSTICS_QOS, JOINT_STATE_QOS, MEASURED_POSE_QOS,
                                           PATH_QOS, POSE_QOS, JointMessageError, Param, Rejections,
                                           ValidatedParameters, build_model, diagnostic_status, finite_list, integer,
                                           joint_sample, non_negative, ns_stamp, number, number_list, positive,
                                           publish_diagnostics, run, stamp_ns, trigger_service)
from snakeboard_gaits.nodes.tf import TF_PARAMETERS, OdomTransform

INTERNAL_NAMES = ('rho', 'p',
                  'zeta_x', 'zeta_y', 'zeta_theta',
                  'geometric_x', 'geometric_y', 'geometric_theta',
                  'dynamic_x', 'dynamic_y', 'dynamic_theta',
                  'xi_x', 'xi_y', 'xi_theta',
                  'margin')


# predicted_path is published once per this much measurement time: its cost grows with its length.
PATH_PUBLISH_PERIOD = 1.0


def whole(minimum):
    """A check for an integer of at least ``minimum``."""
    return lambda value: None if value >= minimum else f'must be an integer >= {minimum}, got {value}'


# Defaults: config/estimator.yaml's (the one place they are written, with their comments).
OWN = package_parameters('estimator.yaml')
ESTIMATOR_PARAMETERS = [
    Param('initial_pose', OWN['initial_pose'], 'Pose (x, y, theta) in odom where the prediction starts '
          'without motion capture [m, m, rad]', finite_list(3), number_list),
    Param('max_gap', OWN['max_gap'], 'Longest time between two joint samples that is integrated [s]; a sample '
          'further ahead is an outlier, three in a row restart the stream there', positive, number),
    Param('publish_period', OWN['publish_period'],
          'Measurement time between two published predictions [s]; 0 = after every '
          'accepted sample. Samples in between are integrated in one batch (cheaper per sample)',
          non_negative, number),
    Param('path_period', OWN['path_period'], 'Measurement time between two poses of predicted_path [s] (published '
          f'every {PATH_PUBLISH_PERIOD:g} s)', positive, number),
    Param('path_length', OWN['path_length'], 'Most poses kept in predicted_path', whole(2), integer),
    Param('odom_frame', OWN['odom_frame'], 'Frame of the prediction and of measured_pose (REP 105)'),
    Param('base_frame', OWN['base_frame'], 'Body frame: middle of the centre link, x along it'),
]
# Changing these restarts the prediction (a new model or gap threshold).
RESTART_PARAMETERS = ('system', 'm', 'j', 'R', 'H', 'm0', 'j0', 'M', 'Jr', 'Jw', 'max_gap')
# A stream paused this long [s, wall time] gets its held-back samples published.
IDLE_FLUSH = 0.2


def due(last, stamp, period):
    """True when ``period`` seconds of measurement time have passed since the stamp ``last`` [ns]
    (None: never), or when time went back (the stream restarted earlier)."""
    return last is None or stamp - last >= round(period * 1e9) - 1 or stamp < last


def sample_bounds(values):
    """The core's sample bounds from the ``limits.*`` parameters."""
    return SampleBounds.from_limits(values['limits.position'], values['limits.velocity'],
                                    values['limits.acceleration'])


def error_summary(statistics):
    """Diagnostic values of an :class:`~snakeboard_gaits.estimation.ErrorStatistics`."""
    return {'error_samples': statistics.count,
            'error_position_rms_m': f'{statistics.rms_position:.6g}',
            'error_position_max_m': f'{statistics.max_position:.6g}',
            'error_heading_rms_rad': f'{statistics.rms_heading:.6g}',
            'error_heading_max_rad': f'{statistics.max_heading:.6g}'}


class Estimator(Node):
    """Integrates the reduced model from `joint_states`; publishes the predicted pose; ``~/reset``.

    Parameters
    ----------
    **kwargs
        Passed to :class:`rclpy.node.Node` (e.g. ``parameter_overrides``, ``context``).
    """

    PARAMETERS = COMMON_PARAMETERS + ESTIMATOR_PARAMETERS + TF_PARAMETERS

    def __init__(self, node_name='estimator', **kwargs):
        super().__init__(node_name, **kwargs)
        self._core = None
        self.params = ValidatedParameters(self, self.PARAMETERS, self._apply)
        self._measured = None                  # (stamp ns, (x, y, theta)) of the newest measured pose
        self._streaming = False                # the core has a stream (since start, reset or a fault)
        self._comparison = PoseComparison()
        self._path = deque(maxlen=self.params['path_length'])
        self._rejections = Rejections(self.get_logger(), 'joint_states sample')
        self._received = SequenceGaps()        # joint_states messages received and dropped before the callback
        self._reported = (0, 0)                # (received, dropped) at the last diagnostics
        self._fault = ''                       # why the prediction last reset itself
        self._fault_unreported = False         # ... and diagnostics have not said so yet
        self._accepted_since_report = 0
        self._unpublished = False              # accepted samples not yet in a published prediction
        self._last_arrival = 0.0               # monotonic time of the newest accepted sample
        self._last_report_ns = self.get_clock().now().nanoseconds
        self._apply(self.params.values)
        warm_up(self._core.model)
        self._pose_pub = self.create_publisher(PoseStamped, 'predicted_pose', POSE_QOS)
        self._odom_pub = self.create_publisher(Odometry, 'predicted_odom', POSE_QOS)
        self._path_pub = self.create_publisher(Path, 'predicted_path', PATH_QOS)
        self._internals_pub = self.create_publisher(JointState, 'estimator_internals', POSE_QOS)
        self._error_pub = self.create_publisher(PoseStamped, 'pose_error', POSE_QOS)
        self._diagnostics = self.create_publisher(DiagnosticArray, '/diagnostics', DIAGNOSTICS_QOS)
        self._tf = OdomTransform(self, self.params)
        self.create_subscription(JointState, 'joint_states', self._receive_joint_states, JOINT_STATE_QOS)
        self.create_subscription(PoseStamped, 'measured_pose', self._on_measured_pose, MEASURED_POSE_QOS)
        trigger_service(self, '~/reset', lambda: (True, self.reset()))
        self.create_timer(1.0, self._publish_diagnostics)
        self.create_timer(IDLE_FLUSH, self._flush_when_idle, clock=Clock(clock_type=ClockType.STEADY_TIME))

    # --- configuration ---------------------------------------------------------------------------
    def _apply(self, values):
        """Take validated values into effect; a new model or gap threshold restarts the prediction."""
        old = self.params.values if self._core is not None else {}
        if self._core is None or any(values[name] != old[name] for name in RESTART_PARAMETERS):
            model = build_model(values)
            self._core = ReducedEstimator(model, pose0=tuple(values['initial_pose']), max_gap=values['max_gap'],
                                          time_unit=1e-9)
            self._reset_state()
        self._core.bounds = sample_bounds(values)      # new limits apply at once, without a restart
        if old and values['path_length'] != old['path_length']:
            self._path = deque(self._path, maxlen=values['path_length'])

    def _reset_state(self):
        """Forget the stream, the predicted history and the error statistics (the caller resets the
        core): the next sample starts a new stream, whatever its stamp."""
        self._streaming = False
        self._unpublished = False
        self._published_t = None               # stamps of the last prediction, path pose, path
        self._path_pose_t = None
        self._path_published_t = None
        self._path.clear()
        self._comparison.clear()

    def reset(self):
        """Restart the prediction from any state: momentum zero, pose the newest measured one (else
        initial_pose); the next sample starts the stream anew.

        Returns
        -------
        str
            Where the prediction restarts.
        """
        pose = self._measured[1] if self._measured is not None else tuple(self.params['initial_pose'])
        self._core.reset(pose=pose)
        self._reset_state()
        source = 'measured pose' if self._measured is not None else 'initial_pose'
        return f'prediction restarts at rest at ({pose[0]:.4f}, {pose[1]:.4f}, {pose[2]:.4f}) ({source})'

    # --- input -----------------------------------------------------------------------------------
    def _receive_joint_states(self, msg, info):
        """The subscription's callback: the message info numbers what the publisher sent."""
        self._received.add(info.get('publication_sequence_number'))
        self._on_joint_states(msg)

    def _on_joint_states(self, msg):
        try:
            stamp, r, rdot = joint_sample(msg, self.params['joint_names'])
        except JointMessageError as error:
            self._rejections.add(str(error))
            return
        if not self._streaming and self._measured is not None:
            self._core.reset(pose=self._measured[1])   # a new stream starts at the measured pose
        reason = self._core.push(stamp, r, rdot)
        if reason:
            self._rejections.add(reason, count=False)          # the core counts its own
            return
        self._streaming = True
        self._accepted_since_report += 1
        self._last_arrival = time.monotonic()
        if due(self._published_t, stamp, self.params['publish_period']):
            self._published_t = stamp
            self._update()
        else:
            self._unpublished = True

    def _flush_when_idle(self):
        """Publish samples held back by publish_period once the stream pauses (e.g. its last ones)."""
        if self._unpublished and time.monotonic() - self._last_arrival >= IDLE_FLUSH:
            self._update()

    def _on_measured_pose(self, msg):
        position, orientation = msg.pose.position, msg.pose.orientation
        pose = (position.x, position.y, quaternion_to_yaw(orientation))
        if not all(math.isfinite(v) for v in pose):
            self.get_logger().warning('measured_pose with non-finite values ignored', throttle_duration_sec=5.0)
            return
        if msg.header.frame_id and msg.header.frame_id != self.params['odom_frame']:
            self.get_logger().warning(f'measured_pose in frame {msg.header.frame_id!r}, expected '
                                      f'{self.params["odom_frame"]!r}; compared as is', throttle_duration_sec=10.0)
        self._measured = (stamp_ns(msg.header.stamp), pose)
        if self._streaming:
            self._publish_errors(self._comparison.measured(*self._measured))

    # --- output ----------------------------------------------------------------------------------
    def _update(self):
        """Integrate what was pushed and publish the prediction at the last accepted sample's stamp."""
        self._unpublished = False
        track = self._core.flush()
        fault = self._core.take_fault()
        if fault:                                      # nothing non-finite is published: reset instead
            self._fault, self._fault_unreported = f'{fault}; {self.reset()}', True
            self.get_logger().error(self._fault)
            return
        state = self._core.state
        stamp = ns_stamp(state.t)
        x, y, theta = (float(v) for v in state.pose)
        # Without a track, the stream's first sample: the start pose.
        errors = (self._comparison.predicted(track['t'], track['pose']) if track else
                  self._comparison.predicted([state.t], [(x, y, theta)]))

        pose = PoseStamped()
        pose.header.stamp, pose.header.frame_id = stamp, self.params['odom_frame']
        pose.pose.position.x, pose.pose.position.y = x, y
        yaw_to_quaternion(theta, pose.pose.orientation)
        self._pose_pub.publish(pose)

        odom = Odometry(header=pose.header, child_frame_id=self.params['base_frame'])
        odom.pose.pose = pose.pose
        xi = [float(v) for v in state.xi]
        odom.twist.twist.linear.x, odom.twist.twist.linear.y, odom.twist.twist.angular.z = xi
        self._odom_pub.publish(odom)
        self._tf.send(odom)

        values = [state.rho, state.p, *state.zeta, *state.geometric, *state.dynamic, *state.xi, state.margin]
        internals = JointState(name=list(INTERNAL_NAMES), position=[float(v) for v in values])
        internals.header = pose.header
        self._internals_pub.publish(internals)

        if due(self._path_pose_t, state.t, self.params['path_period']):
            self._path_pose_t = state.t
            self._path.append(pose)
        if due(self._path_published_t, state.t, PATH_PUBLISH_PERIOD):
            self._path_published_t = state.t
            self._path_pub.publish(Path(header=pose.header, poses=list(self._path)))
        self._publish_errors(errors)

    def _publish_errors(self, errors):
        """Publish measured - predicted, stamped at each measured pose: ``(stamp ns, dx, dy, dtheta)``."""
        for stamp, dx, dy, dtheta in errors:
            error = PoseStamped()
            error.header.stamp = ns_stamp(stamp)
            error.header.frame_id = self.params['odom_frame']
            error.pose.position.x, error.pose.position.y = dx, dy
            yaw_to_quaternion(dtheta, error.pose.orientation)
            self._error_pub.publish(error)

    def _publish_diagnostics(self):
        now = self.get_clock().now().nanoseconds
        period = max((now - self._last_report_ns) * 1e-9, 1e-9)
        rate = self._accepted_since_report / period
        self._accepted_since_report, self._last_report_ns = 0, now
        received, dropped = self._received.received - self._reported[0], self._received.dropped - self._reported[1]
        self._reported = (self._received.received, self._received.dropped)
        counters = dict(self._core.counters)
        values = {'input_rate_hz': f'{rate:.1f}', 'joint_states_received': self._received.received,
                  'joint_states_dropped': self._received.dropped,
                  **{f'core_{k}': v for k, v in counters.items()},
                  **{f'rejected_message: {k}': v for k, v in self._rejections.counts.items()},
                  'last_rejection': self._rejections.last, **error_summary(self._comparison.statistics)}
        level, message = DiagnosticStatus.OK, 'running' if self._streaming else 'waiting for joint_states'
        if self._streaming:
            margin = float(self._core.state.margin)
            values['singular_margin'] = f'{margin:.4g}'
            if margin < self.params['limits.singular_margin']:
                level, message = DiagnosticStatus.WARN, f'near the singular set (margin {margin:.3g})'
        if dropped:
            drops = (f'joint_states: {dropped} of {received + dropped} messages dropped in the last {period:.3g} s '
                     f'by the subscription queue (keep last {JOINT_STATE_QOS.depth}): the estimator does not keep up')
            self.get_logger().warning(drops)
            if level == DiagnosticStatus.OK:
                level, message = DiagnosticStatus.WARN, drops
        if self._rejections.last and level == DiagnosticStatus.OK:
            level, message = DiagnosticStatus.WARN, f'rejected samples; last: {self._rejections.last}'
            self._rejections.last = ''
        values['last_fault'] = self._fault
        if self._fault_unreported:
            level, message, self._fault_unreported = DiagnosticStatus.ERROR, self._fault, False
        publish_diagnostics(self, self._diagnostics,
                            [diagnostic_status(f'{self.get_name()}: prediction', level, message, values)])

    def close(self):
        """Nothing to release: the estimator commands nothing."""


def main(args=None):
    """Console entry point: ``estimator [--ros-args ...]``."""
    return run(Estimator, args)
