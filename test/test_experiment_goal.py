"""run_experiment --goal on the simulated robot (simulated time, the whole chain: generator, CAN bridge
and controllers in lockstep, estimator, twin, recorder, and the motion planner fed /goal_pose as RViz
feeds it): in closed loop the twin with robot.yaml's default mismatch (a centre-link mass the model
lacks, motion-capture noise) arrives within the planner's tolerance; open loop the same goal is
missed; the summary (--json or the table) and the bag carry the goal, the plans and both paths.
Option errors are refused before anything starts."""
import contextlib
import io
import json
import math
import re
import subprocess
import sys

import pytest
from hypothesis import given
from hypothesis import strategies as st

from snakeboard_gaits.config import load_parameters
from snakeboard_gaits.recording import read_bag
from snakeboard_gaits.tools import plan_motion, run_experiment

GOAL = (0.1, 0.05, 0.3)
TOLERANCE = (0.01, 0.05)        # motion_planner.yaml's tolerance_position, tolerance_heading
ROBOT = load_parameters()


def drive(tmp_path, name, *extra):
    bag = tmp_path / name
    result = subprocess.run(
        [sys.executable, '-m', 'snakeboard_gaits.tools.run_experiment', '--goal', *map(str, GOAL), '--use-sim-time',
         '--feedback-rate', '50', '-o', str(bag), *extra], capture_output=True, text=True, timeout=900)
    return bag, result


def error_to_goal(pose):
    return (math.hypot(pose['x'] - GOAL[0], pose['y'] - GOAL[1]),
            abs(math.remainder(pose['theta'] - GOAL[2], 2 * math.pi)))


def test_closed_loop_reaches_the_goal_and_the_summary_and_bag_say_so(tmp_path):
    bag, result = drive(tmp_path, 'closed', '--json')
    assert result.returncode == 0, result.stderr[-3000:]
    values = json.loads(result.stdout.strip().splitlines()[-1])
    assert values['goal'] == dict(zip(('x', 'y', 'theta'), GOAL))
    assert values['state'] == 'reached' and values['closed_loop'] and values['faults'] == []
    assert values['bag'] == str(bag)
    # The twin's true pose is within the tolerance; the last motion-capture frame (what the summary's
    # error is of) adds its noise: at most 4 sigma on each axis.
    distance, heading = error_to_goal(values['true_final'])
    assert distance <= TOLERANCE[0] and heading <= TOLERANCE[1], values
    noise = 4 * math.hypot(ROBOT['twin.mocap.position_noise'], ROBOT['twin.mocap.position_noise'])
    assert values['error']['position'] <= TOLERANCE[0] + noise
    assert values['error']['heading'] <= TOLERANCE[1] + 4 * ROBOT['twin.mocap.angle_noise']
    assert error_to_goal(values['measured_final']) == pytest.approx(tuple(values['error'].values()))
    # One plan per cycle (the goal is reached before a further plan), every one in the bag.
    assert 1 <= values['cycles'] == len(values['planning_time']) == values['plans'], values
    topics = read_bag(bag, ['/goal_pose', '/planned_path', '/measured_pose', '/predicted_pose'])
    assert len(topics['/goal_pose']) == 1 and topics['/goal_pose'][0].msg.header.frame_id == 'odom'
    first_plan = topics['/planned_path'][0].msg.poses
    assert first_plan[-1].pose.position.x == pytest.approx(GOAL[0], abs=1e-6)
    last = topics['/measured_pose'][-1].msg.pose.position
    assert (last.x, last.y) == pytest.approx((values['measured_final']['x'], values['measured_final']['y']), abs=1e-9)
    # The model's online prediction is open loop (the estimator's model lacks the centre-link mass): it
    # ends elsewhere, which is why the planner re-plans from the measurement.
    assert error_to_goal(values['predicted_final'])[0] > TOLERANCE[0]
    assert (bag / 'analysis' / 'goal.png').stat().st_size > 10_000 and values['plot'].endswith('goal.png')


def test_open_loop_misses_the_goal_and_says_so(tmp_path):
    bag, result = drive(tmp_path, 'open', '--open-loop')
    assert result.returncode == 1, result.stderr[-3000:]          # not reached
    rows = dict(re.findall(r'^(\S.*?)\s{2,}(.*)$', result.stdout, flags=re.MULTILINE))
    assert rows['commanded'].endswith('open loop') and rows['CAN bridge faults'] == 'none'
    distance, heading = map(float, re.findall(r'[-+\d.]+(?= m| rad)', rows['final error']))
    assert distance > TOLERANCE[0] or heading > TOLERANCE[1], rows
    assert rows['goal outcome'].startswith('failed: plan complete')
    assert (bag / 'analysis' / 'goal.png').exists()


finite = st.floats(allow_nan=False, allow_infinity=False, width=32)
non_finite = st.sampled_from(['nan', 'inf', '-inf', '1e400'])


@given(st.lists(finite.map(repr), min_size=3, max_size=3), non_finite, st.integers(0, 2))
def test_a_goal_that_is_not_three_finite_numbers_is_refused_before_anything_starts(values, bad, index):
    values[index] = bad
    stderr = io.StringIO()
    with contextlib.redirect_stderr(stderr):
        assert run_experiment.main(['--goal', *values]) == 2
    assert '--goal needs three finite numbers' in stderr.getvalue()


@given(st.lists(st.floats(allow_nan=False), min_size=3, max_size=3))
def test_every_float_a_user_may_type_parses_as_a_goal(values):
    """Exponents, negative ones too (argparse alone takes '-1e-3' for an option); both tools with a goal."""
    texts = [repr(v) for v in values]
    assert run_experiment.build_parser().parse_args(['--goal', *texts]).goal == values
    args = plan_motion.build_parser().parse_args(['--goal', *texts, '--start', *texts])
    assert args.goal == values == args.start


@pytest.mark.parametrize('argv, reason', [
    (['--open-loop'], '--open-loop drives to a --goal'),
    (['--goal', '0.1', '0', '0', '--phi1', 'sin(t)', '--phi2', 'cos(t)'], 'no --phi1/--phi2')])
def test_goal_options_that_contradict_are_refused(argv, reason):
    stderr = io.StringIO()
    with contextlib.redirect_stderr(stderr):
        assert run_experiment.main(argv) == 2
    assert reason in stderr.getvalue()


def test_help_documents_the_goal_options():
    text = run_experiment.build_parser().format_help()
    assert '--goal X Y THETA' in text and '--open-loop' in text and '--json' in text
    assert all(word in text for word in ('motion planner', 'closed loop'))
