"""The motion planner node: drives the board to `goal_pose`, one rest-to-rest cycle at a time, through the
gait generator's public interface.

A thin shell around :class:`snakeboard_gaits.analysis.closed_loop.GoalPursuit` (the decisions are its;
:func:`~snakeboard_gaits.analysis.closed_loop.drive_to_goal` is the same loop in process). For each
cycle the node sets the generator's ``phi1``, ``phi2`` (the cycle's expressions), ``expression_period``,
``period`` = 0 and ``cycles`` = 1 in one ``set_parameters_atomically`` call, then calls its ``~/start``;
the answer says when the cycle's phase 0 is entered, so the cycle ends ``period`` later with the joints
at home, still. After ``settle`` more seconds the settled pose and velocity (a line fit to the poses of
that window: motion capture's `measured_pose`, or the estimator's `predicted_pose` when motion capture
is older than ``pose_timeout``) go to the pursuit with everything measured since the goal was accepted
(for its re-identification), and it says what comes next. Every service call is asynchronous; a
timer moves the stages on.

A refusal of the generator (its interlock: the CAN bridge not enabled; a limit) abandons the goal with
the generator's reason; so does a cycle the generator interrupts (its phase leaves the gait early, as
its diagnostics report). ``~/cancel`` stops the generator and drops the goal. A new goal while a cycle
runs is pursued from where that cycle ends (cycles end at rest). The plan goes out on `planned_path`
(latched) whenever one is made; `/diagnostics` carries ``motion_planner: goal``.
"""
import math
import re

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from geometry_msgs.msg import PoseStamped
from nav_msgs.msg import Path
from rcl_interfaces.srv import SetParametersAtomically
from rclpy.node import Node
from rclpy.parameter import Parameter
from sensor_msgs.msg import JointState
from std_srvs.srv import Trigger

from snakeboard_gaits.analysis.closed_loop import (GoalPursuit, experiment_from_samples, goal_error,
                                                   settled_state)
from snakeboard_gaits.config import package_parameters
from snakeboard_gaits.gaits.feasibility import Limits
from snakeboard_gaits.mechanics import PARAMETERS as MODEL_PARAMETERS
from snakeboard_gaits.mechanics import ConvergenceError
from snakeboard_gaits.mechanics.se2 import quaternion_to_yaw, yaw_to_quaternion
from snakeboard_gaits.nodes.common import (COMMON_PARAMETERS, DIAGNOSTICS_QOS, JOINT_STATE_QOS, MEASURED_POSE_QOS,
                                           PATH_QOS, POSE_QOS, JointMessageError, Param, Rejections,
                                           ValidatedParameters, build_model, diagnostic_status, flag, integer,
                                           match_joints, number, positive, publish_diagnostics, run, stamp_ns,
                                           trigger_service)
from snakeboard_gaits.planning.cycles import RestToRestFamily

TICK = 0.02               # [s] the stage timer: how late a deadline may be noticed
REPLY_TIMEOUT = 5.0       # [s] an unanswered generator request abandons the goal
START_REPLY = re.compile(r'phase 0 at stamp (\d+) ns')
MOVING_PHASES = ('ramp_in', 'gait', 'switch')

OWN = package_parameters('motion_planner.yaml')
PLANNER_PARAMETERS = [
    Param('period', OWN['period'], 'Duration of one rest-to-rest cycle [s]', positive, number),
    Param('degree', OWN['degree'], 'Fourier degree of the cycle family, >= 2',
          lambda v: None if v >= 2 else f'must be >= 2, got {v}', integer),
    Param('tolerance_position', OWN['tolerance_position'], 'The goal is reached within this distance [m]',
          positive, number),
    Param('tolerance_heading', OWN['tolerance_heading'], 'The goal is reached within this heading error [rad]',
          positive, number),
    Param('max_cycles', OWN['max_cycles'], 'Give up after this many cycles',
          lambda v: None if v >= 1 else f'must be >= 1, got {v}', integer),
    Param('settle', OWN['settle'], 'Joints held at home after a cycle before the pose is taken [s]', positive,
          number),
    Param('closed_loop', OWN['closed_loop'], 'Re-plan from the measured pose after every cycle (false: plan once)',
          flag),
    Param('identify', OWN['identify'], 'Closed loop: re-fit j, m0, j0 from everything measured for the goal', flag),
    Param('odom_frame', OWN['odom_frame'], 'Frame of goal_pose, the poses and planned_path (REP 105)'),
    Param('generator', OWN['generator'], 'Name of the gait generator node whose parameters and services are used',
          lambda v: None if v else 'must not be empty'),
    Param('pose_timeout', OWN['pose_timeout'], 'measured_pose older than this [s]: predicted_pose is used',
          positive, number),
]


def goal_message(x, y, theta, frame_id='odom'):
    """A goal_pose message, as RViz's 2D Goal Pose tool sends one (unstamped)."""
    msg = PoseStamped()
    msg.header.frame_id = frame_id
    msg.pose.position.x, msg.pose.position.y = float(x), float(y)
    yaw_to_quaternion(float(theta), msg.pose.orientation)
    return msg


def planar(msg):
    """(x, y, theta) of a PoseStamped, or None when a value is not finite."""
    position, q = msg.pose.position, msg.pose.orientation
    pose = (position.x, position.y, quaternion_to_yaw(q))
    return pose if all(math.isfinite(v) for v in (*pose, q.x, q.y, q.z, q.w)) else None


class MotionPlanner(Node):
    """Drives the board to `goal_pose` cycle by cycle through the gait generator; ``~/cancel``.

    Parameters
    ----------
    **kwargs
        Passed to :class:`rclpy.node.Node` (e.g. ``parameter_overrides``, ``context``).
    """

    PARAMETERS = COMMON_PARAMETERS + PLANNER_PARAMETERS

    def __init__(self, node_name='motion_planner', **kwargs):
        super().__init__(node_name, **kwargs)
        self._generator = None
        self.params = ValidatedParameters(self, self.PARAMETERS, self._apply)
        self._apply(self.params.values)
        self._generator = '/' + self.params['generator'].strip('/')
        self.state, self.pursuit = 'idle', None
        self._stage = None            # None | 'settling' | 'configuring' | 'starting'
        self._deadline_ns = 0         # settling: when the pose is taken; configuring, starting: reply timeout
        self._cycle = None            # (phase 0 stamp, end stamp, reply received) of the cycle started last
        self._generation = 0          # bumped when a goal ends: later replies belong to no goal
        self._pending = None          # a goal received while a cycle ran
        self._generator_motion = None # (stamp, phase, last_event) of the generator's newest diagnostics
        self._ours_until_ns = 0       # until when a motion of the generator was ours (a cycle's end, a stop)
        self._origin_ns = 0
        self._joints, self._frames, self._newest = [], {'measured': [], 'predicted': []}, {}
        self._source = 'measured'
        self._planned = None          # the plan last published, and the cycle count it made
        self._last_event, self._level = 'idle', DiagnosticStatus.OK
        self._logged = set()
        self._rejections = Rejections(self.get_logger(), 'input')
        self._set_client = self.create_client(SetParametersAtomically, f'{self._generator}/set_parameters_atomically')
        self._start_client = self.create_client(Trigger, f'{self._generator}/start')
        self._stop_client = self.create_client(Trigger, f'{self._generator}/stop')
        self._generator_status = f'{self._generator[1:]}: motion'
        self._path_pub = self.create_publisher(Path, 'planned_path', PATH_QOS)
        self._diagnostics = self.create_publisher(DiagnosticArray, '/diagnostics', DIAGNOSTICS_QOS)
        self.create_subscription(PoseStamped, 'goal_pose', self._on_goal, POSE_QOS)
        self.create_subscription(PoseStamped, 'measured_pose', lambda m: self._on_pose('measured', m),
                                 MEASURED_POSE_QOS)
        self.create_subscription(PoseStamped, 'predicted_pose', lambda m: self._on_pose('predicted', m), POSE_QOS)
        self.create_subscription(JointState, 'joint_states', self._on_joint_states, JOINT_STATE_QOS)
        self.create_subscription(DiagnosticArray, '/diagnostics', self._on_diagnostics, DIAGNOSTICS_QOS)
        trigger_service(self, '~/cancel', self.cancel)
        self.create_timer(TICK, self._tick)
        self.create_timer(1.0, self._publish_diagnostics)

    def _apply(self, values):
        """Validate a change: the model must build; the generator's clients are made once."""
        if self._generator is not None and '/' + values['generator'].strip('/') != self._generator:
            raise ValueError(f'generator is read at start-up ({self._generator}): restart the node to change it')
        build_model(values)

    # --- goals -----------------------------------------------------------------------------------
    def _on_goal(self, msg):
        frame = self.params['odom_frame']
        goal = planar(msg)
        if msg.header.frame_id != frame:
            return self._refuse(f'goal refused: in frame {msg.header.frame_id!r}, the planner plans in {frame!r}')
        if goal is None:
            return self._refuse('goal refused: non-finite values')
        text = f'({goal[0]:.3f}, {goal[1]:.3f}, {goal[2]:.3f})'
        if self.state == 'running':
            self._pending = goal
            self._event(DiagnosticStatus.OK, f'new goal {text}: pursued from where the current cycle ends '
                                             '(cycles end at rest)')
            self.get_logger().info(self._last_event)
            return
        self._origin_ns = self._now_ns()
        self._joints, self._frames = [], {'measured': [], 'predicted': []}
        self._pursue(goal, self._model_params())
        self._settle_until(self._origin_ns + self._settle_ns())
        self.get_logger().info(f'goal {text}: taking the pose over {self.params["settle"]:g} s, then planning')

    def _refuse(self, reason):
        self._event(DiagnosticStatus.WARN, reason)
        if reason not in self._logged:          # once per distinct reason: a tool may repeat a goal
            self._logged.add(reason)
            self.get_logger().warning(reason)

    def _model_params(self):
        return {name: self.params[name] for name in MODEL_PARAMETERS[self.params['system']]}

    def _pursue(self, goal, model_params):
        values = self.params.values
        family = RestToRestFamily(period=values['period'], degree=values['degree'])
        self.pursuit = GoalPursuit(model_params, Limits.from_parameters(values), family, goal,
                                   closed_loop=values['closed_loop'],
                                   tolerance=(values['tolerance_position'], values['tolerance_heading']),
                                   max_cycles=values['max_cycles'], identify_model=values['identify'],
                                   system=values['system'])
        self.state, self._pending, self._planned = 'running', None, None
        self._event(DiagnosticStatus.OK, f'pursuing ({goal[0]:.3f}, {goal[1]:.3f}, {goal[2]:.3f})')

    def cancel(self):
        """Stop the generator and drop the goal (and one received meanwhile); returns ``(ok, message)``."""
        if self.state != 'running':
            return True, f'no goal to cancel ({self.state})'
        done = len(self.pursuit.run.cycles)
        self._stop_generator()
        self._end('cancelled', DiagnosticStatus.OK, f'after {done} cycle(s); asked the generator to stop', log=False)
        return True, self._last_event                   # trigger_service logs it

    # --- the stages ------------------------------------------------------------------------------
    def _settle_until(self, deadline_ns):
        self._stage, self._deadline_ns = 'settling', deadline_ns

    def _tick(self):
        if self._stage is None or self._now_ns() < self._deadline_ns:
            return
        if self._stage == 'settling':
            self._between_cycles(self._deadline_ns)
        else:
            stage = self._stage
            self._fail(f'no answer from {self._generator} within {REPLY_TIMEOUT:g} s ({stage})')
            if stage == 'starting':
                self._stop_generator()          # the start may have happened unanswered

    def _between_cycles(self, t_end_ns):
        """The settled state at ``t_end_ns``: close the cycle just run, switch goal, start the next."""
        motion = self._generator_motion
        if motion is not None and motion[0] > self._ours_until_ns and motion[1] in MOVING_PHASES:
            # new gait parameters would switch a running gait over to the cycle: not ours to take
            return self._fail(f'{self._generator} runs a gait of its own ({motion[1]}): stop it first')
        state = self._settled_state(t_end_ns)
        if state is None:
            return self._fail(f'fewer than three poses in the last {self.params["settle"]:g} s on measured_pose '
                              'and predicted_pose')
        pursuit = self.pursuit
        try:
            if self._cycle is not None:
                self._cycle = None
                measured = self._source == 'measured'
                experiment = (experiment_from_samples(self._joints, self._frames['measured'])
                              if measured and pursuit.identify_model else None)
                pursuit.cycle_done(*state, experiment=experiment)
                # The identification takes seconds, over which a board with momentum coasts on: plan
                # from where it is now (the joints are still at home).
                state = self._settled_state(self._now_ns()) or state
            if self._pending is not None:
                self._switch_goal(t_end_ns)
            step = self.pursuit.next_cycle(*state)
        except (ValueError, ConvergenceError) as error:        # identification or planning gave up
            return self._fail(f'cycle {len(pursuit.run.cycles)}: {error}')
        self._publish_plan()
        run = self.pursuit.run
        if step is None:
            distance, heading = goal_error(state[0], run.goal)
            text = f'{run.reason} after {len(run.cycles)} cycle(s): {distance:.4f} m, {heading:.4f} rad from the goal'
            return self._end('reached' if run.reached else 'failed',
                             DiagnosticStatus.OK if run.reached else DiagnosticStatus.WARN, text)
        self._configure(step)

    def _switch_goal(self, t_end_ns):
        """Pursue the pending goal from here, with the model identified so far; its measurements begin
        with this settle window (the board at rest as far as the model knows)."""
        goal, since = self._pending, (t_end_ns - self._origin_ns) * 1e-9 - self.params['settle']
        self._joints = [row for row in self._joints if row[0] >= since]
        self._frames = {name: [row for row in rows if row[0] >= since] for name, rows in self._frames.items()}
        self._pursue(goal, self.pursuit.params)
        self.get_logger().info(f'{self._last_event}: the new goal, from where the last cycle ended')

    def _configure(self, step):
        """Set the generator's gait to the cycle (one atomic call); its answer starts it."""
        if not (self._set_client.service_is_ready() and self._start_client.service_is_ready()):
            return self._fail(f'{self._generator} offers no set_parameters_atomically and start services: '
                              'is it running under that name?')
        phi1, phi2 = self.pursuit.family.expressions(step.cycle.params)
        values = {'phi1': phi1, 'phi2': phi2, 'expression_period': float(self.pursuit.family.period),
                  'period': 0.0, 'cycles': 1}
        request = SetParametersAtomically.Request(
            parameters=[Parameter(name, value=value).to_parameter_msg() for name, value in values.items()])
        self._request(self._set_client, request, 'configuring', self._on_configured)

    def _request(self, client, request, stage, handler):
        self._stage, self._deadline_ns = stage, self._now_ns() + int(REPLY_TIMEOUT * 1e9)
        generation = self._generation
        client.call_async(request).add_done_callback(lambda future: handler(future, generation))

    def _on_configured(self, future, generation):
        if generation != self._generation:
            return
        result = future.result().result
        if not result.successful:
            return self._fail(f'{self._generator} refused the cycle: {result.reason}')
        self._request(self._start_client, Trigger.Request(), 'starting', self._on_started)

    def _on_started(self, future, generation):
        response = future.result()
        if generation != self._generation:
            if response.success:                # started for a goal already dropped (cancelled meanwhile)
                self._ours_until_ns = self._now_ns()
                self._stop_generator()
            return
        if not response.success:
            return self._fail(f'{self._generator}/start: {response.message}')
        match = START_REPLY.search(response.message)
        if match is None:
            self._stop_generator()
            return self._fail(f'{self._generator}/start did not say when the cycle begins: {response.message}')
        phase0 = int(match.group(1))
        end = phase0 + int(round(self.pursuit.family.period * 1e9))
        self._cycle, self._ours_until_ns = (phase0, end, self._now_ns()), end
        self._settle_until(end + self._settle_ns())
        run = self.pursuit.run
        self._event(DiagnosticStatus.OK, f'cycle {len(run.cycles) + 1} started')

    def _on_diagnostics(self, msg):
        """Keep the generator's newest phase; a cycle it interrupts (bridge left enabled, last gate, a
        stop from elsewhere) ends the goal."""
        values = next(({kv.key: kv.value for kv in status.values} for status in msg.status
                       if status.name == self._generator_status), None)
        if values is None:
            return
        stamp = stamp_ns(msg.header.stamp)
        self._generator_motion = (stamp, values.get('phase'), values.get('last_event', ''))
        if self._stage != 'settling' or self._cycle is None:
            return
        _, end, replied = self._cycle
        phase, event = self._generator_motion[1:]
        if replied <= stamp < end and phase not in MOVING_PHASES:
            self._fail(f'{self._generator} interrupted the cycle ({phase}): {event}')

    def _stop_generator(self):
        if not self._stop_client.service_is_ready():
            self.get_logger().error(f'{self._generator}/stop is not available: the generator may still move')
            return

        def done(future):
            self.get_logger().info(f'{self._generator}/stop: {future.result().message}')
        self._stop_client.call_async(Trigger.Request()).add_done_callback(done)

    def _fail(self, reason):
        self._end('failed', DiagnosticStatus.WARN, reason)

    def _end(self, state, level, text, log=True):
        """The goal is over: say so once, forget its measurements, ignore the requests still out."""
        if self._cycle is not None or self._stage in ('configuring', 'starting'):
            self._ours_until_ns = self._now_ns()        # a motion from now on is not ours (stopped or dropped)
        self.state, self._stage, self._cycle, self._pending = state, None, None, None
        self._generation += 1
        self._joints, self._frames = [], {'measured': [], 'predicted': []}
        self._event(level, f'{state}: {text}')
        if log and level == DiagnosticStatus.OK:
            self.get_logger().info(self._last_event)
        elif log:
            self.get_logger().warning(self._last_event)
        self._publish_diagnostics()

    # --- measurements ----------------------------------------------------------------------------
    def _on_pose(self, source, msg):
        pose = planar(msg)
        if pose is None or msg.header.frame_id != self.params['odom_frame']:
            self._rejections.add(f'{source}_pose: frame {msg.header.frame_id!r} or non-finite values')
            return
        stamp = stamp_ns(msg.header.stamp)
        self._newest[source] = (stamp, pose)
        if self.state == 'running':
            self._frames[source].append(((stamp - self._origin_ns) * 1e-9, *pose))

    def _on_joint_states(self, msg):
        if self.state != 'running':
            return
        try:
            positions, velocities = match_joints(msg, self.params['joint_names'])
        except JointMessageError as error:
            self._rejections.add(f'joint_states: {error}')
            return
        self._joints.append(((stamp_ns(msg.header.stamp) - self._origin_ns) * 1e-9, *positions, *velocities))

    def _settled_state(self, t_end_ns):
        """(pose, velocity) at ``t_end_ns`` from motion capture, else (older than pose_timeout) from the
        estimator; None without three poses in the settle window."""
        newest = self._newest.get('measured')
        fresh = newest is not None and newest[0] >= t_end_ns - int(self.params['pose_timeout'] * 1e9)
        self._source = 'measured' if fresh else 'predicted'
        frames = np.asarray(self._frames[self._source], dtype=float).reshape(-1, 4)
        return settled_state(frames[:, 0], frames[:, 1:], (t_end_ns - self._origin_ns) * 1e-9,
                             self.params['settle'])

    # --- output ----------------------------------------------------------------------------------
    def _publish_plan(self):
        plan = self.pursuit.plan
        if plan is None or (self._planned is not None and self._planned[0] is plan):
            return
        self._planned = (plan, len(self.pursuit.run.cycles) + len(plan.cycles))
        msg = Path()
        msg.header.stamp = self.get_clock().now().to_msg()
        msg.header.frame_id = self.params['odom_frame']
        for x, y, theta in plan.path():
            pose = PoseStamped(header=msg.header)
            pose.pose.position.x, pose.pose.position.y = float(x), float(y)
            yaw_to_quaternion(float(theta), pose.pose.orientation)
            msg.poses.append(pose)
        self._path_pub.publish(msg)

    @property
    def last_event(self):
        """What happened last, as the diagnostics' ``last_event`` says (e.g. why a goal failed)."""
        return self._last_event

    def _event(self, level, text):
        self._last_event, self._level = text, level

    def _publish_diagnostics(self):
        values = {'state': self.state, 'goal': '', 'cycle': '', 'distance': '', 'heading_error': '', 'model': '',
                  'pose_source': self._source, 'reason': '', 'last_event': self._last_event,
                  'rejected_inputs': sum(self._rejections.counts.values())}
        pursuit = self.pursuit
        if pursuit is not None:
            run, newest = pursuit.run, self._newest.get(self._source)
            done = len(run.cycles) + (self._cycle is not None)
            values.update(goal=', '.join(f'{v:.4f}' for v in run.goal), reason=run.reason,
                          cycle=f'{done} of {self._planned[1] if self._planned else "?"}',
                          model=', '.join(f'{k}={v:.6g}' for k, v in pursuit.params.items()))
            if newest is not None:
                distance, heading = goal_error(np.asarray(newest[1]), run.goal)
                values.update(distance=f'{distance:.4f}', heading_error=f'{heading:.4f}')
        publish_diagnostics(self, self._diagnostics, [diagnostic_status(
            f'{self.get_name()}: goal', self._level, f'{self.state}: {self._last_event}', values)])

    # --- helpers ---------------------------------------------------------------------------------
    def _now_ns(self):
        return self.get_clock().now().nanoseconds

    def _settle_ns(self):
        return int(round(self.params['settle'] * 1e9))

    def close(self):
        """Before exit: a cycle in progress runs to its end (cycles end at rest); nothing else to release."""
        if self.state == 'running':
            self.get_logger().warning('exiting while pursuing a goal: the current cycle runs to its end')


def main(args=None):
    """Console entry point: ``motion_planner [--ros-args ...]``."""
    return run(MotionPlanner, args)


if __name__ == '__main__':
    main()
