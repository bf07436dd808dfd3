"""Planning over rest-to-rest cycles, and the closed loop on the digital twin.

The planner: goals up to 1 m and any heading end where asked (in the model and on an independent
integration of the same board), consecutive cycles join at rest, the cycle count is the fewest within
the step bound. The closed loop: on the twin with robot.yaml's default mismatch (centre link with mass,
motion-capture noise) it reaches goals within 0.5 m and any heading to 1 cm / 0.05 rad, where the
open loop on the same goals does not.
"""
import numpy as np
import pytest
from hypothesis import Phase, given, settings
from hypothesis import strategies as st

from snakeboard_gaits.analysis.closed_loop import GoalPursuit, drive_to_goal, goal_error, momentum, settled_state
from snakeboard_gaits.config import load_parameters, model_from_parameters
from snakeboard_gaits.gaits.feasibility import Limits
from snakeboard_gaits.mechanics.se2 import compose, exp, log, wrap_angle
from snakeboard_gaits.plant import vis_plant
from snakeboard_gaits.plant.twin import Twin
from snakeboard_gaits.planning.cycles import CycleMap, RestToRestFamily
from snakeboard_gaits.planning.planner import MAX_STEP, PlanningError, cycle_count, plan, relative_goal

PARAMS = load_parameters()
MODEL = model_from_parameters(PARAMS, system='vis')
LIMITS = Limits.from_parameters(PARAMS)
FAMILY = RestToRestFamily()
MAP = CycleMap(MODEL, FAMILY, LIMITS)
INERTIAL = ('m', 'j', 'R', 'H', 'm0', 'j0')


def twin(params, noise=True, seed=0, pose0=(0.0, 0.0, 0.0)):
    """The twin as robot.yaml's twin section builds it (or with ``params``), optionally noise-free."""
    return Twin(vis_plant(**params), rate=PARAMS['twin.mocap.rate'], seed=seed, pose0=pose0,
                position_noise=PARAMS['twin.mocap.position_noise'] if noise else 0.0,
                angle_noise=PARAMS['twin.mocap.angle_noise'] if noise else 0.0)


TWIN_PARAMS = {k: PARAMS[f'twin.{k}'] for k in INERTIAL}
MODEL_PARAMS = {k: PARAMS[k] for k in INERTIAL}


@given(st.tuples(st.floats(-5, 5), st.floats(-5, 5), st.floats(-10, 10)))
def test_log_inverts_exp(g):
    g = np.array(g)
    np.testing.assert_allclose(exp(log(g)), g, atol=1e-12 * (1 + np.abs(g).max()))


# no shrinking: a plan takes about a second
@settings(max_examples=6, phases=[Phase.explicit, Phase.reuse, Phase.generate])
@given(st.floats(0.0, 1.0), st.floats(-np.pi, np.pi), st.floats(-np.pi, np.pi),
       st.tuples(st.floats(-2, 2), st.floats(-2, 2), st.floats(-np.pi, np.pi)))
def test_goals_up_to_a_metre_and_any_heading_are_planned_to_the_goal(distance, bearing, heading, start):
    start = np.array(start)
    goal = compose(start, (distance * np.cos(bearing), distance * np.sin(bearing), heading))
    planned = plan(MAP, start, goal)
    assert goal_error(planned.predicted_final, goal) == pytest.approx((0, 0), abs=1e-6)
    if distance > 1e-6 or abs(heading) > 1e-6:
        assert len(planned.cycles) >= cycle_count(log(relative_goal(start, goal)), MAX_STEP)
    pose = start
    for planned_cycle in planned.cycles:
        np.testing.assert_allclose(planned_cycle.start, pose)
        np.testing.assert_allclose(planned_cycle.predicted, compose(pose, planned_cycle.cycle.displacement))
        r, rdot, rddot = planned_cycle.cycle.gait.evaluate(np.array([0.0, FAMILY.period]))
        np.testing.assert_allclose(np.stack([r, rdot, rddot]), 0.0, atol=1e-9)   # joins at rest
        step = relative_goal(planned_cycle.start, planned_cycle.predicted)
        assert np.hypot(*step[:2]) <= MAX_STEP[0] + 1e-9 and abs(step[2]) <= MAX_STEP[1] + 1e-9
        pose = planned_cycle.predicted


def test_the_plan_drives_an_independent_integration_of_the_same_board_to_the_goal():
    """The planned cycles, run one after the other on the full dynamics of the model's own board
    (no noise, no mismatch), end at the goal: the plan is right, not only self-consistent."""
    goal = np.array([0.3, -0.2, 2.0])
    run = drive_to_goal(MODEL_PARAMS, LIMITS, FAMILY, twin(MODEL_PARAMS, noise=False), goal, closed_loop=False)
    distance, heading = run.error(run.true_final)
    assert distance < 2e-4 and heading < 1e-3
    assert run.cycles[-1].speed < 1e-4                   # and the board stopped there


@pytest.mark.parametrize('goal', [(np.nan, 0, 0), (0, 0, np.inf), (1, 2)])
def test_meaningless_goals_are_refused(goal):
    with pytest.raises(PlanningError, match='three finite numbers'):
        plan(MAP, (0, 0, 0), goal)


def test_a_goal_beyond_the_cycle_budget_is_refused_with_the_count_it_needs():
    with pytest.raises(PlanningError, match=r'at least 125 cycles .* more than max_cycles = 60'):
        plan(MAP, (0, 0, 0), (10.0, 0.0, 0.0))


def test_at_the_goal_and_at_rest_nothing_is_planned():
    assert plan(MAP, (0.1, 0.2, 0.3), (0.1, 0.2, 0.3)).cycles == []


def test_the_settled_state_and_momentum_recover_a_coasting_board():
    t = np.linspace(0.0, 0.5, 61)
    velocity = np.array([0.01, -0.02, 0.0])
    poses = np.array([0.2, 0.1, 1.0]) + t[:, None] * velocity
    pose, measured = settled_state(t, poses, 0.5, 0.5)
    np.testing.assert_allclose(pose, poses[-1], atol=1e-12)
    np.testing.assert_allclose(measured, velocity, atol=1e-12)
    G = MODEL.evaluate_fast(np.zeros((1, 2))).G[0]
    body = np.array([G[0], G[1], G[2]]) * 0.3                 # the model's own coasting with rho = 0.3
    c, s = np.cos(1.0), np.sin(1.0)
    assert momentum(MODEL, (0, 0), pose, (c * body[0] - s * body[1], s * body[0] + c * body[1], body[2])) \
        == pytest.approx(0.3)
    assert settled_state(t, poses, 2.0, 0.5) is None          # no frames in the window


GOALS = [(0.3, 0.2, 1.0), (-0.2, 0.4, -2.5), (0.0, -0.35, np.pi / 2)]


@pytest.mark.parametrize('goal', GOALS)
def test_the_closed_loop_reaches_goals_on_the_mismatched_twin_where_the_open_loop_does_not(goal):
    goal = np.array(goal)
    closed = drive_to_goal(MODEL_PARAMS, LIMITS, FAMILY, twin(TWIN_PARAMS), goal, closed_loop=True)
    assert closed.reached, closed.reason
    distance, heading = goal_error(closed.true_final, goal)
    assert distance <= 0.01 and heading <= 0.05
    # the identification found the twin's centre link (robot.yaml: m0 = 1 kg, j0 = 0.01 kg m^2)
    assert closed.cycles[-1].model['m0'] == pytest.approx(TWIN_PARAMS['m0'], rel=0.05)
    opened = drive_to_goal(MODEL_PARAMS, LIMITS, FAMILY, twin(TWIN_PARAMS), goal, closed_loop=False)
    assert not opened.reached
    assert goal_error(opened.true_final, goal)[0] > 0.03 or goal_error(opened.true_final, goal)[1] > 0.1


def test_without_identification_the_closed_loop_does_not_converge_on_the_mismatch():
    """Why the closed loop re-identifies: re-planning from the measured pose with the mismatched model
    alone does not bring the board within the tolerance in as many cycles."""
    goal = np.array(GOALS[0])
    run = drive_to_goal(MODEL_PARAMS, LIMITS, FAMILY, twin(TWIN_PARAMS), goal, closed_loop=True,
                        identify_model=False, max_cycles=8)
    assert not run.reached


def test_the_pursuit_is_done_after_max_cycles_and_says_so():
    pursuit = GoalPursuit(MODEL_PARAMS, LIMITS, FAMILY, (1.0, 0.0, 0.0), max_cycles=0)
    assert pursuit.next_cycle(np.zeros(3), np.zeros(3)) is None
    assert 'max_cycles = 0' in pursuit.run.reason and not pursuit.run.reached


def test_headings_are_compared_wrapped():
    assert goal_error((0, 0, np.pi - 1e-3), (0, 0, -np.pi + 1e-3))[1] == pytest.approx(2e-3)
    assert wrap_angle(relative_goal((0, 0, 3.0), (0, 0, -3.0))[2]) == pytest.approx(2 * np.pi - 6.0)
