"""The robot user's way in: parameters as launch_ros and ``-p`` give them, the launch files as
``ros2 launch`` runs them, Ctrl-C as a terminal sends it.

Jazzy's launch, launch_ros and ros2cli cannot be installed here; :mod:`launch_emulator` runs the
launch files with their semantics (the command line launch_ros builds, its parameter dict files,
Ctrl-C to the whole process group and then launch's own SIGINT / SIGTERM), and :mod:`ros_helpers`
calls the services ``ros2 lifecycle set`` and ``ros2 param get`` call. What wins among parameter
sources is rcl's rule (shared/notes/ros2-on-this-machine.md): a node-named section of any file beats
every ``/**`` entry; ``-p`` and launch dicts are ``/**`` entries; among equals the later one wins.
"""
import ast
import importlib
import json
import math
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import rclpy
import yaml
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PoseStamped
from rclpy.context import Context

from snakeboard_gaits import console
from snakeboard_gaits.config import load_parameters
from snakeboard_gaits.drives.remote_bus import free_port
from snakeboard_gaits.gaits.library import get_gait
from snakeboard_gaits.nodes.board_visualizer import BoardVisualizer
from snakeboard_gaits.nodes.can_bridge import CanBridgeNode
from snakeboard_gaits.nodes.common import COMMON_PARAMETERS, MEASURED_POSE_QOS, stamp_ns
from snakeboard_gaits.nodes.estimator import Estimator
from snakeboard_gaits.nodes.gait_generator import GaitGenerator
from snakeboard_gaits.nodes.motion_planner import MotionPlanner
from snakeboard_gaits.nodes.plant_sim import PlantSim
from snakeboard_gaits.nodes.recorder import Recorder
from snakeboard_gaits.plant import vis_plant
from snakeboard_gaits.visualization.urdf import robot_urdf, robot_values

from ros_helpers import BIN, CONFIG, REPO, ROBOT_YAML, EmulatedLaunch, param_get, process_reports, wait_until  # noqa: F401

LAUNCH = REPO / 'launch'
# Each node with the package files the launch files give it, in their order.
NODES = {'gait_generator': (GaitGenerator, ['gait_generator.yaml']), 'estimator': (Estimator, ['estimator.yaml']),
         'can_bridge': (CanBridgeNode, []), 'plant_sim': (PlantSim, []), 'recorder': (Recorder, []),
         'board_visualizer': (BoardVisualizer, ['board_visualizer.yaml']),
         'motion_planner': (MotionPlanner, ['motion_planner.yaml'])}
# Values that differ from every package default and are valid together (the generic rules below
# cannot know a name list or an enumeration).
SPECIAL = {'system': 'os', 'gait': 'KD_OS_1', 'joint_names': ['front', 'rear'], 'phi1': 'pi/8*sin(t)',
           'phi2': 'pi/8*cos(t)', 'expression_period': 4 * math.pi, 'period': 12.0, 'protocol': 'odrive',
           'can_interface': 'socketcan',
           'can_channel': 'vcan9', 'can.cia402.master_id': 100, 'can_node_ids': [3, 4],
           'transmission.direction': [-1, -1], 'transmission.encoder_counts_per_rev': [4096, 4096],
           'can.odrive.endpoint_ids': [1, 2, 3, 4, 5], 'home': [0.1, -0.1], 'initial_pose': [1.0, 2.0, 0.5],
           'topics': ['/joint_states'], 'odom_frame': 'map', 'base_frame': 'base', 'twin.frame_id': 'world',
           'generator': 'other_generator'}


def different(name, value, tmp_path):
    """A valid value for parameter ``name`` other than its package value ``value``."""
    if name in SPECIAL:
        return SPECIAL[name]
    if name == 'output':
        return str(tmp_path / 'bag')
    if isinstance(value, bool):
        return not value
    if isinstance(value, int):
        return value + 1
    if isinstance(value, float):
        return value * 1.25 if value else 0.5
    if isinstance(value, list) and all(isinstance(v, float) for v in value):
        return [v * 1.25 if v else 0.25 for v in value]
    raise AssertionError(f'no rule for a different value of {name} = {value!r}')


def package_values(node, files):
    values = {}
    for path in [ROBOT_YAML, *(CONFIG / f for f in files)]:
        values.update(load_parameters(path))
    return values


def effective_values(node_class, args):
    """Construct ``node_class`` with ``args`` (rcl's parsing) and read back every declared value."""
    context = Context()
    rclpy.init(context=context, args=args)
    try:
        node = node_class(context=context)
        try:
            return {p.name: node.get_parameter(p.name).value for p in node_class.PARAMETERS}
        finally:
            node.close()
            node.destroy_node()
    finally:
        rclpy.shutdown(context=context)


def test_every_package_parameter_file_uses_only_the_wildcard_section():
    """A node-named section in a package file would beat -p and every launch argument (rcl's rule)."""
    for path in CONFIG.glob('*.yaml'):
        if path.name == 'gaits.yaml':
            continue            # the gait library, not a parameter file
        sections = set(yaml.safe_load(path.read_text()))
        assert sections == {'/**'}, f'{path.name} has sections {sorted(sections)}'


def test_the_readme_command_line_runs_the_gait_it_names():
    """The README's (and the issue's) example: -p after both package files wins."""
    args = ['gait_generator', '--ros-args', '--params-file', str(ROBOT_YAML), '--params-file',
            str(CONFIG / 'gait_generator.yaml'), '-p', 'gait:=KD_VS_3', '-p', 'amplitude_scale:=0.5']
    values = effective_values(GaitGenerator, args)
    assert (values['gait'], values['amplitude_scale']) == ('KD_VS_3', 0.5)


@pytest.mark.slow
@pytest.mark.parametrize('form', ['launch dict under /**', 'launch dict under the node name', '-p'])
@pytest.mark.parametrize('node', sorted(NODES))
def test_every_parameter_given_last_takes_effect(node, form, tmp_path):
    """Exactly the argument list launch_ros builds (the package files in order, then the launch dict
    as a /** file, or as the node's own section when name and namespace are given) or the same with
    -p: every declared parameter takes the value given last."""
    node_class, files = NODES[node]
    package = package_values(node, files)
    wanted = {p.name: different(p.name, package.get(p.name, p.default), tmp_path) for p in node_class.PARAMETERS}
    args = [node, '--ros-args', '-r', f'__node:={node}', '--params-file', str(ROBOT_YAML)]
    args += [x for f in files for x in ('--params-file', str(CONFIG / f))]
    if form == '-p':
        args += [x for name, value in wanted.items()
                 for x in ('-p', f'{name}:={value if isinstance(value, str) else json.dumps(value)}')]
    else:
        section = '/**' if form.endswith('/**') else f'/{node}'
        dict_file = tmp_path / 'launch_params.yaml'
        dict_file.write_text(yaml.dump({section: {'ros__parameters': wanted}}))
        args += ['--params-file', str(dict_file)]
    values = effective_values(node_class, args)
    wrong = {name: (values[name], value) for name, value in wanted.items() if values[name] != value}
    assert not wrong, f'(effective, given last): {wrong}'


# ---- the launch files, run as ros2 launch runs them -----------------------------------------------
@pytest.fixture
def launched(request):
    """An :class:`EmulatedLaunch` of (file, arguments), always cleaned up."""
    runs = []

    def start(file_name, arguments, prefixes=()):
        runs.append(EmulatedLaunch(file_name, arguments, prefixes))
        return runs[-1]
    yield start
    for run in runs:
        run.close()


@pytest.mark.slow
@pytest.mark.processes
def test_robot_launch_arguments_and_params_file_reach_every_node(harness, launched, tmp_path):
    """robot.launch.py: the launch arguments and a user's params_file take effect in each node, with
    the types ros2 param get shows (launch_ros parses argument text as YAML)."""
    mine = tmp_path / 'my_robot.yaml'
    mine.write_text(yaml.dump({'/**': {'ros__parameters': {'limits': {'velocity': 3.0}, 'ramp_time': 3.0,
                                                           'max_gap': 0.2, 'can': {'control_rate': 250.0},
                                                           'marker_rate': 20.0, 'settle': 0.8}}}))
    run = launched('robot.launch.py', {'gait': 'KD_VS_3', 'can_interface': 'virtual', 'can_channel': 'launch-test',
                                       'can_bitrate': '500000', 'params_file': str(mine)})
    generator = param_get(harness, '/gait_generator', ['gait', 'autostart', 'ramp_time', 'limits.velocity'],
                          timeout=30.0)
    assert generator == {'gait': 'KD_VS_3', 'autostart': False, 'ramp_time': 3.0, 'limits.velocity': 3.0}, \
        run.output()
    bridge = param_get(harness, '/can_bridge', ['can_interface', 'can_channel', 'can_bitrate', 'autostart',
                                                'can.control_rate', 'limits.velocity'], timeout=30.0)
    assert bridge == {'can_interface': 'virtual', 'can_channel': 'launch-test', 'can_bitrate': 500000,
                      'autostart': False, 'can.control_rate': 250.0, 'limits.velocity': 3.0}
    estimator = param_get(harness, '/estimator', ['max_gap', 'publish_period'], timeout=30.0)
    assert estimator == {'max_gap': 0.2, 'publish_period': load_parameters(CONFIG / 'estimator.yaml')['publish_period']}
    visualizer = param_get(harness, '/board_visualizer', ['marker_rate', 'line_width'], timeout=30.0)
    line_width = load_parameters(CONFIG / 'board_visualizer.yaml')['line_width']
    assert visualizer == {'marker_rate': 20.0, 'line_width': line_width}
    planner = param_get(harness, '/motion_planner', ['settle', 'period', 'limits.velocity'], timeout=30.0)
    assert planner == {'settle': 0.8, 'period': load_parameters(CONFIG / 'motion_planner.yaml')['period'],
                       'limits.velocity': 3.0}
    output = run.ctrl_c()
    reports = process_reports(output)
    assert reports and set(reports.values()) == {'finished cleanly'}, output
    # here (ROS 2 from PyPI wheels) neither is installed: said once, and the robot runs without them
    assert output.count('robot_state_publisher is not installed') == 1 and 'rviz2' not in output, output


STAND_IN = '''#!{python}
"""A stand-in for {package}: records its command line and its parameter files, then waits for a signal."""
import json
import os
import signal
import sys

import yaml

signal.pthread_sigmask(signal.SIG_BLOCK, {{signal.SIGINT, signal.SIGTERM}})
files = [sys.argv[i + 1] for i, word in enumerate(sys.argv[:-1]) if word == '--params-file']
with open({record!r} + '.part', 'w') as stream:
    json.dump({{'argv': sys.argv, 'parameters': [yaml.safe_load(open(name)) for name in files]}}, stream)
os.replace({record!r} + '.part', {record!r})      # whole, or not there
signal.sigwait({{signal.SIGINT, signal.SIGTERM}})
'''


def stand_in(prefix, package, executable):
    """Install a stand-in ``executable`` of ``package`` under ``prefix`` (an ament prefix); returns the
    file it records its start in."""
    index = prefix / 'share' / 'ament_index' / 'resource_index' / 'packages'
    index.mkdir(parents=True, exist_ok=True)
    (index / package).write_text('')
    program = prefix / 'lib' / package / executable
    program.parent.mkdir(parents=True)
    record = prefix / f'{executable}.json'
    program.write_text(STAND_IN.format(python=sys.executable, package=package, record=str(record)))
    program.chmod(0o755)
    return record


@pytest.mark.slow
@pytest.mark.processes
def test_robot_launch_with_a_full_install_starts_the_robot_model_and_rviz(harness, launched, tmp_path):  # noqa: F811
    """Where robot_state_publisher and rviz2 are installed (stood in for here): robot_state_publisher gets
    the URDF of robot.yaml with the user's params_file over it, rviz:=true opens config/snakeboard.rviz,
    and Ctrl-C ends them with the rest."""
    full = tmp_path / 'full_install'
    records = {name: stand_in(full, name, name) for name in ('robot_state_publisher', 'rviz2')}
    mine = tmp_path / 'my_robot.yaml'
    mine.write_text(yaml.dump({'/**': {'ros__parameters': {'R': 0.25, 'joint_names': ['phi_front', 'phi_rear']}}}))
    run = launched('robot.launch.py', {'can_interface': 'virtual', 'can_channel': 'launch-viewers',
                                       'params_file': str(mine), 'rviz': 'true'}, prefixes=[full])
    wait_until(lambda: all(record.exists() for record in records.values()), 30.0, what='the viewers to start')
    model, viewer = (json.loads(records[name].read_text()) for name in ('robot_state_publisher', 'rviz2'))
    assert '__node:=robot_state_publisher' in model['argv']
    description = [p['/**']['ros__parameters']['robot_description'] for p in model['parameters']]
    assert description == [robot_urdf(robot_values([ROBOT_YAML, mine]))]
    assert 'phi_front' in description[0] and robot_values([ROBOT_YAML, mine])['R'] == 0.25
    view = Path(viewer['argv'][viewer['argv'].index('-d') + 1])
    assert view.read_text() == (CONFIG / 'snakeboard.rviz').read_text()
    assert param_get(harness, '/board_visualizer', ['R'], timeout=30.0) == {'R': 0.25}
    output = run.ctrl_c()
    reports = process_reports(output)
    assert {'robot_state_publisher-1', 'rviz2-1'} <= set(reports) and set(reports.values()) == {'finished cleanly'}, \
        output


def twin_displacement(gait_name):
    """One period of the gait from rest on the twin's own physics (the full dynamics, not the
    estimator's reduced model): the body displacement the simulated board must show per cycle."""
    values = load_parameters(ROBOT_YAML)
    plant = vis_plant(**{k: values[f'twin.{k}'] for k in ('m', 'j', 'R', 'H', 'm0', 'j0')})
    return plant.simulate(get_gait(gait_name)).final_pose


def cycle_mean(poses, start_ns, period_ns):
    """The mean measured (x, y) over one cycle [start, start + period): within a cycle the board swings
    by tenths of a metre, so only a cycle's mean shows its net motion, whatever the phase lag of a
    loaded machine between the generator's clock and the joints."""
    inside = [(p.pose.position.x, p.pose.position.y) for p in poses
              if start_ns <= stamp_ns(p.header.stamp) < start_ns + period_ns]
    assert len(inside) > 100, f'{len(inside)} measured poses in the cycle'
    return np.mean(inside, axis=0)


def gait_start_ns(diagnostics):
    for array in reversed(diagnostics):
        for status in array.status:
            value = next((kv.value for kv in status.values if kv.key == 'gait_start_ns'), '')
            if status.name.startswith('gait_generator') and value:
                return int(value)
    return None


@pytest.mark.slow
@pytest.mark.processes
def test_sim_launch_runs_the_named_gait_and_ctrl_c_ends_every_process_cleanly(harness, launched):
    """sim.launch.py gait:=KD_VS_2 (not the default gait): the generator runs that gait by itself
    (autostart), the twin's board drifts from one cycle to the next the way the full dynamics say,
    and Ctrl-C (the terminal's
    SIGINT to the group, launch's own, a second Ctrl-C 50 ms later) ends every process with status 0
    and no traceback, the drives disabled and not faulted."""
    gait = 'KD_VS_2'
    poses = harness.collect(PoseStamped, 'measured_pose', MEASURED_POSE_QOS)
    diagnostics = harness.collect(DiagnosticArray, '/diagnostics')
    run = launched('sim.launch.py', {'gait': gait, 'can_remote_port': free_port()})
    assert param_get(harness, '/gait_generator', ['gait', 'autostart'], timeout=30.0) == \
        {'gait': gait, 'autostart': True}, run.output()
    wait_until(lambda: gait_start_ns(diagnostics) is not None, 60.0, what='the gait to start')
    start, period_ns = gait_start_ns(diagnostics), int(get_gait(gait).period * 1e9)
    wait_until(lambda: poses and stamp_ns(poses[-1].header.stamp) > start + 2 * period_ns + 10**8, 90.0,
               what='measured poses over two cycles')
    moved = cycle_mean(poses, start + period_ns, period_ns) - cycle_mean(poses, start, period_ns)
    expected = twin_displacement(gait)                  # the heading starts and stays near 0 for KD_VS_2
    axis = int(np.argmax(np.abs(expected[:2])))
    assert np.sign(moved[axis]) == np.sign(expected[axis]) and 0.3 < moved[axis] / expected[axis] < 3, \
        (moved, expected, run.output()[-3000:])
    output = run.ctrl_c(then=signal.SIGINT, delay=0.05)
    reports = process_reports(output)
    assert len(reports) == 8 and set(reports.values()) == {'finished cleanly'}, output[-4000:]
    assert 'Traceback' not in output, output[-4000:]
    final = [line for line in output.splitlines() if 'motor_sim: final' in line]
    assert final and 'fault' not in final[-1] and final[-1].count('stopped') == 2, final


# ---- each program alone under the signals launch sends ------------------------------------------
SIGNAL_PATTERNS = {'SIGINT': (signal.SIGINT, None), 'SIGINT twice 50 ms apart': (signal.SIGINT, signal.SIGINT),
                   'SIGINT then SIGTERM': (signal.SIGINT, signal.SIGTERM)}


@pytest.mark.slow
@pytest.mark.processes
@pytest.mark.parametrize('pattern', sorted(SIGNAL_PATTERNS))
def test_every_long_running_program_exits_zero_on_the_signals_launch_sends(pattern, tmp_path):
    """Every node and long-running tool, started as ros2 run starts it, exits 0 without a traceback
    under SIGINT, SIGINT twice 50 ms apart, and SIGINT then SIGTERM (1 s later)."""
    first, second = SIGNAL_PATTERNS[pattern]
    robot = ['--ros-args', '--params-file', str(ROBOT_YAML)]
    commands = {'gait_generator': robot + ['--params-file', str(CONFIG / 'gait_generator.yaml')],
                'estimator': robot + ['--params-file', str(CONFIG / 'estimator.yaml')],
                'plant_sim': robot, 'can_bridge_node': robot,
                'board_visualizer': robot + ['--params-file', str(CONFIG / 'board_visualizer.yaml')],
                'recorder': robot + ['-p', f'output:={tmp_path / "bag"}'],
                'motor_sim': ['--channel', f'signals-{pattern}'], 'can_remote_server': ['--port', '0']}
    processes = {name: subprocess.Popen([str(BIN / name), *args], stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                                        text=True) for name, args in commands.items()}
    outputs = {}
    try:
        time.sleep(8.0)     # every one up: imports, rclpy, the numba kernels (no readiness signal in common)
        for process in processes.values():
            process.send_signal(first)
        if second is not None:
            time.sleep(0.05 if second == signal.SIGINT else 1.0)
            for process in processes.values():
                if process.poll() is None:
                    process.send_signal(second)
        for name, process in processes.items():
            try:
                outputs[name] = process.communicate(timeout=20)[0]
            except subprocess.TimeoutExpired:
                process.send_signal(signal.SIGUSR1)     # its stacks (snakeboard_gaits.console), for the report
                time.sleep(0.5)
                process.kill()
                outputs[name] = process.communicate()[0]
    finally:
        for process in processes.values():
            if process.poll() is None:
                process.kill()
    codes = {name: p.returncode for name, p in processes.items()}
    assert set(codes.values()) == {0}, (codes, outputs)
    assert not [name for name, text in outputs.items() if 'Traceback' in text], outputs
    assert all('stopped on request' in text for text in outputs.values()), outputs


# ---- static checks of what the launch files name -------------------------------------------------
@pytest.mark.parametrize('node', ['gait_generator', 'estimator', 'board_visualizer', 'motion_planner'])
def test_package_files_set_only_declared_parameters_with_valid_values(node):
    """rclpy ignores a name no node declares: a typo in a package file would pass unnoticed."""
    node_class, (file_name,) = NODES[node]
    declared = {p.name: p for p in node_class.PARAMETERS}
    values = load_parameters(CONFIG / file_name)
    assert set(values) <= set(declared), sorted(set(values) - set(declared))
    for name, value in values.items():
        param = declared[name]
        assert param.check is None or param.check(param.convert(value)) is None, (name, value)


def test_robot_yaml_provides_every_shared_parameter_with_a_valid_value():
    values = load_parameters(ROBOT_YAML)
    for param in COMMON_PARAMETERS:
        assert param.name in values, f'robot.yaml lacks {param.name}'
        assert param.check is None or param.check(param.convert(values[param.name])) is None, param.name


def test_every_console_script_is_a_program_and_installed():
    tree = ast.parse((REPO / 'setup.py').read_text())
    scripts = next(ast.literal_eval(n.value) for n in ast.walk(tree) if isinstance(n, ast.Assign)
                   and any(getattr(t, 'id', '') == 'CONSOLE_SCRIPTS' for t in n.targets))
    assert {s.split('=')[0].strip(): s.split('=')[1].strip() for s in scripts} == \
        {name: f'snakeboard_gaits.console:{name}' for name in console.PROGRAMS}
    for module, _ in console.PROGRAMS.values():
        assert callable(importlib.import_module(module).main), module


def test_what_the_launch_files_import_from_the_package_exists():
    checked = 0
    for path in LAUNCH.glob('*.launch.py'):
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.ImportFrom) and node.module.startswith('snakeboard_gaits'):
                module = importlib.import_module(node.module)
                assert all(hasattr(module, alias.name) for alias in node.names), (path.name, node.module)
                checked += 1
    assert checked >= 2


# ---- the robot flow, against CiA 402 drives this package did not write ---------------------------
def generator_sees(diagnostics, state):
    """Whether the generator's newest diagnostics report the bridge in ``state``."""
    for array in reversed(diagnostics):
        for status in array.status:
            if status.name.startswith('gait_generator'):
                return next((kv.value for kv in status.values if kv.key == 'bridge'), '').startswith(state)
    return False


def reference_drive_status(drives):
    """The reference drives' status lines (asked for on their stdin)."""
    drives.stdin.write('status\n')
    drives.stdin.flush()
    return [drives.stdout.readline().strip() for _ in range(2)]


@pytest.mark.slow
@pytest.mark.processes
def test_robot_flow_with_reference_drives_runs_a_gait_and_ends_cleanly(harness, launched):
    """The README's robot flow, as a lab runs it: robot.launch.py on the bus of two strictly conforming
    CiA 402 drives (test/cia402_reference_drive.py), `ros2 lifecycle set /can_bridge configure`, then
    `activate`, `/gait_generator/start` (the named gait moves the joints), `/stop`, `/can_bridge/estop`
    (then `/gait_generator/start` is refused with the bridge's reason), Ctrl-C: every process exits 0
    and the drives stand disabled without a fault."""
    from sensor_msgs.msg import JointState
    from std_srvs.srv import Trigger

    from snakeboard_gaits.drives.remote_bus import RemoteBusServer

    from ros_helpers import lifecycle_set
    states = harness.collect(JointState, 'joint_states')
    diagnostics = harness.collect(DiagnosticArray, '/diagnostics')
    with RemoteBusServer(timeout=20.0) as server:
        drives = subprocess.Popen([sys.executable, str(REPO / 'test' / 'cia402_reference_drive.py'), '--interface',
                                   'remote', '--channel', server.url], stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                                  text=True)
        try:
            assert 'reference CiA 402 drives' in drives.stdout.readline()
            run = launched('robot.launch.py', {'gait': 'KD_VS_2', 'can_interface': 'remote', 'can_channel': server.url,
                                               'params_file': str(CONFIG / 'remote_bus.yaml')})
            assert lifecycle_set(harness, '/can_bridge', 'configure', timeout=30.0)[0], run.output()[-3000:]
            assert lifecycle_set(harness, '/can_bridge', 'activate')[0], run.output()[-3000:]
            # what an operator sees first: the generator's diagnostics naming the bridge's state (the
            # two processes discover each other on their own, in up to ~3 s)
            wait_until(lambda: generator_sees(diagnostics, 'active'), 30.0,
                       what='the generator to see the bridge active')
            started = harness.call(Trigger, '/gait_generator/start', timeout=30.0)
            assert started.success and 'KD_VS_2' in started.message, started.message
            wait_until(lambda: states and max(abs(p) for p in states[-1].position) > 0.2, 20.0,
                       what='the joints to move in the gait')
            assert harness.call(Trigger, '/gait_generator/stop').success
            assert harness.call(Trigger, '/can_bridge/estop').success
            refused = harness.call(Trigger, '/gait_generator/start')
            assert not refused.success and 'estop' in refused.message, refused.message
            output = run.ctrl_c(then=signal.SIGINT, delay=0.05)
            reports = process_reports(output)
            assert len(reports) == 5 and set(reports.values()) == {'finished cleanly'}, output[-4000:]
            assert 'Traceback' not in output, output[-4000:]
            status = reference_drive_status(drives)
            assert all(('switch on disabled' in line or 'ready to switch on' in line) and 'error 0x0000' in line
                       and 'powered' not in line for line in status), status
        finally:
            drives.send_signal(signal.SIGINT)
            drives.communicate(timeout=15)
