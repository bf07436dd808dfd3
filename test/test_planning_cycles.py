"""Rest-to-rest cycles on robot.yaml's board: every member of the family starts and ends still at home;
its effort is |p|^2; its expressions are the generator's gait; a solved cycle moves the full dynamics
(an independent integration) as requested and leaves the board at rest; requests beyond the limits are
refused with the reason; the cycle map has the board's mirror symmetry."""
import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from snakeboard_gaits.config import load_parameters, model_from_parameters
from snakeboard_gaits.gaits.expression import ExpressionGait
from snakeboard_gaits.gaits.feasibility import Limits
from snakeboard_gaits.plant import vis_plant
from snakeboard_gaits.planning.cycles import CycleError, CycleMap, RestToRestFamily, prove_cycle, solve_cycle

PARAMS = load_parameters()
MODEL = model_from_parameters(PARAMS, system='vis')
LIMITS = Limits.from_parameters(PARAMS)
FAMILY = RestToRestFamily()
MAP = CycleMap(MODEL, FAMILY, LIMITS)
L = MODEL.params['R'] + MODEL.params['H']
PARAMETERS = arrays(float, FAMILY.size, elements=st.floats(-1.0, 1.0))


@given(PARAMETERS, st.floats(0.5, 10.0), st.tuples(st.floats(-1, 1), st.floats(-1, 1)))
def test_every_cycle_starts_and_ends_still_at_home(p, period, home):
    family = RestToRestFamily(period=period, home=home)
    r, rdot, rddot = family.gait(p).evaluate(np.array([0.0, period]))
    np.testing.assert_allclose(r, np.tile(home, (2, 1)), atol=1e-12)
    np.testing.assert_allclose(rdot, 0.0, atol=1e-11)
    np.testing.assert_allclose(rddot, 0.0, atol=1e-9)


@given(PARAMETERS)
def test_the_effort_is_the_squared_norm_of_the_parameters(p):
    t = np.linspace(0.0, FAMILY.period, 4096, endpoint=False)
    rdot = FAMILY.gait(p).evaluate(t)[1]
    numeric = np.sum(rdot**2) * (FAMILY.period / t.size)       # exact for trigonometric polynomials
    assert numeric == pytest.approx(FAMILY.effort(p), rel=1e-9, abs=1e-12)


@settings(max_examples=20)
@given(PARAMETERS)
def test_the_expressions_the_generator_receives_are_the_cycle(p):
    phi1, phi2 = FAMILY.expressions(p)
    t = np.linspace(0.0, FAMILY.period, 37)
    mine = FAMILY.gait(p).evaluate(t)
    theirs = ExpressionGait(phi1, phi2, period=FAMILY.period).evaluate(t)
    for a, b in zip(mine, theirs):
        np.testing.assert_allclose(b, a, atol=1e-12)


REQUESTS = [(0.08, 0.0, 0.0), (-0.08, 0.0, 0.0), (0.0, 0.1, 0.0), (0.0, -0.05, 0.0), (0.0, 0.0, 0.5),
            (0.0, 0.0, -0.3), (0.03, 0.03, 0.2), (-0.02, 0.04, -0.4), (0.002, 0.0, 0.0), (0.0, 0.0, 0.01)]


@pytest.mark.parametrize('request_', REQUESTS)
def test_a_solved_cycle_moves_the_full_dynamics_as_requested_and_stops_it(request_):
    cycle = solve_cycle(MAP, request_)
    scale = np.array([L, L, 1.0])
    np.testing.assert_allclose(cycle.displacement / scale, np.array(request_) / scale, atol=1e-7)
    assert abs(cycle.rho_end) < 1e-7
    full = vis_plant(**MODEL.params).simulate(cycle.gait)         # Euler-Lagrange with multipliers
    np.testing.assert_allclose(full.final_pose / scale, np.array(request_) / scale, atol=1e-6)
    np.testing.assert_allclose(full.base_velocity[-1], 0.0, atol=1e-6)   # at rest: nothing coasts on
    assert MAP.excess(cycle.params) <= 1.0
    assert prove_cycle(MAP, cycle) == []


def test_a_request_beyond_the_limits_is_refused_with_the_reason():
    with pytest.raises(CycleError, match=r'within the limits: .*times its tightest limit|short'):
        solve_cycle(MAP, (0.4, 0.0, 0.0))


@pytest.mark.parametrize('bad', [(np.nan, 0, 0), (0, np.inf, 0), (1.0, 2.0)])
def test_meaningless_requests_are_refused(bad):
    with pytest.raises(ValueError, match='three finite numbers'):
        solve_cycle(MAP, bad)


def test_a_coasting_board_is_moved_as_requested_and_stopped():
    """Closed loop: a board still moving at home gets a cycle that cancels its momentum."""
    rho0 = 0.05 * L / (MAP.scale[3] * 10)          # about 5 mm of coasting per period
    cycle = solve_cycle(MAP, (0.03, 0.0, 0.1), rho0=rho0)
    assert cycle.rho0 == rho0
    np.testing.assert_allclose(cycle.displacement, (0.03, 0.0, 0.1), atol=1e-7 * L)
    assert abs(cycle.rho_end) < 1e-7
    coasting = MAP.outcome(np.zeros(FAMILY.size), rho0)[0]
    assert abs(coasting[0]) > 1e-3 and abs(coasting[3] - rho0) < 1e-12   # still: it coasts, rho unchanged


def test_the_warm_start_is_taken_when_it_converges():
    cycle = solve_cycle(MAP, (0.05, 0.0, 0.0))
    again = solve_cycle(MAP, (0.051, 0.0, 0.0), warm=cycle.params)
    assert np.linalg.norm(again.params - cycle.params) < 0.1 * np.linalg.norm(cycle.params)


@settings(max_examples=10)
@given(arrays(float, FAMILY.size, elements=st.floats(-0.6, 0.6)))
def test_the_mirrored_cycle_gives_the_mirrored_displacement(p):
    """Mirror y -> -y maps (phi1, phi2) -> (-phi1, -phi2), the family's p -> -p (home 0), and the
    displacement (x, y, theta) -> (x, -y, -theta); the momentum integral is even."""
    assume(MODEL.margin(FAMILY.gait(p).evaluate(np.linspace(0, FAMILY.period, 400))[0]).min() > 0.05)
    a, _ = MAP.outcome(p)
    b, _ = MAP.outcome(-p)
    np.testing.assert_allclose(b, a * np.array([1, -1, -1, 1]), atol=1e-9)
