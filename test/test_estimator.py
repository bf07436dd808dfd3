"""The reduced-model estimator against the offline simulation, and its handling of bad samples."""
import numpy as np
import pytest

from snakeboard_gaits.estimation import ReducedEstimator
from snakeboard_gaits.gaits.base import SinusoidGait
from snakeboard_gaits.mechanics import make_model, simulate

PI = np.pi
GAIT = SinusoidGait([[PI / 4, 0.1], [PI / 4, -0.2]], [[-PI / 8, 0.05], [PI / 8, 0.0]], period=4.0)
MODELS = [make_model('vis', m=1, j=1, R=1, H=1), make_model('vis', m=1.2, j=0.05, R=0.2, H=0.1,
                                                              m0=0.8, j0=0.01),
          make_model('os', M=1.0, H=0.5, Jr=0.05, Jw=0.01)]


def stream(times, with_velocity=True):
    r, rdot, _ = GAIT.evaluate(times)
    return [(t, ri, vi if with_velocity else None) for t, ri, vi in zip(times, r, rdot)]


def run(model, samples, flush_every=10, **kwargs):
    est = ReducedEstimator(model, **kwargs)
    reasons = []
    for k, (t, r, v) in enumerate(samples):
        reasons.append(est.push(t, r, v))
        if k % flush_every == 0:
            est.flush()
    est.flush()
    return est, reasons


@pytest.mark.parametrize('model', MODELS)
@pytest.mark.parametrize('rate, bound', [(200.0, 1e-8), (50.0, 1e-7)])
def test_estimate_matches_the_offline_simulation(model, rate, bound):
    t_end = 2 * GAIT.period
    times = np.append(np.arange(0.0, t_end, 1.0 / rate), t_end)
    est, reasons = run(model, stream(times))
    assert reasons.count(None) == len(times)
    reference = simulate(model, GAIT, cycles=2)
    np.testing.assert_allclose(est.state.pose, reference.final_pose, atol=bound)
    assert abs(est.state.rho - reference.rho[-1]) < bound
    np.testing.assert_allclose(est.state.geometric, reference.geometric[-1], atol=bound)
    np.testing.assert_allclose(est.state.dynamic, reference.dynamic[-1], atol=bound)


def test_irregular_sample_times_are_integrated_exactly_as_well():
    rng = np.random.default_rng(5)
    times = np.cumsum(rng.uniform(0.001, 0.02, 600))
    times = np.concatenate([[0.0], times[times < GAIT.period], [GAIT.period]])
    est, _ = run(MODELS[0], stream(times), flush_every=7)
    np.testing.assert_allclose(est.state.pose, simulate(MODELS[0], GAIT).final_pose, atol=1e-8)


def test_without_velocities_the_secant_interpolation_is_second_order():
    errors = []
    for rate in (100.0, 200.0):
        times = np.append(np.arange(0.0, GAIT.period, 1.0 / rate), GAIT.period)
        est, _ = run(MODELS[0], stream(times, with_velocity=False))
        errors.append(np.max(np.abs(est.state.pose - simulate(MODELS[0], GAIT).final_pose)))
    assert errors[1] < 1e-3
    assert 2.5 < errors[0] / errors[1] < 6.0          # halving the step quarters the error


def test_the_batch_size_does_not_change_the_estimate():
    times = np.append(np.arange(0.0, GAIT.period, 0.01), GAIT.period)
    one, _ = run(MODELS[1], stream(times), flush_every=1)
    many, _ = run(MODELS[1], stream(times), flush_every=1000)
    np.testing.assert_allclose(one.state.pose, many.state.pose, atol=1e-13)


def test_bad_samples_are_rejected_counted_and_change_nothing():
    times = np.append(np.arange(0.0, GAIT.period, 0.005), GAIT.period)
    clean = stream(times)
    dirty = list(clean)
    dirty.insert(100, (clean[100][0], (np.nan, 0.0), (0.0, 0.0)))            # NaN position
    dirty.insert(200, (clean[199][0] + 1e-4, clean[199][1], (np.inf, 0.0)))   # infinite velocity
    dirty.insert(300, (clean[250][0], clean[250][1], clean[250][2]))           # time going back
    dirty.insert(400, dirty[399])                                               # repeated stamp
    reference, _ = run(MODELS[0], clean)
    est, reasons = run(MODELS[0], dirty)
    np.testing.assert_array_equal(est.state.pose, reference.state.pose)
    assert est.counters['rejected_nonfinite'] == 2 and est.counters['rejected_time'] == 2
    assert est.counters['accepted'] == len(clean)
    assert 'non-finite' in reasons[100] and 'not after the previous sample' in reasons[300]


def test_a_gap_is_not_integrated_and_the_stream_restarts_after_it():
    times = np.append(np.arange(0.0, GAIT.period, 0.005), GAIT.period)
    samples = [s for s in stream(times) if not (1.0 < s[0] < 1.5)]
    est, reasons = run(MODELS[0], samples, max_gap=0.1)
    assert est.counters['rejected_gap'] == 1
    assert any(r and 'gap of 0.50' in r for r in reasons)
    assert np.all(np.isfinite(est.state.pose))
    # What was integrated equals the two pieces integrated on their own, the second from the first's end.
    first, _ = run(MODELS[0], [s for s in samples if s[0] <= 1.0])
    second = ReducedEstimator(MODELS[0])
    second.state = first.state
    for s in samples:
        if s[0] >= 1.5:
            second.push(*s)
    second.flush()
    np.testing.assert_allclose(est.state.pose, second.state.pose, atol=1e-13)


def test_intervals_touching_the_singular_set_are_skipped_and_counted():
    model = make_model('vis', m=1, j=1, R=1, H=1)
    through = SinusoidGait([[0.0], [0.0]], [[PI / 2], [-PI / 2]], period=2.0)  # starts singular
    t = np.linspace(0.0, 2.0, 201)
    r, rdot, _ = through.evaluate(t)
    est = ReducedEstimator(model)
    for k in range(len(t)):
        assert est.push(t[k], r[k], rdot[k]) is None
    track = est.flush()
    assert est.counters['rejected_singular'] >= 1
    assert np.all(np.isfinite(track['pose'])) and np.isfinite(est.state.pose).all()


def test_reset_restarts_from_rest_at_the_given_pose():
    times = np.append(np.arange(0.0, GAIT.period, 0.01), GAIT.period)
    est, _ = run(MODELS[1], stream(times))
    assert abs(est.state.rho) > 1e-6 or np.linalg.norm(est.state.pose) > 1e-3
    est.reset(pose=(1.0, 2.0, 0.5))
    np.testing.assert_array_equal(est.state.pose, [1.0, 2.0, 0.5])
    assert est.state.rho == 0.0 and np.all(est.state.zeta == 0.0)
    with pytest.raises(ValueError, match='max_gap'):
        ReducedEstimator(MODELS[0], max_gap=-1.0)
