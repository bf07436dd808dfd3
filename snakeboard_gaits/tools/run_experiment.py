"""run_experiment: run a gait on the simulated robot (or the real one), record it, compare, report.

By default everything runs in this one process with one executor and needs no hardware:
gait generator, CAN bridge on a python-can ``virtual`` bus with both simulated controllers, the
estimator, the digital twin (full dynamics, motion capture) and the recorder. The gait runs for
--cycles cycles; then the bag is closed, analysed (analyze_experiment) and a summary printed.
By default the simulation keeps real time (the bridge's control thread, as on the robot); with
--use-sim-time it runs on a simulated clock: the bridge and the controllers step in lockstep, /clock
comes from this process, and the chain runs as fast as the machine allows (--real-time-factor).
With --real-robot the bridge opens --can-interface/--can-channel instead, in a process of its own
(its control loop must not share an interpreter with every other node), configured and activated
through its lifecycle services as `ros2 lifecycle set` does; no simulation starts.
With --goal X Y THETA the board drives to that pose (odom) instead: the motion planner node joins the
chain, gets the goal on /goal_pose as from RViz's 2D Goal Pose, and runs cycles through the gait
generator until it reaches the goal (closed loop: re-planned from the measured pose after every cycle;
--open-loop: the first plan to its end); the summary adds the goal, the final measured and predicted
poses, their error and the cycles, and goal.png beside the report draws the plans and both paths.
If the CAN bridge faults during the run, the exit status is 1 and the fault is named (time, reason);
a goal not reached exits with 1 too. --json prints the summary as one JSON object.
"""
import json
import argparse
import re
import signal
import subprocess
import sys
import threading
import time
from datetime import datetime, timezone
from pathlib import Path

import can
import numpy as np
import rclpy
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from geometry_msgs.msg import PoseStamped
from lifecycle_msgs.srv import ChangeState, GetAvailableTransitions, GetState
from rclpy.executors import ExternalShutdownException
from rclpy.lifecycle import TransitionCallbackReturn
from rclpy.parameter import Parameter
from rclpy.signals import SignalHandlerOptions

from snakeboard_gaits import shutdown
from snakeboard_gaits.analysis.experiment import relative_displacements
from snakeboard_gaits.analysis.goal_run import load_goal_run
from snakeboard_gaits.config import config_path, executable, load_parameters
from snakeboard_gaits.drives.config import BridgeConfig
from snakeboard_gaits.drives.sim import SimControllers, SimRunner
from snakeboard_gaits.drives.sim.lockstep import CONFIGURE_MARGINS, SimClock, SteppedLoop
from snakeboard_gaits.mechanics import PARAMETERS
from snakeboard_gaits.nodes.can_bridge import CanBridgeNode
from snakeboard_gaits.nodes.common import LATCHED_QOS, LIFECYCLE_RESULT, POSE_QOS
from snakeboard_gaits.nodes.estimator import Estimator
from snakeboard_gaits.nodes.gait_generator import GaitGenerator, load_gait
from snakeboard_gaits.nodes.motion_planner import MotionPlanner, goal_message
from snakeboard_gaits.nodes.plant_sim import PlantSim
from snakeboard_gaits.nodes.recorder import Recorder
from snakeboard_gaits.nodes.sim_time import SimulatedTime, WallTime
from snakeboard_gaits.recording import experiment_metadata, load_robot_config, write_experiment_metadata
from snakeboard_gaits.tools import cli
from snakeboard_gaits.tools.analyze_experiment import analyze_bag
from snakeboard_gaits.visualization.plan import draw_goal_run

# Phases in which the gait generator is still entering or running the gait.
MOVING_PHASES = ('ramp_in', 'gait', 'switch')
# Longest stall [s] of the shared interpreter the simulated chain rides out (feedback, setpoints and
# joint-state gaps alike).
SIM_STALL = 1.0
GOAL_ENDED = ('reached', 'failed', 'cancelled')    # the motion planner's states after a goal
_ASSIGNMENT = re.compile(r'^([A-Za-z_][\w.]*)=(.+)$')


def parse_assignment(text):
    """``NAME=NUMBER`` -> (name, float); argparse type for --twin."""
    match = _ASSIGNMENT.match(text)
    try:
        return match[1], float(match[2])
    except (TypeError, ValueError):
        raise argparse.ArgumentTypeError(f'expected NAME=NUMBER, got {text!r}') from None


def non_negative_float(text):
    """argparse type: a number >= 0."""
    try:
        value = float(text)
    except ValueError:
        value = float('nan')
    if not value >= 0.0:
        raise argparse.ArgumentTypeError(f'must be a number >= 0, got {text!r}')
    return value


def build_parser():
    """Return the argument parser of ``run_experiment``."""
    parser = cli.accept_negative_numbers(argparse.ArgumentParser(
        prog='run_experiment', description=__doc__.split('\n')[0], epilog=__doc__.split('\n', 2)[2],
        formatter_class=argparse.RawDescriptionHelpFormatter))
    gait = parser.add_argument_group('gait')
    gait.add_argument('--gait', default='KD_VS_1', help='gait of the library (list_gaits); default KD_VS_1')
    gait.add_argument('--phi1', default='', help='user gait: phi1 as an expression in t (with --phi2)')
    gait.add_argument('--phi2', default='', help='user gait: phi2 as an expression in t')
    gait.add_argument('--expression-period', type=float, default=2 * np.pi,
                      help='period of the --phi1/--phi2 expressions in t [s] (default 2 pi)')
    gait.add_argument('--cycles', type=int, default=2, help='cycles to run (default 2)')
    gait.add_argument('--period', type=float, default=0.0, help='seconds per cycle (0: the gait\'s own)')
    gait.add_argument('--amplitude-scale', type=float, default=1.0, help='scale of the gait loop')
    gait.add_argument('--ramp-time', type=float, help='blend into and out of the gait [s] '
                      '(default: the gait generator\'s, 2 s)')
    goal = parser.add_argument_group('go to a pose (instead of a gait)')
    goal.add_argument('--goal', type=float, nargs=3, metavar=('X', 'Y', 'THETA'),
                      help='drive to this pose in odom [m, m, rad] with the motion planner (its parameters: '
                           'motion_planner.yaml beside --robot, then --params-file)')
    goal.add_argument('--open-loop', action='store_true',
                      help='with --goal: plan once from the start and run that plan to its end')
    setup = parser.add_argument_group('robot and simulation')
    setup.add_argument('--robot', default=str(config_path()), help='robot.yaml (default: %(default)s)')
    setup.add_argument('--twin', type=parse_assignment, action='append', default=[], metavar='NAME=VALUE',
                       help='digital-twin parameter, e.g. m0=1.0 or mocap.position_noise=0 (repeatable)')
    setup.add_argument('--twin-like-model', action='store_true',
                       help='give the twin the estimator\'s physical parameters (m, j, R, H, m0, j0)')
    setup.add_argument('--feedback-rate', type=float,
                       help='joint_states rate [Hz] (default: can.feedback_rate of robot.yaml); the twin '
                            'integrates every sample, so a lower rate relieves a busy machine')
    setup.add_argument('--params-file', action='append', default=[], metavar='FILE',
                       help='a ROS parameter file applied to every node after --robot (repeatable), e.g. '
                            'config/remote_bus.yaml for a bus relayed through python-can-remote')
    setup.add_argument('--real-robot', action='store_true',
                       help='drive the real robot: no simulated controllers, no twin')
    setup.add_argument('--can-interface', help='python-can interface for --real-robot (e.g. socketcan)')
    setup.add_argument('--can-channel', help='python-can channel for --real-robot (e.g. can0)')
    setup.add_argument('--can-bitrate', type=int, help='CAN bit rate [bit/s]')
    setup.add_argument('--use-sim-time', action='store_true',
                       help='simulated robot on a simulated clock: the nodes take /clock from this process, '
                            'the CAN bridge and the controllers step in lockstep')
    setup.add_argument('--real-time-factor', type=non_negative_float, default=0.0,
                       help='with --use-sim-time: simulated seconds per wall second at most '
                            '(default 0: as fast as possible)')
    out = parser.add_argument_group('output')
    out.add_argument('-o', '--output', help='bag directory (default experiments/<gait>_<UTC time>)')
    out.add_argument('--no-analysis', action='store_true', help='record only; no report or plots')
    out.add_argument('--json', action='store_true', help='print the summary as one JSON object')
    out.add_argument('--timeout', type=float, default=600.0,
                     help='stop the gait after this many seconds whatever happens (default 600)')
    return parser


class GaitMonitor:
    """Follows the gait generator's diagnostics: current phase and the stamp of the gait's phase 0."""

    def __init__(self, node):
        self.phase = 'idle'
        self.gait_start_ns = None
        self.seen_moving = threading.Event()
        self.finished = threading.Event()
        node.create_subscription(DiagnosticArray, '/diagnostics', self._on_diagnostics, 10)

    def _on_diagnostics(self, msg):
        for status in msg.status:
            if not status.name.endswith(': motion'):
                continue
            values = {kv.key: kv.value for kv in status.values}
            self.phase = values.get('phase', self.phase)
            if values.get('gait_start_ns', '').isdigit():
                self.gait_start_ns = int(values['gait_start_ns'])
            if self.phase in MOVING_PHASES:
                self.seen_moving.set()
            elif self.seen_moving.is_set():
                self.finished.set()


class BridgeStateMonitor:
    """Every state the CAN bridge publishes on /can_bridge/state: (since_ns, state, reason)."""

    def __init__(self, node):
        self.changes = []
        node.create_subscription(DiagnosticStatus, '/can_bridge/state', self._on_state, LATCHED_QOS)

    def _on_state(self, msg):
        values = {kv.key: kv.value for kv in msg.values}
        change = (int(values.get('since_ns', 0)), values.get('state', ''), values.get('reason', msg.message))
        if not self.changes or self.changes[-1] != change:
            self.changes.append(change)

    def faults(self, since_ns):
        """The faults that began at or after ``since_ns``."""
        return [(stamp, reason) for stamp, state, reason in self.changes if state == 'fault' and stamp >= since_ns]


class InProcessBridge:
    """The simulated robot's CAN bridge node in this process (its core steps with the simulation)."""

    def __init__(self, node):
        self.node = node

    def bring_up(self, time):
        """Configure, then activate (once more if a start-up stall faulted the drives)."""
        if self.node.trigger_configure() != TransitionCallbackReturn.SUCCESS:
            raise RuntimeError('the CAN bridge did not configure (see its log): no motion')
        for attempt in range(2):
            if self.node.trigger_activate() == TransitionCallbackReturn.SUCCESS:
                return
            print(f'run_experiment: the CAN bridge did not enable the drives: {self.node.core.reason}', flush=True)
        raise RuntimeError(f'the CAN bridge is not active: {self.node.core.reason}')

    def close(self):
        self.node.close()


class BridgeProcess:
    """The CAN bridge (can_bridge_node) in a process of its own, as on the robot; configured and
    activated through its lifecycle services as ``ros2 lifecycle set`` does, stopped with SIGINT (it
    disables and releases the drives first)."""

    def __init__(self, control, ros_args, parameters):
        self.control = control
        overrides = [x for name, value in parameters.items() for x in ('-p', f'{name}:={value}')]
        self.process = subprocess.Popen([str(executable('can_bridge_node')), *ros_args, *overrides,
                                         '-p', 'autostart:=false'])

    def bring_up(self, time):
        for label in ('configure', 'activate'):
            ok, available = self._transition(time, label)
            if not ok:
                raise RuntimeError(f'the CAN bridge refused {label!r} (see its log; it offered {available})')

    def _transition(self, time, label):
        """The lifecycle transition of that label, as ``ros2 lifecycle set`` does; a lost response (a
        server whose response writer had not yet matched this client) is asked again for the
        queries, and the state tells whether a transition happened."""
        clients = {name: self.control.create_client(kind, f'/can_bridge/{name}')
                   for name, kind in (('get_available_transitions', GetAvailableTransitions),
                                      ('change_state', ChangeState), ('get_state', GetState))}
        try:
            time.until(lambda: all(c.service_is_ready() for c in clients.values()), 30.0,
                       'the CAN bridge process to offer its lifecycle services')
            transitions = self._ask(time, clients['get_available_transitions'], GetAvailableTransitions.Request(),
                                    'the available lifecycle transitions').available_transitions
            match = [t for t in transitions if t.transition.label == label]
            if not match:
                return False, [t.transition.label for t in transitions]
            try:
                answer = self._ask(time, clients['change_state'], ChangeState.Request(transition=match[0].transition),
                                   f'the CAN bridge to {label}', attempts=1, each=60.0)
                return answer.success, [t.transition.label for t in transitions]
            except TimeoutError:
                state = self._ask(time, clients['get_state'], GetState.Request(), 'the lifecycle state')
                return state.current_state.id == LIFECYCLE_RESULT[label], [t.transition.label for t in transitions]
        finally:
            for client in clients.values():
                self.control.destroy_client(client)

    def _ask(self, time, client, request, what, attempts=6, each=5.0):
        for _ in range(attempts):
            future = client.call_async(request)
            try:
                time.until(future.done, each, what)
                return future.result()
            except TimeoutError:
                client.remove_pending_request(future)
        raise TimeoutError(f'no answer from the CAN bridge process: {what}')

    def close(self):
        if self.process.poll() is None:
            self.process.send_signal(signal.SIGINT)
            try:
                self.process.wait(15.0)
            except subprocess.TimeoutExpired:
                self.process.kill()
                self.process.wait()


def ros_arguments(args):
    """(the nodes' ROS arguments, the bridge's) of run_experiment's options: robot.yaml, then each node's
    file (the bridge has none), then the user's: the last one given wins (all are /**)."""
    node_files = _files_beside(args.robot, 'gait_generator.yaml', 'estimator.yaml')
    user = _user_files(args)
    bridge_args = ['--ros-args', '--params-file', args.robot, *user]
    ros_args = ['--ros-args', '--params-file', args.robot, *node_files, *user]
    return ros_args, bridge_args


def planner_arguments(args):
    """The motion planner's own ROS arguments (it takes no global ones): robot.yaml, motion_planner.yaml
    beside it, the user's files. Its own because its `period` (one cycle's duration) is another
    parameter than the generator's of that name, which gait_generator.yaml sets for every node."""
    return ['--ros-args', '--params-file', args.robot, *_files_beside(args.robot, 'motion_planner.yaml'),
            *_user_files(args)]


def _files_beside(robot, *names):
    return [x for f in (Path(robot).with_name(name) for name in names) if f.is_file()
            for x in ('--params-file', str(f))]


def _user_files(args):
    return [x for f in args.params_file for x in ('--params-file', f)]


class ExperimentRun:
    """The nodes of one experiment in one process; :meth:`run` executes it, :meth:`close` tears down.

    Parameters
    ----------
    args : argparse.Namespace
        Parsed ``run_experiment`` options.
    """

    def __init__(self, args, ros_args):
        self.args = args
        self.robot = load_robot_config(args.robot)
        label = 'goal' if args.goal else 'user' if args.phi1 else args.gait
        self.bag = Path(args.output or 'experiments/' + datetime.now(timezone.utc).strftime(f'{label}_%Y%m%d_%H%M%S'))
        self.nodes, self.sims, self.sim_runner, self.loop, self.time = [], None, None, None, None
        self.elapsed = None                 # (wall, simulated) seconds of a --use-sim-time run
        self.active_since_ns = None         # when the bridge first had both drives enabled
        self.goal_outcome = None            # --goal: what the motion planner made of it (goal_outcome())
        self.bus_params = self._bus_parameters()
        common = [Parameter('use_sim_time', value=True)] if args.use_sim_time else []
        self.control = rclpy.create_node('run_experiment', parameter_overrides=common)
        self.monitor = GaitMonitor(self.control)
        generator_params = [Parameter('gait', value=args.gait), Parameter('cycles', value=args.cycles),
                            Parameter('period', value=args.period),
                            Parameter('amplitude_scale', value=args.amplitude_scale),
                            Parameter('autostart', value=False)]
        if args.ramp_time is not None:
            generator_params.append(Parameter('ramp_time', value=args.ramp_time))
        if args.phi1 or args.phi2:
            generator_params += [Parameter('phi1', value=args.phi1), Parameter('phi2', value=args.phi2),
                                 Parameter('expression_period', value=args.expression_period)]
        self.generator = GaitGenerator(parameter_overrides=common + generator_params)
        self.gait = load_gait(self.generator.params.values)
        bus_overrides = common + [Parameter(name, value=value) for name, value in self.bus_params.items()]
        self.sim_clock = SimClock() if args.use_sim_time else None
        if not args.real_robot:
            self._make_simulated_controllers()
        lockstep = {'core_clock': self.sim_clock, 'loop': self._stepped_loop} if args.use_sim_time else {}
        self.bridge_states = BridgeStateMonitor(self.control)
        if args.real_robot:
            self.bridge_node = None
            self.bridge = BridgeProcess(self.control, ros_args, self.bus_params)
        else:
            self.bridge_node = CanBridgeNode(parameter_overrides=bus_overrides, **lockstep)
            self.bridge = InProcessBridge(self.bridge_node)
        stall = [] if args.real_robot or args.use_sim_time else [Parameter('max_gap', value=SIM_STALL)]
        self.estimator = Estimator(parameter_overrides=common + stall)
        self.twin = None if args.real_robot else PlantSim(parameter_overrides=common + self._twin_overrides())
        self.planner = self.goal_publisher = None
        if args.goal:
            open_loop = [Parameter('closed_loop', value=False)] if args.open_loop else []
            self.planner = MotionPlanner(cli_args=planner_arguments(args), use_global_arguments=False,
                                         parameter_overrides=common + open_loop)
            self.goal_publisher = self.control.create_publisher(PoseStamped, 'goal_pose', POSE_QOS)
        self.metadata = self._metadata()
        self.recorder = Recorder(metadata=self.metadata, parameter_overrides=common + [
            Parameter('output', value=str(self.bag))])
        self.nodes = [n for n in (self.control, self.recorder, self.generator, self.bridge_node, self.estimator,
                                  self.twin, self.planner) if n is not None]

    def _bus_parameters(self):
        args = self.args
        if args.real_robot:
            chosen = {'can_interface': args.can_interface, 'can_channel': args.can_channel,
                      'can_bitrate': args.can_bitrate, 'can.feedback_rate': args.feedback_rate}
            return {name: value for name, value in chosen.items() if value is not None}
        # A channel of this run's own: python-can's virtual bus connects only this process's threads.
        channel = {'can_interface': 'virtual', 'can_channel': f'run_experiment_{id(self)}'}
        if args.feedback_rate is not None:
            channel['can.feedback_rate'] = args.feedback_rate
        if args.use_sim_time:
            # In lockstep nothing stalls: the robot's own timeouts, but for configuring, which
            # waits for the answers in real time.
            return {**CONFIGURE_MARGINS, **channel}
        # The simulated controllers share this interpreter with every node, so a busy moment delays
        # their feedback by tens of milliseconds: the simulation allows SIM_STALL before it holds or
        # faults (the robot keeps robot.yaml's tighter values).
        periods = int(round(SIM_STALL * float(self.robot.get('can', {}).get('control_rate', 200.0))))
        sim = {**channel, 'can.feedback_timeout_periods': periods, 'can.command_hold_periods': periods,
               'can.command_disable_periods': 5 * periods, 'can.drive_heartbeat_timeout': SIM_STALL,
               # the bridge declares a drive lost after three of its heartbeat periods
               'can.cia402.drive_heartbeat_period': SIM_STALL / 3,
               'can.odrive.heartbeat_period': SIM_STALL / 3,
               # configuration answers (SDO) and enabling, likewise
               'can.cia402.sdo_timeout': SIM_STALL, 'can.answer_timeout': 5 * SIM_STALL,
               'can.enable_timeout': 5 * SIM_STALL}
        return sim

    def _twin_overrides(self):
        values = {f'twin.{name}': float(self.robot[name]) for name in PARAMETERS['vis']
                  if self.args.twin_like_model and name in self.robot}
        if not self.args.use_sim_time:
            values['twin.max_gap'] = SIM_STALL
        values.update({f'twin.{name}': value for name, value in self.args.twin})
        return [Parameter(name, value=int(value) if name == 'twin.mocap.seed' else value)
                for name, value in values.items()]

    def _metadata(self):
        twin = None if self.twin is None else {p.name: self.twin.params[p.name] for p in self.twin.PARAMETERS
                                               if p.name.startswith('twin.')}
        if self.planner is None:
            gait = {'name': self.gait.name, 'period': self.gait.period, 'cycles': self.args.cycles,
                    'amplitude_scale': self.args.amplitude_scale, 'phi1': self.args.phi1,
                    'phi2': self.args.phi2}
        else:
            gait = {'name': 'goal', 'goal': list(self.args.goal), 'closed_loop': self.planner.params['closed_loop'],
                    'cycle_period': self.planner.params['period']}
        return experiment_metadata(gait=gait, robot=self.robot, twin=twin,
                                   estimator={'max_gap': self.estimator.params['max_gap']},
                                   bus={**self.bus_params, 'simulated': not self.args.real_robot},
                                   use_sim_time=self.args.use_sim_time)

    def _make_simulated_controllers(self):
        params = {**load_parameters(self.args.robot), **self.bus_params}
        config = BridgeConfig.from_parameters(params)
        self.sim_bus = can.Bus(interface='virtual', channel=params['can_channel'])
        self.sims = SimControllers(config, self.sim_bus, self.sim_clock or time.monotonic)

    def _stepped_loop(self, core):
        """The bridge's loop on simulated time (CanBridgeNode's ``loop``), stepped with the controllers."""
        self.loop = SteppedLoop(core, self.sims, self.sim_clock)
        return self.loop

    def _step(self):
        """One simulated control period (nothing moves before the bridge has its loop)."""
        if self.loop is None:
            raise RuntimeError('the simulation steps only once the CAN bridge is configured')
        self.loop.period()

    def run(self):
        """Bring the chain up, run the gait to its end, close the bag; returns the bag path."""
        if self.args.use_sim_time:
            self.time = SimulatedTime(self.nodes, self.sim_clock, self._step, self.args.real_time_factor)
        else:
            self.time = WallTime(self.nodes)
            if self.sims is not None:
                self.sim_runner = SimRunner(self.sims)
                self.sim_runner.start()
        self.time.start()
        self.bridge.bring_up(self.time)
        self.active_since_ns = self.control.get_clock().now().nanoseconds
        expected = {'/joint_states', '/joint_setpoints', '/predicted_pose'} | (
            set() if self.twin is None else {'/measured_pose'})
        self.time.until(lambda: not expected.intersection(self.recorder.pending_topics), 10.0,
                        'the recorder to subscribe to ' + ', '.join(sorted(expected)))
        self.time.until(lambda: self.recorder.message_counts.get('/joint_states', 0) > 0, 10.0,
                        'joint states from the bridge')
        # The generator's interlock acts on the bridge's state message, which may still be on its way.
        self.time.until(lambda: self.generator.bridge_ready, 5.0, 'the gait generator to see the CAN bridge enabled')
        if self.planner is None:
            self._run_gait()
        else:
            self._drive_to_goal()
        end = self.generator.get_clock().now().nanoseconds
        topics = ['/predicted_pose'] + ([] if self.twin is None else ['/measured_pose'])
        self.time.until(lambda: all(self.recorder.latest_stamp.get(topic, 0) >= end for topic in topics), 60.0,
                        'the estimator\'s and the twin\'s outputs up to the end of the motion in the bag')
        if self.args.use_sim_time:
            self.elapsed = self.time.elapsed()
        if self.goal_outcome is not None:
            self.goal_outcome['true_final'] = None if self.twin is None else _xyz(self.twin.true_pose)
            # The analysis of the bag (here or by analyze_experiment later) takes the drive from the goal
            # to its end as one cycle.
            start = self.goal_outcome['sent_ns']
            self.metadata['gait'].update(start_ns=start, period=(end - start) * 1e-9, cycles=1)
            write_experiment_metadata(self.bag, self.metadata)
        return self.bag

    def _run_gait(self):
        """Start the gait; wait for its end and the ramp home."""
        ok, message = self.generator.start()
        print(f'run_experiment: {message}', flush=True)
        if not ok:
            raise RuntimeError(f'the gait did not start: {message}')
        duration = self.args.cycles * self.gait.period + 4.0 * self.generator.params['ramp_time'] + 5.0
        try:
            self.time.until(self.monitor.finished.is_set, min(duration, self.args.timeout), 'the gait to end')
        except TimeoutError:
            self.generator.stop()
            raise TimeoutError('the gait did not finish in time; stopped it (ramping home)') from None
        # The ramp home; then (run) the estimator and the twin, which may lag on a busy machine, catch up.
        self.time.sleep(self.generator.params['ramp_time'])

    def _drive_to_goal(self):
        """Send the goal as RViz's 2D Goal Pose does; run until the planner reaches it or gives up (its
        cycles end at rest, the joints at home)."""
        self.time.until(lambda: self.goal_publisher.get_subscription_count() > 0, 10.0,
                        'the motion planner to subscribe to goal_pose')
        sent = self.control.get_clock().now().nanoseconds
        self.goal_publisher.publish(goal_message(*self.args.goal, frame_id=self.planner.params['odom_frame']))
        try:
            self.time.until(lambda: self.planner.state in GOAL_ENDED, self.args.timeout, 'the goal to end')
        except TimeoutError:
            self.planner.cancel()
            raise TimeoutError(f'the goal did not end within {self.args.timeout:g} s; cancelled it (the generator '
                               'ramps home)') from None
        run = self.planner.pursuit.run
        self.goal_outcome = {
            'sent_ns': sent, 'state': self.planner.state, 'reason': self.planner.last_event,
            'cycles': len(run.cycles), 'closed_loop': run.closed_loop, 'cycle_period': self.planner.params['period'],
            'planning_time': [round(c.planning_time, 4) for c in run.cycles]}

    def close(self):
        """Stop spinning, disable the drives, close the bag, stop the simulation (always safe).

        The spin ends first (milliseconds; the bridge's own thread holds the drives meanwhile) so that
        no callback runs on a publisher or timer being destroyed."""
        if self.time is not None:
            self.time.close()
        self.bridge.close()
        self.recorder.close()
        if self.sim_runner is not None:
            self.sim_runner.stop()
        if self.sims is not None:
            self.sim_bus.shutdown()
        for node in self.nodes:
            node.destroy_node()


def _xyz(pose):
    return None if pose is None else dict(zip(('x', 'y', 'theta'), map(float, pose)))


def summary_values(run, experiment, analysis, report, faults=(), goal_run=None):
    """The summary as a dict (what --json prints): bridge faults, the commanded gait, the displacements
    over the analysed cycles (predicted offline and online, measured, their difference), pose errors,
    joint tracking, simulated time, files; with ``goal_run`` (--goal) the goal's outcome too
    (:meth:`~snakeboard_gaits.analysis.goal_run.GoalRun.outcome`, the planner's ``state``, ``reason``,
    ``cycles``, ... and the twin's ``true_final``)."""
    ends = analysis.boundaries[[0, -1]]
    cycles = len(analysis.boundaries) - 1
    predicted = relative_displacements(analysis.predicted, ends)[0] if cycles else None
    measured = (relative_displacements(experiment.measured, ends)[0]
                if cycles and experiment.measured is not None else None)
    online = (relative_displacements(experiment.predicted_online, ends)[0]
              if cycles and analysis.online_cycles is not None else None)
    values = {
        'faults': [{'after_enable': (stamp - run.active_since_ns) * 1e-9, 'reason': reason}
                   for stamp, reason in faults],
        'gait': {'name': run.gait.name, 'cycles': cycles, 'period': run.gait.period},
        'predicted_displacement': _xyz(predicted), 'online_displacement': _xyz(online),
        'measured_displacement': _xyz(measured),
        'difference': None if measured is None else _xyz(predicted - measured),
        'pose_error': None if analysis.errors is None else {'final': float(analysis.errors['final_position']),
                                                            'rms': float(analysis.errors['rms_position'])},
        'joint_tracking': None if analysis.tracking is None else {
            key: [float(v) for v in analysis.tracking[key]] for key in ('rms', 'max')},
        'elapsed': None if run.elapsed is None else dict(zip(('wall', 'simulated'), map(float, run.elapsed))),
        'bag': str(run.bag), 'report': str(report.parent)}
    if goal_run is not None:
        outcome = {k: v for k, v in run.goal_outcome.items() if k != 'sent_ns'}
        values = {**goal_run.outcome(), **outcome, **values,
                  'gait': {'name': 'goal', 'cycles': outcome['cycles'], 'period': outcome['cycle_period']},
                  'plot': str(report.parent / 'goal.png')}
    return values


def summary_text(values):
    """The table printed at the end, of :func:`summary_values`: bridge faults first (so that no number
    reads as a good run), the goal's outcome (--goal), the commanded gait, displacements, difference,
    tracking, files."""
    def fmt(pose):
        return 'n/a' if pose is None else f'x {pose["x"]:+.4f} m  y {pose["y"]:+.4f} m  theta {pose["theta"]:+.4f} rad'

    gait = values['gait']
    rows = [('CAN bridge faults', '; '.join(f['reason'] for f in values['faults']) or 'none')]
    if 'goal' in values:
        error = values['error']
        rows += [('goal', fmt(values['goal'])), ('final pose measured', fmt(values['measured_final'])),
                 ('final pose predicted', fmt(values['predicted_final'])),
                 ('final error', 'n/a' if error is None else f'{error["position"]:.4f} m, {error["heading"]:.4f} rad'),
                 ('goal outcome', values['reason']),
                 ('commanded', f'{gait["cycles"]} cycles of {gait["period"]:g} s, '
                               f'{"closed" if values["closed_loop"] else "open"} loop')]
    else:
        rows.append(('commanded gait', f'{gait["name"]}, {gait["cycles"]} cycles of {gait["period"]:.3f} s'))
    rows += [('predicted displacement', fmt(values['predicted_displacement'])),
             ('  by the online estimator', fmt(values['online_displacement'])),
             ('measured displacement', fmt(values['measured_displacement'])),
             ('difference (pred - meas)', fmt(values['difference']))]
    if values['pose_error'] is not None:
        rows.append(('pose error final / RMS', f'{values["pose_error"]["final"]:.2e} m / '
                                                f'{values["pose_error"]["rms"]:.2e} m'))
    if values['joint_tracking'] is not None:
        rms, worst = values['joint_tracking']['rms'], values['joint_tracking']['max']
        rows.append(('joint tracking RMS (max)', f'front {rms[0]:.4f} ({worst[0]:.4f}) rad, '
                                                  f'rear {rms[1]:.4f} ({worst[1]:.4f}) rad'))
    if values['elapsed'] is not None:
        wall, simulated = values['elapsed']['wall'], values['elapsed']['simulated']
        rows.append(('simulated time', f'{simulated:.1f} s in {wall:.1f} s of wall time '
                                       f'({simulated / wall:.2f} x real time)'))
    rows += [('bag', values['bag']), ('report and plots', values['report'])]
    width = max(len(name) for name, _ in rows)
    return '\n'.join(f'{name:<{width}}  {value}' for name, value in rows)


def main(argv=None):
    """Entry point; returns the process exit code."""
    args = build_parser().parse_args(argv)
    if args.real_robot and not (args.can_interface and args.can_channel):
        print('run_experiment: --real-robot needs --can-interface and --can-channel', file=sys.stderr)
        return 2
    if args.real_robot and args.use_sim_time:
        print('run_experiment: --use-sim-time simulates the robot; the real one keeps real time',
              file=sys.stderr)
        return 2
    if not Path(args.robot).is_file():
        print(f'run_experiment: no robot file {args.robot}', file=sys.stderr)
        return 2
    missing = [f for f in args.params_file if not Path(f).is_file()]
    if missing:
        print(f'run_experiment: no parameter file {missing[0]}', file=sys.stderr)
        return 2
    refusal = _goal_refusal(args)
    if refusal:
        print(f'run_experiment: {refusal}', file=sys.stderr)
        return 2
    ros_args, bridge_args = ros_arguments(args)
    # The bridge's control thread must get the interpreter every few milliseconds, not every 5 ms
    # per busy thread (the default switch interval).
    sys.setswitchinterval(0.0005)
    # Signals are ours: the first SIGINT or SIGTERM interrupts the run, whose clean-up (drives
    # disabled, bag closed) then runs to its end whatever else arrives.
    shutdown.install(interruptible=True)
    rclpy.init(args=['run_experiment', *ros_args], signal_handler_options=SignalHandlerOptions.NO)
    run = None
    status = 0
    interrupted = False
    try:
        run = ExperimentRun(args, bridge_args)
        run.run()
    except (KeyboardInterrupt, ExternalShutdownException):
        interrupted = True
    except (ValueError, RuntimeError, TimeoutError, OSError, can.CanError) as error:
        print(f'run_experiment: {error}', file=sys.stderr)
        status = 1
    finally:
        if run is not None:
            run.close()
        rclpy.try_shutdown()
    faults = [] if run is None or run.active_since_ns is None else run.bridge_states.faults(run.active_since_ns)
    for stamp, reason in faults:
        print(f'run_experiment: the CAN bridge FAULTED {(stamp - run.active_since_ns) * 1e-9:.3f} s after it '
              f'enabled the drives (stamp {stamp} ns): {reason}', file=sys.stderr)
    status = status or (1 if faults else 0)
    if interrupted:
        print('run_experiment: drives disabled, bag closed', file=sys.stderr)
        return shutdown.stopped('run_experiment')
    if run is None or args.no_analysis or not run.bag.exists():
        return status
    try:
        experiment, analysis, report = analyze_bag(run.bag)
    except (ValueError, KeyError) as error:
        print(f'run_experiment: analysis failed: {error}', file=sys.stderr)
        return status or 1
    goal_run = None
    if run.goal_outcome is not None:
        goal_run = load_goal_run(run.bag, experiment)
        robot = experiment.metadata['robot']
        draw_goal_run(report.parent / 'goal.png', goal_run, robot['R'], robot['H'],
                      f'goal: {run.goal_outcome["state"]} after {run.goal_outcome["cycles"]} cycle(s)')
        status = status or (0 if run.goal_outcome['state'] == 'reached' else 1)
    values = summary_values(run, experiment, analysis, report, faults, goal_run)
    print(json.dumps(values) if args.json else summary_text(values))
    return status


def _goal_refusal(args):
    """Why the --goal options do not make sense together, or ''."""
    if args.open_loop and not args.goal:
        return '--open-loop drives to a --goal'
    if args.goal and not all(np.isfinite(args.goal)):
        return f'--goal needs three finite numbers, got {args.goal}'
    if args.goal and (args.phi1 or args.phi2):
        return '--goal runs the planner\'s cycles: no --phi1/--phi2'
    return ''


if __name__ == '__main__':
    sys.exit(main())
