"""Gait synthesis on robot.yaml's board: the gait found moves the board as requested (checked by the
full dynamics), keeps every limit between samples too, and a target beyond one cycle's reach is refused
with the reason; the displacement map has the board's mirror and relabelling symmetries."""
import numpy as np
import pytest
from hypothesis import Phase, assume, example, given, settings
from hypothesis import strategies as st

from snakeboard_gaits.config import load_parameters, model_from_parameters
from snakeboard_gaits.gaits.feasibility import Limits, violations
from snakeboard_gaits.plant import vis_plant
from snakeboard_gaits.planning.synthesis import (FourierFamily, UnreachableError, displacement, length_scale,
                                                 reachable_slice, synthesize)

PARAMS = load_parameters()
MODEL = model_from_parameters(PARAMS, system='vis')
LIMITS = Limits.from_parameters(PARAMS)
FAMILY = FourierFamily()
SCALE = np.array([length_scale(MODEL), length_scale(MODEL), 1.0])
P = np.array([0.5, 0.2, -0.3, 0.1, 0.4, -0.2, 0.3, 0.25])    # a gait of the family, clear of the singular set


def test_the_synthesized_gait_moves_the_full_dynamics_as_requested_within_the_limits():
    target = (0.02, 0.01, 0.05)
    result = synthesize(MODEL, target, LIMITS)
    assert result.error < 1e-6
    assert violations(result.gait, LIMITS, model=MODEL) == []
    full = vis_plant(**MODEL.params).simulate(result.gait)
    np.testing.assert_allclose(full.final_pose / SCALE, np.array(target) / SCALE, atol=1e-6)


# no shrinking: a synthesis takes seconds, and shrinking a failure took over five minutes
@settings(max_examples=8, phases=[Phase.explicit, Phase.reuse, Phase.generate])
@given(st.tuples(st.floats(-0.04, 0.04), st.floats(-0.015, 0.015), st.floats(-0.06, 0.06)))
@example((0.0, 0.0078125, 0.052734375))         # dx = 0: sine-only starts, once a singular search
@example((0.003133262202521976, -0.0012420688309732943, 0.02687930296943146))   # only the third start
def test_reachable_targets_are_met_within_the_tolerance(target):
    assume(np.max(np.abs(np.array(target) / SCALE)) > 1e-3)
    result = synthesize(MODEL, target, LIMITS)
    for achieved in (result.achieved, displacement(MODEL, FAMILY, result.params, tol=1e-12)[0]):
        np.testing.assert_allclose(achieved / SCALE, np.array(target) / SCALE, atol=1e-6)
    assert violations(result.gait, LIMITS, model=MODEL) == []


def test_a_target_beyond_one_cycle_is_refused_with_how_far_it_reaches():
    with pytest.raises(UnreachableError, match=r'out of reach: .* at most 0\.\d+ of it'):
        synthesize(MODEL, (1000.0, 0.0, 0.0), LIMITS)


def test_a_reachable_slice_lies_on_its_rays_and_its_boundary_is_reached_on_the_full_dynamics():
    # The (dx, dtheta) plane of one harmonic (fast): each point is the farthest found along its
    # direction (scaled coordinates), and 90 % of a nonzero one is synthesized by the other search
    # (least effort, not farthest), proven within the limits and confirmed by the full dynamics.
    family = FourierFamily(harmonics=1)
    points = reachable_slice(MODEL, LIMITS, axes=(0, 2), directions=3, family=family)
    angles = np.arange(3) * 2 * np.pi / 3
    scaled = points / SCALE
    assert np.all(points[:, 1] == 0.0)
    radius = np.hypot(scaled[:, 0], scaled[:, 2])
    np.testing.assert_allclose(scaled[:, [0, 2]], radius[:, None] * np.column_stack([np.cos(angles), np.sin(angles)]),
                               atol=1e-12)
    assert np.count_nonzero(radius > 1e-3) >= 2, points
    target = 0.9 * points[np.argmax(radius)]
    result = synthesize(MODEL, target, LIMITS, family=family)
    assert violations(result.gait, LIMITS, model=MODEL) == []
    full = vis_plant(**MODEL.params).simulate(result.gait)
    np.testing.assert_allclose(full.final_pose / SCALE, target / SCALE, atol=1e-6)


@pytest.mark.parametrize('target, error', [((0.0, 0.0, 0.0), UnreachableError), ((np.nan, 0, 0), ValueError),
                                           ((1.0, 2.0), ValueError)])
def test_meaningless_targets_are_refused(target, error):
    with pytest.raises(error):
        synthesize(MODEL, target, LIMITS)


def test_mirrored_and_relabelled_gaits_give_the_mirrored_and_turned_displacement():
    dx, dy, dtheta = displacement(MODEL, FAMILY, P, tol=1e-12)[0]
    assert min(abs(dx), abs(dy), abs(dtheta)) > 1e-4
    mirrored = displacement(MODEL, FAMILY, FAMILY.mirrored(P), tol=1e-12)[0]
    np.testing.assert_allclose(mirrored, (dx, -dy, -dtheta), atol=1e-10)
    swapped = P.reshape(2, -1)[::-1].ravel()                 # front and rear joints exchanged
    np.testing.assert_allclose(displacement(MODEL, FAMILY, swapped, tol=1e-12)[0], (-dx, -dy, dtheta), atol=1e-10)


def test_from_rest_the_displacement_does_not_depend_on_the_period():
    slow = FourierFamily(period=4 * np.pi)
    np.testing.assert_allclose(displacement(MODEL, slow, P, tol=1e-12)[0],
                               displacement(MODEL, FAMILY, P, tol=1e-12)[0], atol=1e-10)


def test_the_effort_is_the_integral_of_the_squared_joint_speed():
    t = np.linspace(0.0, FAMILY.period, 20001)
    speed2 = np.sum(FAMILY.gait(P).evaluate(t)[1] ** 2, axis=-1)
    integral = np.sum(0.5 * (speed2[1:] + speed2[:-1]) * np.diff(t))
    assert FAMILY.effort(P) == pytest.approx(integral, rel=1e-9)
