"""The pure pieces the motion_planner node relies on: a planned cycle as the gait generator's
expressions, and the identification Experiment built from what a node buffers."""
import numpy as np

from snakeboard_gaits.analysis.closed_loop import experiment_from_samples
from snakeboard_gaits.gaits.expression import ExpressionGait
from snakeboard_gaits.planning.cycles import RestToRestFamily


def test_cycle_expressions_pass_the_generator_whitelist_and_equal_the_gait():
    family = RestToRestFamily(period=2.0, degree=3)
    p = np.random.default_rng(1).normal(scale=0.3, size=family.size)      # numpy scalars throughout
    phi1, phi2 = family.expressions(p)
    assert 'np.' not in phi1 + phi2
    t = np.linspace(0.0, family.period, 101)
    expected = family.gait(p).evaluate(t)
    actual = ExpressionGait(phi1, phi2, period=family.period, name='cycle').evaluate(t)
    for a, b in zip(actual, expected):
        np.testing.assert_allclose(a, b, atol=1e-12)


def test_experiment_from_samples_orders_drops_repeats_and_unwraps_headings():
    joints = [(0.02, 0.1, 0.2, 1.0, 2.0), (0.0, 0.0, 0.0, 0.0, 0.0), (0.01, 0.05, 0.1, 0.5, 1.0),
              (0.01, 9.0, 9.0, 9.0, 9.0)]
    frames = [(0.0, 0.0, 0.0, 3.1), (0.01, 0.1, 0.0, -3.1), (0.01, 5.0, 5.0, 0.0), (0.02, 0.2, 0.0, -3.0)]
    experiment = experiment_from_samples(joints, frames)
    np.testing.assert_array_equal(experiment.joints.t, [0.0, 0.01, 0.02])
    np.testing.assert_array_equal(experiment.joints.r, [[0.0, 0.0], [0.05, 0.1], [0.1, 0.2]])   # first of a repeat
    np.testing.assert_array_equal(experiment.joints.rdot, [[0.0, 0.0], [0.5, 1.0], [1.0, 2.0]])
    np.testing.assert_array_equal(experiment.measured.t, [0.0, 0.01, 0.02])
    np.testing.assert_allclose(experiment.measured.pose[:, 2], [3.1, 2 * np.pi - 3.1, 2 * np.pi - 3.0])
    np.testing.assert_array_equal(experiment.measured.pose[:, :2], [[0.0, 0.0], [0.1, 0.0], [0.2, 0.0]])


def test_experiment_from_no_samples_is_empty():
    experiment = experiment_from_samples([], [])
    assert len(experiment.joints.t) == 0 and experiment.measured.pose.shape == (0, 3)
