"""The setpoint schedule: blends match their boundary states, plans never jump, limits are enforced."""
import numpy as np
import pytest

from snakeboard_gaits.gaits.base import Gait, SinusoidGait
from snakeboard_gaits.gaits.feasibility import Limits
from snakeboard_gaits.gaits.scheduler import InfeasibleMotionError, QuinticBlend, SetpointScheduler
from snakeboard_gaits.mechanics import make_model

LIMITS = Limits(position=2.4, velocity=4.0, acceleration=40.0, singular_margin=0.05)
DT = 1.0 / 200.0


def circle(amplitude=0.5, period=2.0 * np.pi, name='circle'):
    """phi1 = a sin t, phi2 = a cos t: a loop with nonzero velocity at phase 0."""
    return SinusoidGait([[amplitude], [0.0]], [[0.0], [amplitude]], period=period, name=name)


def stream(scheduler, t0, t1):
    """The setpoints a 200 Hz generator would publish on [t0, t1)."""
    times = t0 + DT * np.arange(int(round((t1 - t0) / DT)))
    samples = [scheduler.sample(t) for t in times]
    return (times, np.array([s.r for s in samples]), np.array([s.rdot for s in samples]),
            [s.phase for s in samples])


def assert_continuous(r, rdot, limits=LIMITS):
    """Between two messages the joints move at most v_max dt and the velocity changes at most a_max dt."""
    assert np.max(np.abs(np.diff(r, axis=0))) <= limits.velocity * DT * (1 + 1e-9)
    assert np.max(np.abs(np.diff(rdot, axis=0))) <= limits.acceleration * DT * (1 + 1e-9)
    assert np.max(np.abs(r)) <= limits.position and np.max(np.abs(rdot)) <= limits.velocity


def numeric_derivative(f, t, h=1e-6):
    return (f(t + h) - f(t - h)) / (2 * h)


# --- blends --------------------------------------------------------------------------------------
def test_quintic_matches_both_boundary_states():
    rng = np.random.default_rng(1)
    start, end = (tuple(rng.normal(size=(3, 2))) for _ in range(2))
    blend = QuinticBlend(0.3, 1.7, start, end, 'ramp_in')
    for t, state in ((0.3, start), (1.7, end)):
        for value, expected in zip(blend.evaluate(t), state):
            np.testing.assert_allclose(value, expected, atol=1e-12)


def test_quintic_rest_to_rest_is_minimum_jerk():
    p0, p1 = np.array([0.2, -0.4]), np.array([-1.0, 0.9])
    rest = np.zeros(2)
    blend = QuinticBlend(1.0, 3.0, (p0, rest, rest), (p1, rest, rest), 'ramp_out')
    t = np.linspace(1.0, 3.0, 41)
    s = ((t - 1.0) / 2.0)[:, None]
    np.testing.assert_allclose(blend.evaluate(t)[0], p0 + (p1 - p0) * (10 * s**3 - 15 * s**4 + 6 * s**5),
                               atol=1e-12)


def test_quintic_derivatives_are_consistent():
    rng = np.random.default_rng(2)
    blend = QuinticBlend(0.0, 2.0, tuple(rng.normal(size=(3, 2))), tuple(rng.normal(size=(3, 2))), 'x')
    t = np.linspace(0.1, 1.9, 7)
    np.testing.assert_allclose(numeric_derivative(lambda u: blend.evaluate(u)[0], t), blend.evaluate(t)[1],
                               atol=1e-6)
    np.testing.assert_allclose(numeric_derivative(lambda u: blend.evaluate(u)[1], t), blend.evaluate(t)[2],
                               atol=1e-6)


# --- plans ---------------------------------------------------------------------------------------
def test_start_from_measured_enters_the_gait_exactly_and_never_jumps():
    scheduler = SetpointScheduler(LIMITS, ramp_time=1.0)
    measured = np.array([0.4, -0.3])
    gait = circle()
    t_gait = scheduler.start(10.0, gait, cycles=0, measured=measured)
    first = scheduler.sample(10.0)
    np.testing.assert_allclose(first.r, measured)
    np.testing.assert_allclose(first.rdot, 0.0)
    assert first.phase == 'ramp_in' and t_gait >= 11.0
    times, r, rdot, phases = stream(scheduler, 10.0, t_gait + 3 * gait.period)
    assert_continuous(r, rdot)
    in_gait = np.array(phases) == 'gait'
    expected = gait.evaluate(times[in_gait] - t_gait)
    np.testing.assert_allclose(r[in_gait], expected[0], atol=1e-12)
    np.testing.assert_allclose(rdot[in_gait], expected[1], atol=1e-12)
    assert scheduler.sample(t_gait + 2.5 * gait.period).cycle == 2


def test_a_start_whose_checks_took_long_begins_when_they_are_done_not_in_the_past():
    # The generator asks at t = 5; the checks end at 6.2 (a busy machine). Begun at 5, the first
    # setpoint published (at 6.2) would be 1.2 s into the ramp: a jump from the hold. Begun at 6.2,
    # the stream from the old hold on is continuous and the whole ramp runs.
    scheduler = SetpointScheduler(LIMITS, ramp_time=1.0)
    hold = np.array([0.3, -0.2])
    scheduler.hold(0.0, hold)
    gait = circle(period=2.0)
    t_gait = scheduler.start(5.0, gait, cycles=1, ready=lambda: 6.2)
    assert scheduler.begins == pytest.approx(6.2) and t_gait == pytest.approx(6.2 + 1.0)
    times, r, rdot, phases = stream(scheduler, 6.2, t_gait + gait.period + 5.0)
    np.testing.assert_allclose(r[0], hold, atol=1e-12)
    assert phases[0] == 'ramp_in' and phases[-1] == 'holding'
    assert_continuous(np.vstack([hold, r]), np.vstack([np.zeros(2), rdot]))
    # A switch keeps its time: its start state is the running gait's at t, which moves on.
    t_second = scheduler.start(t_gait + 0.5, circle(0.6, period=2.0), ready=lambda: t_gait + 9.0)
    assert scheduler.begins == pytest.approx(t_gait + 0.5) and t_second < t_gait + 9.0


def test_cycles_end_on_a_ramp_to_home_and_hold():
    home = np.array([0.1, -0.1])
    scheduler = SetpointScheduler(LIMITS, home=home, ramp_time=1.0)
    gait = circle(period=2.0)
    t_gait = scheduler.start(0.0, gait, cycles=2)
    times, r, rdot, phases = stream(scheduler, 0.0, t_gait + 2 * gait.period + 10.0)
    assert_continuous(r, rdot)
    assert phases[-1] == 'holding' and 'ramp_out' in phases
    np.testing.assert_allclose(r[-1], home, atol=1e-12)
    np.testing.assert_allclose(rdot[-1], 0.0, atol=1e-12)
    assert not scheduler.moving(times[-1]) and scheduler.moving(t_gait)


def test_switch_while_running_has_no_jump_and_reaches_the_new_gait():
    scheduler = SetpointScheduler(LIMITS, ramp_time=1.0)
    first, second = circle(0.5, name='first'), circle(0.8, period=3.0, name='second')
    t_first = scheduler.start(0.0, first)
    before = stream(scheduler, 0.0, t_first + 2.345)
    t_second = scheduler.start(t_first + 2.345, second)
    after = stream(scheduler, t_first + 2.345, t_second + 2 * second.period)
    r, rdot = np.vstack([before[1], after[1]]), np.vstack([before[2], after[2]])
    assert_continuous(r, rdot)
    assert after[3][0] == 'switch'
    in_gait = np.array(after[3]) == 'gait'
    np.testing.assert_allclose(after[1][in_gait], second.evaluate(after[0][in_gait] - t_second)[0], atol=1e-12)


def test_stop_ramps_home_without_a_jump():
    scheduler = SetpointScheduler(LIMITS, ramp_time=1.0)
    t_gait = scheduler.start(0.0, circle())
    before = stream(scheduler, 0.0, t_gait + 1.0)
    assert scheduler.stop(t_gait + 1.0) is None
    after = stream(scheduler, t_gait + 1.0, t_gait + 12.0)
    assert_continuous(np.vstack([before[1], after[1]]), np.vstack([before[2], after[2]]))
    assert after[3][0] == 'ramp_out' and after[3][-1] == 'holding'
    np.testing.assert_allclose(after[1][-1], 0.0, atol=1e-12)


def test_start_after_a_stop_begins_at_the_commanded_position_not_the_measured_one():
    scheduler = SetpointScheduler(LIMITS, home=(0.2, 0.2), ramp_time=1.0)
    scheduler.start(0.0, circle(), cycles=1)
    scheduler.start(100.0, circle(), measured=(0.5, 0.5))
    np.testing.assert_allclose(scheduler.sample(100.0).r, (0.2, 0.2), atol=1e-12)


def test_infeasible_gait_is_refused_with_the_limit_and_nothing_changes():
    scheduler = SetpointScheduler(LIMITS, ramp_time=1.0)
    t_gait = scheduler.start(0.0, circle())
    before = scheduler.sample(t_gait + 0.7)
    too_fast = circle(0.5, period=0.74, name='too_fast')       # |phi'| = 4.25 rad/s, |phi''| = 36 rad/s^2
    with pytest.raises(InfeasibleMotionError, match='too_fast.*velocity'):
        scheduler.start(t_gait + 0.5, too_fast)
    after = scheduler.sample(t_gait + 0.7)
    np.testing.assert_array_equal(before.r, after.r)
    assert after.gait_name == 'circle'
    with pytest.raises(InfeasibleMotionError, match='position'):
        SetpointScheduler(LIMITS).start(0.0, circle(2.5))


def test_ramp_is_stretched_when_the_limits_require_and_refused_when_impossible():
    slow = Limits(position=2.4, velocity=0.5, acceleration=40.0, singular_margin=0.05)
    scheduler = SetpointScheduler(slow, ramp_time=1.0)
    gait = circle(0.1)
    t_gait = scheduler.start(0.0, gait, measured=(1.5, -1.5))   # 1.5 rad in 1 s needs 2.8 rad/s
    assert t_gait > 1.0
    _, r, rdot, _ = stream(scheduler, 0.0, t_gait)
    assert np.max(np.abs(rdot)) <= slow.velocity
    with pytest.raises(InfeasibleMotionError, match='ramp_in'):
        SetpointScheduler(Limits(2.4, 0.05, 40.0, 0.05), ramp_time=0.5).start(0.0, circle(0.01), measured=(2, -2))


def test_singular_set_is_kept_at_the_margin_in_gaits_and_ramps():
    # R = 2H: the VIS is singular at (pi/2, -pi/2) only (NOTES.md)
    model = make_model('vis', m=1.0, j=0.04, R=0.2, H=0.1, m0=0.0, j0=0.0)
    scheduler = SetpointScheduler(LIMITS, ramp_time=1.0, model=model)
    near = SinusoidGait([[0.3], [0.0]], [[0.0], [0.3]], offset=(1.35, -1.35), name='near')
    with pytest.raises(InfeasibleMotionError, match='near.*singular_margin'):
        scheduler.start(0.0, near)
    assert not scheduler.active
    with pytest.raises(InfeasibleMotionError, match='ramp_in.*singular_margin'):    # the ramp passes it
        scheduler.start(0.0, circle(0.1), measured=(np.pi / 2 + 0.05, -np.pi / 2 - 0.05))
    with pytest.raises(ValueError, match='home'):
        SetpointScheduler(LIMITS, home=(np.pi / 2, -np.pi / 2), model=model)
    assert np.all(np.abs(model.margin(near.evaluate(np.linspace(0, 2 * np.pi, 50))[0])) > 0)  # near, not on


def test_bad_configuration_is_refused():
    with pytest.raises(ValueError, match='home'):
        SetpointScheduler(LIMITS, home=(3.0, 0.0))
    with pytest.raises(ValueError, match='ramp_time'):
        SetpointScheduler(LIMITS, ramp_time=0.0)
    with pytest.raises(ValueError, match='cycles'):
        SetpointScheduler(LIMITS).start(0.0, circle(), cycles=1.5)


# --- what goes out (issue 13, items 2 and 4) --------------------------------------------------------
class Aliased(Gait):
    """phi1 = 3 sin(256000 t)^5 with no enclosure: zero on every check sample, 3 rad in between."""

    name = 'aliased'

    def evaluate(self, t):
        t = np.asarray(t, dtype=float)
        s, c = np.sin(256000 * t), np.cos(256000 * t)
        zero = np.zeros_like(t)
        return (np.stack([3 * s**5, zero], -1), np.stack([3.84e6 * s**4 * c, zero], -1),
                np.stack([3.84e6 * 256000 * (4 * s**3 * c**2 - s**5), zero], -1))


def emitted(scheduler, t0, t1):
    """What emit() lets out on [t0, t1) at 200 Hz: times, r, rdot, and (time, reason) of each refusal."""
    out, reasons = [], []
    for t in t0 + DT * np.arange(int(round((t1 - t0) / DT))):
        setpoint, reason = scheduler.emit(t)
        reasons += [(t, reason)] if reason else []
        if setpoint is not None:
            out.append((t, setpoint.r, setpoint.rdot))
    times, r, rdot = (np.array(column) for column in zip(*out))
    return times, r, rdot, reasons


def assert_within_limits(r, rdot, limits=LIMITS):
    """Plain comparisons, no helper of the code under test."""
    assert np.all(np.abs(r) <= limits.position) and np.all(np.abs(rdot) <= limits.velocity)


def test_the_last_gate_holds_where_a_plan_would_leave_the_limits():
    scheduler = SetpointScheduler(LIMITS, ramp_time=0.5)
    t_gait = scheduler.start(0.0, Aliased())                 # its check samples see nothing
    times, r, rdot, reasons = emitted(scheduler, 0.0, t_gait + 1.0)
    assert len(reasons) == 1 and 'phi1' in reasons[0][1], reasons
    assert_within_limits(r, rdot)
    assert_continuous(r, rdot)
    held = times >= reasons[0][0]
    before = r[~held][-1]
    assert np.all(r[held] == before) and np.all(rdot[held] == 0.0)         # at rest where it was
    assert scheduler.sample(t_gait + 5.0).phase == 'holding'


def test_a_stop_that_cannot_keep_the_limits_is_held_by_the_last_gate():
    slow = Limits(position=2.4, velocity=0.5, acceleration=40.0, singular_margin=0.05)
    scheduler = SetpointScheduler(slow, home=(0.0, 0.0), ramp_time=0.05)
    gait = SinusoidGait([[0.05], [0.0]], [[0.0], [0.05]], offset=(1.5, -1.5), period=2 * np.pi)
    t_gait = scheduler.start(0.0, gait, measured=(1.5, -1.45))
    _, r0, rdot0, none = emitted(scheduler, 0.0, t_gait + 0.5)
    compromise = scheduler.stop(t_gait + 0.5)                # 2.1 rad home in 0.4 s at most: > 0.5 rad/s
    assert compromise is not None and 'velocity' in compromise
    times, r, rdot, reasons = emitted(scheduler, t_gait + 0.5, t_gait + 2.0)
    assert not none and len(reasons) == 1 and 'velocity' in reasons[0][1]
    assert_within_limits(np.vstack([r0, r]), np.vstack([rdot0, rdot]), slow)


def test_a_curve_that_closes_only_within_tolerance_never_drifts_over_cycles():
    """3.9 t over 1e-10 s closes within the periodicity tolerance; run for seconds it would ramp to
    tens of rad if the schedule evaluated it beyond one period."""
    from snakeboard_gaits.gaits.expression import ExpressionGait
    scheduler = SetpointScheduler(LIMITS, ramp_time=1.0)
    t_gait = scheduler.start(0.0, ExpressionGait('3.9*t', '0', period=1e-10))
    r = np.array([scheduler.sample(t_gait + 0.37 * k).r for k in range(1, 30)])
    assert np.max(np.abs(r)) <= 3.9e-10 * (1 + 1e-6)


def test_release_forgets_the_plan_and_the_next_start_begins_at_the_measured_joints():
    scheduler = SetpointScheduler(LIMITS, ramp_time=1.0)
    t_gait = scheduler.start(0.0, circle())
    emitted(scheduler, 0.0, t_gait + 1.0)
    scheduler.release()
    assert not scheduler.active and scheduler.sample(t_gait + 2.0) is None
    assert scheduler.emit(t_gait + 2.0) == (None, None)
    scheduler.start(t_gait + 3.0, circle(), measured=(0.4, -0.3))
    np.testing.assert_allclose(scheduler.sample(t_gait + 3.0).r, (0.4, -0.3))


def test_blend_enclosures_contain_a_dense_sampling_and_are_tight():
    rng = np.random.default_rng(3)
    blend = QuinticBlend(0.5, 1.7, tuple(rng.normal(size=(3, 2))), tuple(rng.normal(size=(3, 2))), 'x')
    edges = np.linspace(0.4, 1.8, 8)                          # also beyond the ends, where it holds
    bounds = blend.enclose(edges[:-1], edges[1:])
    for k, (lo, hi) in enumerate(zip(edges[:-1], edges[1:])):
        dense = blend.evaluate(np.linspace(lo, hi, 20001))
        for order in range(3):
            lower, upper = bounds[order][0][k], bounds[order][1][k]
            assert np.all(lower <= dense[order].min(axis=0)) and np.all(dense[order].max(axis=0) <= upper)
            tolerance = 1e-6 * (1 + upper - lower)
            assert np.all(dense[order].min(axis=0) - lower <= tolerance)
            assert np.all(upper - dense[order].max(axis=0) <= tolerance)


def test_plans_beyond_the_horizon_and_absurd_ramps_are_refused():
    with pytest.raises(InfeasibleMotionError, match='horizon'):
        SetpointScheduler(LIMITS).start(0.0, circle(), cycles=2**62)
    with pytest.raises(ValueError, match='ramp_time'):
        SetpointScheduler(LIMITS, ramp_time=1e300)


def test_the_last_gate_keeps_the_singular_margin_between_its_evaluations_of_it():
    """The gate evaluates the model's margin only where its slope cannot vouch for it: tightened
    under a running plan, the margin still stops the first setpoint that comes too close."""
    model = make_model('vis', m=1.0, j=0.04, R=0.2, H=0.1, m0=0.0, j0=0.0)
    scheduler = SetpointScheduler(LIMITS, ramp_time=1.0, model=model)
    gait = SinusoidGait([[0.3], [0.0]], [[0.0], [0.3]], offset=(1.2, -1.2), name='near')
    t_gait = scheduler.start(0.0, gait)
    emitted(scheduler, 0.0, t_gait)
    along = model.margin(gait.evaluate(np.linspace(0.0, gait.period, 1001))[0])
    tighter = Limits(2.4, 4.0, 40.0, singular_margin=float(np.median(along)))
    scheduler.limits = tighter                                 # as if the plan had been made with it
    _, r, _, reasons = emitted(scheduler, t_gait, t_gait + gait.period)
    assert len(reasons) == 1 and 'singular margin' in reasons[0][1]
    assert np.min(model.margin(r)) >= tighter.singular_margin
