"""list_gaits: --help, --json, --system, and a clear error for an unknown name."""
import json
import subprocess
import sys

import numpy as np

from snakeboard_gaits.gaits.library import gait_names, get_spec
from snakeboard_gaits.mechanics import simulate
from snakeboard_gaits.tools.list_gaits import main


def test_help_from_the_command_line():
    out = subprocess.run([sys.executable, '-m', 'snakeboard_gaits.tools.list_gaits', '--help'],
                         capture_output=True, text=True, timeout=300)
    assert out.returncode == 0 and '--json' in out.stdout and '--system' in out.stdout


def run(capsys, *args):
    """main() in this process (the imports are paid once); returns (stdout, stderr, exit status)."""
    try:
        status = main(list(args))
    except SystemExit as exit_:
        status = exit_.code
    out, err = capsys.readouterr()
    return out, err, status or 0


def test_json_listing_of_one_system_without_analysis(capsys):
    out, err, status = run(capsys, '--json', '--system', 'os', '--no-analysis')
    assert status == 0, err
    rows = json.loads(out)
    assert [row['name'] for row in rows] == gait_names('os')
    for row in rows:
        spec = get_spec(row['name'])
        assert row['system'] == 'os' and row['family'] == spec.family and row['period'] == spec.period
        assert row['claimed'] == str(spec.claimed) and (row['phi1'], row['phi2']) == spec.describe()


def test_json_analysis_matches_an_independent_simulation_and_lists_limit_violations(tmp_path, capsys):
    config = tmp_path / 'robot.yaml'
    config.write_text('/**:\n  ros__parameters:\n    joint_names: [front_joint, rear_joint]\n'
                      '    system: vis\n    m: 1.0\n    j: 0.04\n    R: 0.2\n    H: 0.1\n'
                      '    limits: {position: 2.1, velocity: 4.0, acceleration: 40.0, singular_margin: 0.05}\n')
    out, err, status = run(capsys, '--json', '--config', str(config), 'KD_OS_1', 'PD_VS_2')
    assert status == 0, err
    rows = {row['name']: row for row in json.loads(out)}
    for name, row in rows.items():
        spec = get_spec(name)
        pose = simulate(spec.model(), spec.build()).final_pose
        np.testing.assert_allclose([row['displacement'][k] for k in ('x', 'y', 'theta')], pose, atol=1e-9)
        assert row['classification'] == spec.expected_class and len(row['volumes']) == 3
    assert rows['KD_OS_1']['robot_limits'] is None       # an OS gait: not the robot's joints
    # PD_VS_2: phi1 reaches pi/2 + pi/5 = 2.199 > 2.1 (phi2 reaches 2.094 < 2.1)
    (violation,) = rows['PD_VS_2']['robot_limits']
    assert violation.startswith('position limit: front_joint (phi1) reaches +2.199 rad')


def test_text_output_and_unknown_name(capsys):
    out, _, status = run(capsys, 'PK_OS_1')
    assert status == 0 and 'PK_OS_1' in out and 'classified PK' in out
    _, err, status = run(capsys, 'NOPE')
    assert status == 2 and 'unknown gait' in err and 'KD_VS_1' in err and 'Traceback' not in err
