"""list_gaits: --help, --json, --system, and a clear error for an unknown name."""
import json
import subprocess
import sys

import numpy as np

from snakeboard_gaits.gaits.library import gait_names, get_spec
from snakeboard_gaits.mechanics import simulate


def run(*args):
    return subprocess.run([sys.executable, '-m', 'snakeboard_gaits.tools.list_gaits', *args],
                          capture_output=True, text=True, timeout=300)


def test_help():
    out = run('--help')
    assert out.returncode == 0 and '--json' in out.stdout and '--system' in out.stdout


def test_json_listing_of_one_system_without_analysis():
    out = run('--json', '--system', 'os', '--no-analysis')
    assert out.returncode == 0, out.stderr
    rows = json.loads(out.stdout)
    assert [row['name'] for row in rows] == gait_names('os')
    for row in rows:
        spec = get_spec(row['name'])
        assert row['system'] == 'os' and row['family'] == spec.family and row['period'] == spec.period
        assert row['claimed'] == str(spec.claimed) and (row['phi1'], row['phi2']) == spec.describe()


def test_json_analysis_matches_an_independent_simulation():
    out = run('--json', 'KD_OS_1', 'PD_VS_3')
    assert out.returncode == 0, out.stderr
    rows = {row['name']: row for row in json.loads(out.stdout)}
    for name, row in rows.items():
        spec = get_spec(name)
        pose = simulate(spec.model(), spec.build()).final_pose
        np.testing.assert_allclose([row['displacement'][k] for k in ('x', 'y', 'theta')], pose, atol=1e-9)
        assert row['classification'] == spec.expected_class and len(row['volumes']) == 3


def test_text_output_and_unknown_name():
    out = run('PK_OS_1')
    assert out.returncode == 0 and 'PK_OS_1' in out.stdout and 'classified PK' in out.stdout
    bad = run('NOPE')
    assert bad.returncode != 0 and 'unknown gait' in bad.stderr and 'KD_VS_1' in bad.stderr
    assert 'Traceback' not in bad.stderr
