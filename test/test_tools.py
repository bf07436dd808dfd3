"""The command-line tools as a user runs them: both install layouts, --help, JSON, errors, pictures."""
import json
import os
import subprocess
import sys
from importlib.metadata import entry_points
from pathlib import Path

import numpy as np
import pytest

from snakeboard_gaits.config import load_parameters
from snakeboard_gaits.gaits import ExpressionGait, get_gait, get_spec
from snakeboard_gaits.mechanics import make_model, simulate

ROOT = Path(__file__).resolve().parents[1]
VENV_BIN = Path(sys.executable).parent
ROS_LAYOUT = ROOT / 'install' / 'snakeboard_gaits' / 'lib' / 'snakeboard_gaits'
SCRIPTS = sorted(ep.name for ep in entry_points(group='console_scripts')
                 if ep.value.startswith('snakeboard_gaits.'))
PAPER = ['--param', 'm=1', '--param', 'j=1', '--param', 'R=1', '--param', 'H=1', '--param', 'm0=0',
         '--param', 'j0=0']


def run(tool, *args, layout=VENV_BIN, check=True):
    proc = subprocess.run([str(layout / tool), *args], capture_output=True, text=True, timeout=120,
                          env=dict(os.environ))
    if check:
        assert proc.returncode == 0, proc.stderr
    return proc


def test_every_console_script_is_registered():
    assert {'simulate_gait', 'plot_gait', 'list_gaits', 'gait_generator', 'estimator'} <= set(SCRIPTS)
    assert 'can_bridge' not in SCRIPTS          # python-can owns that name in a venv's bin/


@pytest.mark.parametrize('tool', SCRIPTS)
def test_every_tool_answers_help_in_both_layouts(tool):
    for layout in (VENV_BIN, ROS_LAYOUT):
        if not (layout / tool).exists():
            pytest.fail(f'{tool} missing from {layout.name}: run scripts/setup')
        proc = run(tool, '--help', layout=layout)
        assert 'usage' in proc.stdout.lower(), proc.stdout


@pytest.mark.parametrize('layout', [VENV_BIN, ROS_LAYOUT])
def test_simulate_gait_json_equals_the_library(layout):
    out = json.loads(run('simulate_gait', '--gait', 'KD_VS_1', *PAPER, '--json', layout=layout).stdout)
    res = simulate(make_model('vis', m=1, j=1, R=1, H=1), get_gait('KD_VS_1'))
    np.testing.assert_allclose([out['x'], out['y'], out['theta']], res.final_pose, atol=1e-12)
    np.testing.assert_allclose(out['zeta'], res.zeta[-1], atol=1e-12)
    np.testing.assert_allclose(np.add(out['geometric'], out['dynamic']), out['zeta'], atol=1e-12)
    assert abs(out['rho'] - res.rho[-1]) < 1e-12
    assert out['x'] > 0.2 and abs(out['y']) < 1e-9        # KD_VS_1 moves in +x, exactly


def test_stated_parameters_and_the_gait_system_are_used():
    out = json.loads(run('simulate_gait', '--gait', 'KD_OS_2', '--stated-params', '--json').stdout)
    spec = get_spec('KD_OS_2')
    assert out['system'] == 'os' and out['params'] == {k: float(v) for k, v in spec.params.items()}
    res = simulate(make_model('os', **spec.params), get_gait('KD_OS_2'))
    np.testing.assert_allclose([out['x'], out['y'], out['theta']], res.final_pose, atol=1e-12)
    assert out['y'] > 0.05                              # Ostrowski's gait: +y
    robot = json.loads(run('simulate_gait', '--gait', 'KD_OS_2', '--json').stdout)
    assert robot['system'] == 'os' and robot['params']['H'] == load_parameters()['H']


def test_simulate_gait_expressions_cycles_and_os():
    args = ['--system', 'os', '--param', 'M=1', '--param', 'H=1', '--param', 'Jr=0.1', '--param',
            'Jw=0.01', '--phi1', 'pi/4*cos(t)', '--phi2', 'pi/2*sin(t)', '--cycles', '2', '--json']
    out = json.loads(run('simulate_gait', *args).stdout)
    res = simulate(make_model('os', M=1, H=1, Jr=0.1, Jw=0.01),
                   ExpressionGait('pi/4*cos(t)', 'pi/2*sin(t)'), cycles=2)
    np.testing.assert_allclose([out['x'], out['y'], out['theta']], res.final_pose, atol=1e-12)
    assert out['x'] < -0.5 and out['t_end'] == pytest.approx(4 * np.pi)


@pytest.mark.parametrize('args, message', [
    (['--gait', 'NOPE'], 'known gaits: PD_VS_1'),
    (['--phi1', "__import__('os')", '--phi2', 't'], "unknown function '__import__'"),
    (['--phi1', "__import__('os').system('true')", '--phi2', 't'], 'only plain function names'),
    (['--phi1', 't'], '--phi1 and --phi2 go together'),
    (['--gait', 'KD_VS_1', '--param', 'mass=2'], 'unknown parameter'),
    (['--gait', 'KD_VS_1', '--param', 'm=heavy'], 'is not a number'),
    (['--gait', 'KD_VS_1', '--param', 'R=-1'], 'must be > 0'),
    (['--system', 'os', '--phi1', 'pi/5*(1 - 2*sin(t)**2) - pi/3', '--phi2', 'pi/3*sin(t)'],
     'at t = 1.244'),       # margin 0.05 at phi1 = -(pi/2 - 0.025): cos 2t = -0.794, before the wall
])
def test_bad_input_is_a_clear_usage_error(args, message):
    proc = run('simulate_gait', *args, check=False)
    assert proc.returncode == 2 and message in proc.stderr and 'Traceback' not in proc.stderr


def test_plot_gait_writes_a_picture_and_the_maps(tmp_path):
    gait_png, maps_png = tmp_path / 'kd.png', tmp_path / 'maps.png'
    run('plot_gait', '--gait', 'KD_VS_3', *PAPER, '--grid', '41', '-o', str(gait_png))
    run('plot_gait', '--maps', '--system', 'os', '--grid', '41', '-o', str(maps_png))
    for path in (gait_png, maps_png):
        assert path.read_bytes()[:8] == b'\x89PNG\r\n\x1a\n' and path.stat().st_size > 20000


def test_plan_motion_json_ends_at_the_goal_and_its_cycles_are_the_generator_expressions(tmp_path):
    png = tmp_path / 'plan.png'
    out = json.loads(run('plan_motion', '--goal', '0.2', '-0.1', '0.5', '--start', '1', '1', '0.3', '--json',
                         '--png', str(png)).stdout)
    final = out['predicted_final']
    np.testing.assert_allclose([final['x'], final['y'], final['theta']], [0.2, -0.1, 0.5], atol=1e-6)
    assert len(out['cycles']) >= 1 and out['cycles'][-1]['predicted'] == final
    cycle = out['cycles'][0]
    gait = ExpressionGait(cycle['phi1'], cycle['phi2'], period=cycle['period'])
    model = make_model('vis', **{k: load_parameters()[k] for k in ('m', 'j', 'R', 'H', 'm0', 'j0')})
    moved = simulate(model, gait, singular_margin=None).final_pose
    np.testing.assert_allclose(moved, [cycle['displacement'][k] for k in ('x', 'y', 'theta')], atol=1e-7)
    assert png.read_bytes()[:8] == b'\x89PNG\r\n\x1a\n'


@pytest.mark.parametrize('args, message', [
    (['--goal', '5', '0', '0'], 'more than max_cycles = 60'),
    (['--goal', 'nan', '0', '0'], 'three finite numbers'),
    (['--goal', '0.1', '0', '0', '--period', '0'], '--period must be a positive'),
])
def test_plan_motion_refuses_what_it_cannot_plan_with_the_reason(args, message):
    proc = run('plan_motion', *args, check=False)
    assert proc.returncode == 2 and message in proc.stderr and 'Traceback' not in proc.stderr
