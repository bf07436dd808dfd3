"""The independent check of the reduction.

1. The full model's numeric M, C, W and Wdot qdot equal a separate sympy derivation: the Lagrangian
   written from the global positions of the masses, Euler-Lagrange by symbolic differentiation, and the
   wheel constraints taken from the paper's body-frame form (eqs. 18-19, NOTES.md) mapped to the global
   frame.
2. The reduced simulation (snakeboard_gaits.mechanics) and the full Euler-Lagrange integration agree on
   the final pose to 1e-8 for several gaits and parameter sets, VIS and OS.
"""
import numpy as np
import pytest
import sympy as sp

from snakeboard_gaits.gaits.base import SinusoidGait
from snakeboard_gaits.mechanics import make_model, simulate
from snakeboard_gaits.plant import make_plant

PI = np.pi


def _euler_lagrange(kinetic, q, qd):
    """M = d2T/dqd2 and C = (d/dq dT/dqd) qd - dT/dq, the EL equations being M qdd + C."""
    grad_qd = sp.Matrix([sp.diff(kinetic, v) for v in qd])
    mass = grad_qd.jacobian(qd)
    bias = grad_qd.jacobian(q) * sp.Matrix(qd) - sp.Matrix([sp.diff(kinetic, v) for v in q])
    return mass, bias


def _body_velocity(q, qd):
    theta = q[2]
    return (sp.cos(theta) * qd[0] + sp.sin(theta) * qd[1],
            -sp.sin(theta) * qd[0] + sp.cos(theta) * qd[1], qd[2])


def _sympy_vis():
    q = sp.symbols('x y theta phi1 phi2')
    qd = sp.symbols('xd yd thetad phi1d phi2d')
    m, j, R, H, m0, j0 = sp.symbols('m j R H m0 j0', positive=True)
    x, y, theta, phi1, phi2 = q
    ends = [(x + H * sp.cos(theta) + R * sp.cos(theta + phi1),
             y + H * sp.sin(theta) + R * sp.sin(theta + phi1)),
            (x - H * sp.cos(theta) - R * sp.cos(theta + phi2),
             y - H * sp.sin(theta) - R * sp.sin(theta + phi2))]
    speed2 = [sum(sum(sp.diff(c, v) * vd for v, vd in zip(q, qd))**2 for c in end) for end in ends]
    kinetic = (m * (speed2[0] + speed2[1]) / 2 + m0 * (qd[0]**2 + qd[1]**2) / 2 + j0 * qd[2]**2 / 2
               + j * ((qd[2] + qd[3])**2 + (qd[2] + qd[4])**2) / 2)
    xi1, xi2, xi3 = _body_velocity(q, qd)
    # Paper eqs. 18-19; the full model's rear normal points the other way, hence the minus sign.
    rows = [-sp.sin(phi1) * xi1 + sp.cos(phi1) * xi2 + (R + H * sp.cos(phi1)) * xi3 + R * qd[3],
            -(sp.sin(phi2) * xi1 - sp.cos(phi2) * xi2 + (R + H * sp.cos(phi2)) * xi3 + R * qd[4])]
    return q, qd, (m, j, R, H, m0, j0), kinetic, rows


def _sympy_os():
    q = sp.symbols('x y theta phi1 phi2')
    qd = sp.symbols('xd yd thetad phi1d phi2d')
    M, H, Jr, Jw = sp.symbols('M H Jr Jw', positive=True)
    board = M * H**2 - Jr - 2 * Jw
    kinetic = (M * (qd[0]**2 + qd[1]**2) / 2 + board * qd[2]**2 / 2 + Jr * (qd[2] + qd[4])**2 / 2
               + Jw * ((qd[2] + qd[3])**2 + (qd[2] - qd[3])**2) / 2)
    xi1, xi2, xi3 = _body_velocity(q, qd)
    phi1 = q[3]
    # No side slip of the wheel sets at (+-H, 0), steered by +phi1 and -phi1.
    rows = [-sp.sin(phi1) * xi1 + sp.cos(phi1) * (xi2 + H * xi3),
            sp.sin(phi1) * xi1 + sp.cos(phi1) * (xi2 - H * xi3)]
    return q, qd, (M, H, Jr, Jw), kinetic, rows


@pytest.mark.parametrize('system, derive, params', [
    ('vis', _sympy_vis, dict(m=1.3, j=0.4, R=0.7, H=0.45, m0=0.9, j0=0.07)),
    ('vis', _sympy_vis, dict(m=1.0, j=1.0, R=2.0, H=1.0, m0=0.0, j0=0.0)),
    ('os', _sympy_os, dict(M=2.0, H=0.6, Jr=0.1, Jw=0.05)),
])
def test_numeric_terms_and_solution_equal_sympy_euler_lagrange(system, derive, params):
    q, qd, symbols, kinetic, rows = derive()
    mass, bias = _euler_lagrange(kinetic, q, qd)
    constraint = sp.Matrix(rows).jacobian(qd)
    constraint_bias = sp.Matrix(rows).jacobian(q) * sp.Matrix(qd)
    args = (q, qd, symbols)
    numeric = [sp.lambdify(args, expr, 'numpy') for expr in (mass, bias, constraint, constraint_bias)]
    plant = make_plant(system, **params)
    values = [params[str(s)] for s in symbols]
    rng = np.random.default_rng(7)
    for _ in range(20):
        qv = rng.uniform(-np.pi, np.pi, 5) * np.array([3, 3, 1, 1, 1])
        qdv = rng.normal(size=5) * 2
        expected = [np.asarray(f(qv, qdv, values), float) for f in numeric]
        got = plant.terms(qv, qdv)
        for name, e, g in zip(('M', 'C', 'W', 'Wdot qdot'), expected, got):
            np.testing.assert_allclose(g, e.reshape(g.shape), rtol=1e-12, atol=1e-12, err_msg=name)
        # Eq. 3 with the sympy terms, unknowns (base acceleration, lambda, tau) in one 7x7 solve:
        # M qdd + C = W^T lambda + (0, 0, 0, tau) and W qdd + Wdot qdot = 0, joints prescribed.
        mass, bias, constraint, constraint_bias = (e.reshape(g.shape) for e, g in zip(expected, got))
        rddot = rng.normal(size=2)
        system = np.zeros((7, 7))
        system[:5, :3], system[:5, 3:5], system[3:5, 5:] = mass[:, :3], -constraint.T, -np.eye(2)
        system[5:, :3] = constraint[:, :3]
        rhs = np.concatenate((-mass[:, 3:] @ rddot - bias, -constraint[:, 3:] @ rddot - constraint_bias))
        solution = np.linalg.solve(system, rhs)
        tau, lam = plant.joint_torques(qv, qdv, rddot)
        np.testing.assert_allclose(plant.base_acceleration(qv, qdv, rddot)[0], solution[:3],
                                   rtol=1e-9, atol=1e-9)
        np.testing.assert_allclose(lam, solution[3:5], rtol=1e-9, atol=1e-9)
        np.testing.assert_allclose(tau, solution[5:], rtol=1e-9, atol=1e-9)


def _fourier_gait(seed):
    rng = np.random.default_rng(seed)
    return SinusoidGait(rng.uniform(-0.4, 0.4, (2, 3)), rng.uniform(-0.4, 0.4, (2, 3)),
                        offset=rng.uniform(-0.2, 0.2, 2), period=3.0, name=f'fourier{seed}')


VIS_GAITS = {
    'KD_VS_1': SinusoidGait([[PI / 4], [PI / 4]], [[-PI / 8], [PI / 8]]),
    # (pi/4)(1 + sin t - 2 sin^2 t) = (pi/4)(sin t + cos 2t); the rear one mirrors it.
    'PD_VS_1': SinusoidGait([[PI / 4, 0.0], [PI / 4, 0.0]], [[0.0, PI / 4], [0.0, -PI / 4]]),
    'KD_VS_3': SinusoidGait([[PI / 6, PI / 6], [-PI / 6, PI / 6]]),
    'fourier': _fourier_gait(3),
}
VIS_PARAMS = {
    'paper': dict(m=1.0, j=1.0, R=1.0, H=1.0, m0=0.0, j0=0.0),
    'R=2H_j0': dict(m=0.8, j=0.05, R=0.2, H=0.1, m0=0.0, j0=0.01),
    'massive_centre': dict(m=1.0, j=0.3, R=1.0, H=1.0, m0=1.5, j0=0.2),
    'R=2H_robot': dict(m=1.0, j=0.04, R=0.2, H=0.1, m0=1.0, j0=0.01),
}


def _assert_same_final_pose(system, params, gait):
    reduced = simulate(make_model(system, **params), gait)
    full = make_plant(system, **params).simulate(gait)
    difference = np.asarray(reduced.final_pose) - full.final_pose
    difference[2] = np.angle(np.exp(1j * difference[2]))
    assert np.max(np.abs(difference)) <= 1e-8, (reduced.final_pose, full.final_pose)
    # A check that compares nothing moving would pass trivially.
    assert np.linalg.norm(full.final_pose) > 1e-3


@pytest.mark.parametrize('params', VIS_PARAMS.values(), ids=VIS_PARAMS.keys())
@pytest.mark.parametrize('gait', VIS_GAITS.values(), ids=VIS_GAITS.keys())
def test_reduced_vis_simulation_matches_full_dynamics(gait, params):
    _assert_same_final_pose('vis', params, gait)


OS_GAITS = {
    'KD_OS_2': SinusoidGait([[0.0, PI / 4, 0.0], [0.0, 0.0, PI / 3]]),
    # Keeps phi1 away from 0, where the paper's OS momentum scaling is singular.
    'fourier': SinusoidGait([[0.3, 0.1], [0.5, -0.4]], [[0.0, 0.2], [0.3, 0.0]], offset=(0.7, 0.0),
                            period=2.5),
}


@pytest.mark.parametrize('gait', OS_GAITS.values(), ids=OS_GAITS.keys())
def test_reduced_os_simulation_matches_full_dynamics(gait):
    _assert_same_final_pose('os', dict(M=2.0, H=0.6, Jr=0.1, Jw=0.05), gait)
