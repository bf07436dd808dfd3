"""The full (unreduced) model on its own: energy, constraints, symmetries, the paper's OS momentum."""
import numpy as np
import pytest
from scipy.integrate import cumulative_simpson

from snakeboard_gaits.gaits.base import SinusoidGait
from snakeboard_gaits.plant import SingularConstraintError, make_plant, os_plant, vis_plant

PI = np.pi
ROBOT = dict(m=1.0, j=0.04, R=0.2, H=0.1, m0=1.0, j0=0.01)
FOURIER = SinusoidGait([[0.5, -0.2, 0.1], [0.3, 0.25, -0.15]], [[0.1, 0.3, 0.0], [-0.4, 0.0, 0.2]],
                       offset=(0.1, -0.2), period=2.0)


def _swapped(gait, sign=1.0, swap=False):
    """The gait with both joints negated (sign -1) and/or phi1 and phi2 exchanged."""
    order = [1, 0] if swap else [0, 1]
    return SinusoidGait(sign * gait.sin_coeffs[order], sign * gait.cos_coeffs[order],
                        offset=sign * gait.offset[order], period=gait.period)


@pytest.mark.parametrize('plant', [vis_plant(**ROBOT), os_plant(M=2.0, H=0.6, Jr=0.1, Jw=0.05)],
                         ids=['vis', 'os'])
def test_kinetic_energy_changes_by_the_joint_work_only(plant):
    # Constraint forces do no work: dT/dt = tau . rdot.
    gait = SinusoidGait(FOURIER.sin_coeffs, FOURIER.cos_coeffs, offset=(0.6, 0.1), period=2.0)
    run = plant.simulate(gait, samples_per_cycle=2000)
    work = cumulative_simpson(np.sum(run.tau * run.rdot, axis=1), x=run.t, initial=0.0)
    gained = run.kinetic_energy - run.kinetic_energy[0]
    assert np.max(np.abs(run.kinetic_energy)) > 1e-2
    np.testing.assert_allclose(gained, work, atol=1e-8 * np.max(run.kinetic_energy))


def test_wheel_constraints_hold_along_the_trajectory():
    plant = vis_plant(**ROBOT)
    run = plant.simulate(FOURIER, cycles=2)
    for pose, velocity, r, rdot in zip(run.pose, run.base_velocity, run.r, run.rdot):
        qdot = np.concatenate((velocity, rdot))
        constraint = plant.terms(np.concatenate((pose, r)), qdot)[2]
        assert np.max(np.abs(constraint @ qdot)) <= 1e-10 * np.linalg.norm(qdot)


def test_mirror_symmetry_flips_y_and_theta():
    plant = vis_plant(**ROBOT)
    x, y, theta = plant.simulate(FOURIER).final_pose
    mirrored = plant.simulate(_swapped(FOURIER, sign=-1.0)).final_pose
    np.testing.assert_allclose(mirrored, [x, -y, -theta], atol=1e-10)
    assert min(abs(y), abs(theta)) > 1e-3


def test_relabelling_front_and_rear_turns_the_displacement_by_pi():
    plant = vis_plant(**ROBOT)
    x, y, theta = plant.simulate(FOURIER).final_pose
    relabelled = plant.simulate(_swapped(FOURIER, swap=True)).final_pose
    np.testing.assert_allclose(relabelled, [-x, -y, theta], atol=1e-10)
    assert min(abs(x), abs(y)) > 1e-3


def test_kd_vs_1_moves_exactly_along_plus_x():
    # NOTES.md: KD_VS_1 = 1/2((pi/2) sin t -+ (pi/4) cos t), +x, exactly (m = R = H = j = 1).
    gait = SinusoidGait([[PI / 4], [PI / 4]], [[-PI / 8], [PI / 8]])
    x, y, theta = vis_plant().simulate(gait).final_pose
    assert x > 0.1
    assert abs(y) < 1e-9 and abs(theta) < 1e-9


def test_os_from_rest_follows_the_papers_scaled_momentum():
    # Paper (NOTES.md): p = M H cot(phi1) xi1 + M H^2 xi3 + Jr phi2dot, rho = p sin(phi1),
    # rho_dot = Jr cos(phi1) phi1dot phi2dot. phi1 stays in (0, pi) where that scaling is defined.
    M, H, Jr, Jw = 2.0, 0.6, 0.1, 0.05
    gait = SinusoidGait([[0.4, 0.0], [0.0, PI / 3]], [[0.0, 0.3], [0.5, 0.0]], offset=(0.9, 0.0))
    run = os_plant(M=M, H=H, Jr=Jr, Jw=Jw).simulate(gait, samples_per_cycle=1000)
    theta = run.pose[:, 2]
    xi1 = np.cos(theta) * run.base_velocity[:, 0] + np.sin(theta) * run.base_velocity[:, 1]
    phi1 = run.r[:, 0]
    p = M * H / np.tan(phi1) * xi1 + M * H**2 * run.base_velocity[:, 2] + Jr * run.rdot[:, 1]
    rho = p * np.sin(phi1)
    rho_dot = Jr * np.cos(phi1) * run.rdot[:, 0] * run.rdot[:, 1]
    assert abs(rho[0]) < 1e-12
    np.testing.assert_allclose(rho, cumulative_simpson(rho_dot, x=run.t, initial=0.0), atol=1e-9)
    assert np.max(np.abs(rho)) > 1e-2


@pytest.mark.parametrize('params, r', [
    (dict(R=1.0, H=1.0), (PI, PI)),
    (dict(R=1.0, H=1.0), (PI / 2, -PI / 2)),
    (dict(R=2.0, H=1.0), (-PI / 2, PI / 2)),
])
def test_singular_configurations_raise(params, r):
    plant = vis_plant(**params)
    q = np.array([0.3, -0.2, 0.7, *r])
    assert plant.margin(q) < 1e-12
    with pytest.raises(SingularConstraintError, match='wheel constraints dependent'):
        plant.base_acceleration(q, np.zeros(5), np.zeros(2))
    with pytest.raises(SingularConstraintError):
        plant.base_velocity_from_rest(q, np.ones(2))
    assert plant.margin(q + np.array([0, 0, 0, 0.1, 0.0])) > 1e-3


@pytest.mark.parametrize('system, params, match', [
    ('vis', dict(m=-1.0), 'm must be a positive'),
    ('vis', dict(H=float('nan')), 'H must be a positive'),
    ('vis', dict(j0=-0.1), 'j0 must be a non-negative'),
    ('os', dict(M=1.0, H=1.0, Jr=0.8, Jw=0.2), 'board inertia would be negative'),
    ('snake', {}, "unknown system 'snake'"),
])
def test_bad_parameters_are_refused(system, params, match):
    with pytest.raises(ValueError, match=match):
        make_plant(system, **params)


def test_bad_cycle_count_is_refused():
    with pytest.raises(ValueError, match='cycles must be a positive integer'):
        vis_plant().simulate(FOURIER, cycles=0)
