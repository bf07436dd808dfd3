"""The digital twin node: the board's full dynamics driven by `joint_states`, seen by motion capture.

A thin shell around :class:`snakeboard_gaits.plant.Twin`. Each `joint_states` sample (time = its
stamp) advances the full Euler-Lagrange model of the VIS with the `twin.*` parameters; frames on the
`twin.mocap.rate` grid are published on `measured_pose` (geometry_msgs/PoseStamped in `twin.frame_id`)
once the node's clock has passed their capture stamp plus `twin.mocap.latency`, stamped with the
capture time, with seeded Gaussian noise. ``~/reset`` restarts the twin at the identity pose, at
rest, with the first sample stamped after the reset.

Receiving and integrating are apart: the subscription (a callback group of its own) only queues
the samples; the frame timer integrates the ones queued when it fires, publishing the released
frames after each. A twin that falls behind real time (the whole simulated chain shares one
interpreter on a busy machine) thus catches up later instead of losing samples from a full DDS
queue, which would coarsen its joint interpolation and change its motion; and it catches up in
small steps, never in one burst of frames longer than measured_pose's queue. How far behind it is
shows in the diagnostics.
"""
from collections import deque

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from geometry_msgs.msg import PoseStamped
from rclpy.callback_groups import MutuallyExclusiveCallbackGroup
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState

from snakeboard_gaits.mechanics.se2 import yaw_to_quaternion
from snakeboard_gaits.nodes.common import (COMMON_PARAMETERS, DIAGNOSTICS_QOS, ROBOT, JointMessageError, Param,
                                           Rejections, ValidatedParameters, diagnostic_status, joint_sample,
                                           non_negative, ns_stamp, number, positive, publish_diagnostics, run,
                                           trigger_service)
from snakeboard_gaits.plant import RejectedSample, Twin, vis_plant, warm_up

# The twin integrates every joint sample (a lost one is a coarser interpolation, many a restart);
# the node queues them itself, this depth only covers a single-threaded executor's catching up.
TWIN_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=200, reliability=ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.VOLATILE)

# The twin's physics: the model parameters of robot.yaml under twin.*, by default with a massive
# centre link (the real robot) where the estimator's model has none. Defaults: robot.yaml's.
_MODEL = {p.name: p for p in COMMON_PARAMETERS}
TWIN_PHYSICS = ('m', 'j', 'R', 'H', 'm0', 'j0')

TWIN_PARAMETERS = [
    *(Param(f'twin.{name}', ROBOT[f'twin.{name}'], f'Twin: {_MODEL[name].description}', _MODEL[name].check,
            _MODEL[name].convert) for name in TWIN_PHYSICS),
    Param('twin.max_gap', ROBOT['twin.max_gap'], 'Longest gap between joint samples bridged by interpolation [s]; '
          'after a longer one the twin restarts from rest', positive, number),
    Param('twin.frame_id', ROBOT['twin.frame_id'], 'Frame of measured_pose (REP 105)'),
    Param('twin.mocap.rate', ROBOT['twin.mocap.rate'], 'Motion-capture frames per second', positive, number),
    Param('twin.mocap.latency', ROBOT['twin.mocap.latency'], 'Capture to publication [s]', non_negative, number),
    Param('twin.mocap.position_noise', ROBOT['twin.mocap.position_noise'],
          'Noise standard deviation on x and y [m]', non_negative, number),
    Param('twin.mocap.angle_noise', ROBOT['twin.mocap.angle_noise'], 'Noise standard deviation on theta [rad]',
          non_negative, number),
    Param('twin.mocap.seed', ROBOT['twin.mocap.seed'], 'Seed of the noise generator',
          lambda value: None if value >= 0 else f'must be >= 0, got {value}', int),
]


def make_twin(values):
    """Build the :class:`Twin` the validated parameter values describe (ValueError if impossible)."""
    plant = vis_plant(**{name: values[f'twin.{name}'] for name in TWIN_PHYSICS})
    return Twin(plant, rate=values['twin.mocap.rate'], latency=values['twin.mocap.latency'],
                position_noise=values['twin.mocap.position_noise'],
                angle_noise=values['twin.mocap.angle_noise'], seed=values['twin.mocap.seed'],
                max_gap=values['twin.max_gap'])


class PlantSim(Node):
    """Digital twin: full dynamics from `joint_states`, motion-capture poses on `measured_pose`.

    Parameters
    ----------
    **kwargs
        Passed to :class:`rclpy.node.Node` (e.g. ``parameter_overrides``, ``context``).
    """

    PARAMETERS = [p for p in COMMON_PARAMETERS if p.name == 'joint_names'] + TWIN_PARAMETERS

    def __init__(self, node_name='plant_sim', **kwargs):
        super().__init__(node_name, **kwargs)
        warm_up()
        self._twin = None
        # (stamp_ns, r, rdot) received, not yet integrated; kept across resets, which make the
        # samples stamped before them stale.
        self._queue = deque()
        self.params = ValidatedParameters(self, self.PARAMETERS, self._apply)
        self._apply(self.params.values)
        self.rejections = Rejections(self.get_logger(), 'joint_states sample')
        self.frames_published = 0
        self._behind_s = 0.0                 # node time minus the stamp of the latest integrated sample
        self._pose_pub = self.create_publisher(PoseStamped, 'measured_pose', TWIN_QOS)
        self._diagnostics = self.create_publisher(DiagnosticArray, '/diagnostics', DIAGNOSTICS_QOS)
        self.create_subscription(JointState, 'joint_states', self._on_joint_states, TWIN_QOS,
                                 callback_group=MutuallyExclusiveCallbackGroup())
        trigger_service(self, '~/reset', self._reset)
        self._frame_timer = self.create_timer(1.0 / self.params['twin.mocap.rate'], self._on_frame_timer)
        self.create_timer(1.0, self._publish_diagnostics)

    def _apply(self, values):
        """A new twin for new values: physics or mocap changed, the motion starts over.

        Samples stamped before a restart belong to the old motion and are refused as stale.
        """
        twin = make_twin(values)
        self._reset_ns = None if self._twin is None else self.get_clock().now().nanoseconds
        self._twin = twin
        self._epoch_ns = None               # stamp of the first sample: the twin's time origin
        if getattr(self, '_frame_timer', None) is not None:
            self._frame_timer.timer_period_ns = int(1e9 / values['twin.mocap.rate'])

    @property
    def true_pose(self):
        """The twin's exact pose (x, y, theta), without motion-capture noise, as far as it has integrated."""
        return self._twin.pose

    def _reset(self):
        self._apply(self.params.values)
        return True, 'twin restarts at the identity pose, at rest'

    def _on_joint_states(self, msg):
        """Queue a sample (cheap, runs beside the integration); malformed ones are refused here."""
        try:
            self._queue.append(joint_sample(msg, self.params['joint_names']))
        except JointMessageError as error:
            self.rejections.add(str(error))

    def _on_frame_timer(self):
        """Integrate the samples queued by now (later ones wait for the next tick), oldest first."""
        for _ in range(len(self._queue)):
            self._integrate(*self._queue.popleft())
            self._publish_frames()
        self._publish_frames()              # frames released by the latency alone
        if self._epoch_ns is not None:
            now_s = (self.get_clock().now().nanoseconds - self._epoch_ns) * 1e-9
            self._behind_s = now_s - self._twin.time

    def _integrate(self, stamp, r, rdot):
        if self._reset_ns is not None and stamp < self._reset_ns:
            self.rejections.add('stale: stamped before the last restart of the twin')
            return
        epoch = stamp if self._epoch_ns is None else self._epoch_ns
        try:
            outcome = self._twin.add_joint_sample((stamp - epoch) * 1e-9, r, rdot)
        except RejectedSample as error:
            self.rejections.add(f'refused: {error}')
            return
        self._epoch_ns = epoch
        if outcome == 'restarted':
            self.get_logger().warning('gap in joint_states: the twin restarts from rest there',
                                      throttle_duration_sec=2.0)

    def _publish_frames(self):
        if self._epoch_ns is None:
            return
        now = (self.get_clock().now().nanoseconds - self._epoch_ns) * 1e-9
        for frame in self._twin.pop_frames(now):
            msg = PoseStamped()
            msg.header.stamp = ns_stamp(self._epoch_ns + int(round(frame.stamp * 1e9)))
            msg.header.frame_id = self.params['twin.frame_id']
            x, y, theta = (float(v) for v in frame.pose)
            msg.pose.position.x, msg.pose.position.y = x, y
            yaw_to_quaternion(theta, msg.pose.orientation)
            self._pose_pub.publish(msg)
            self.frames_published += 1

    def _publish_diagnostics(self):
        twin = self._twin
        values = {'frames_published': self.frames_published, 'restarts': twin.restarts,
                  'frames_dropped_in_gaps': twin.frames_dropped,
                  'samples_queued': len(self._queue), 'behind_s': f'{self._behind_s:.4f}',
                  'last_rejection': self.rejections.last,
                  **{f'rejected: {k}': v for k, v in self.rejections.counts.items()}}
        started = self._epoch_ns is not None
        level, message = DiagnosticStatus.OK, 'running' if started else 'waiting for joint_states'
        if self.rejections.last:
            level, message = DiagnosticStatus.WARN, f'rejected samples; last: {self.rejections.last}'
            self.rejections.last = ''
        publish_diagnostics(self, self._diagnostics,
                            [diagnostic_status(f'{self.get_name()}: twin', level, message, values)])

    def close(self):
        """Nothing to release: the twin commands nothing."""


def main(args=None):
    """Console entry point: ``plant_sim [--ros-args ...]``."""
    return run(PlantSim, args)


if __name__ == '__main__':
    main()
