"""Batch reduced-model prediction from sampled joint motion (vectorised; used offline and by the fit).

Between two samples the joint velocity is taken as linear in time (trapezoid rule for rho and for the
phases) and the body velocity as its midpoint value, held for the step and integrated exactly on
SE(2). The streaming estimator is the online counterpart; the tests check that the two agree.
"""
from dataclasses import dataclass

import numpy as np


@dataclass
class Prediction:
    """Reduced-model prediction on the sample times (every array has the samples first).

    Attributes
    ----------
    t : (N,) s.  rho : (N,) scaled momentum.  xi : (N, 3) body velocity.
    geometric, dynamic : (N, 3) int -A rdot dt and int G rho dt (body displacement phases).
    pose : (N, 3) global (x, y, theta) starting from ``pose0``.  margin : (N,) distance to singular.
    """

    t: np.ndarray
    rho: np.ndarray
    xi: np.ndarray
    geometric: np.ndarray
    dynamic: np.ndarray
    pose: np.ndarray
    margin: np.ndarray


def _cumulative_trapezoid(y, dt):
    """int_0^t y on the samples: shape of ``y``, zero first row."""
    steps = 0.5 * (y[1:] + y[:-1]) * dt.reshape((-1,) + (1,) * (y.ndim - 1))
    return np.concatenate([np.zeros_like(y[:1]), np.cumsum(steps, axis=0)])


def se2_exp_batch(twist):
    """Relative poses exp(twist) of body twists (..., 3) (velocity times duration); vectorised."""
    v1, v2, w = twist[..., 0], twist[..., 1], twist[..., 2]
    small = np.abs(w) < 1e-4
    w_safe = np.where(small, 1.0, w)
    # Series of sin(w)/w and (1 - cos w)/w below |w| < 1e-4 (error < 1e-18).
    a = np.where(small, 1.0 - w * w / 6.0, np.sin(w_safe) / w_safe)
    b = np.where(small, w / 2.0 - w ** 3 / 24.0, (1.0 - np.cos(w_safe)) / w_safe)
    return np.stack([a * v1 - b * v2, b * v1 + a * v2, w], axis=-1)


def integrate_poses(t, xi, pose0=(0.0, 0.0, 0.0)):
    """Global poses of g_dot = g xi from ``pose0``, with xi linear between the samples ``t``.

    Parameters
    ----------
    t : (N,) sample times [s], increasing.
    xi : (N, 3) body velocities.
    pose0 : (3,) initial (x, y, theta).

    Returns
    -------
    (N, 3) poses (x, y, theta), theta unwrapped.
    """
    t = np.asarray(t, dtype=float)
    xi = np.asarray(xi, dtype=float)
    dt = np.diff(t)
    steps = se2_exp_batch(0.5 * (xi[1:] + xi[:-1]) * dt[:, None])
    theta = pose0[2] + np.concatenate([[0.0], np.cumsum(steps[:, 2])])
    c, s = np.cos(theta[:-1]), np.sin(theta[:-1])
    dx = c * steps[:, 0] - s * steps[:, 1]
    dy = s * steps[:, 0] + c * steps[:, 1]
    x = pose0[0] + np.concatenate([[0.0], np.cumsum(dx)])
    y = pose0[1] + np.concatenate([[0.0], np.cumsum(dy)])
    return np.stack([x, y, theta], axis=-1)


def predict(model, t, r, rdot, pose0=(0.0, 0.0, 0.0), rho0=0.0):
    """Reduced-model prediction for sampled joint angles and velocities.

    Parameters
    ----------
    model : a mechanics model (``make_model``); raises SingularConfigurationError on the singular set.
    t : (N,) s, increasing.   r, rdot : (N, 2) joint angles [rad] and velocities [rad/s].
    pose0 : (3,) initial global pose.   rho0 : initial scaled momentum (0: from rest).

    Returns
    -------
    Prediction
    """
    t = np.asarray(t, dtype=float)
    r = np.asarray(r, dtype=float)
    rdot = np.asarray(rdot, dtype=float)
    if t.ndim != 1 or r.shape != (t.size, 2) or rdot.shape != (t.size, 2):
        raise ValueError(f'need t (N,), r and rdot (N, 2); got {t.shape}, {r.shape}, {rdot.shape}')
    if t.size < 2 or np.any(np.diff(t) <= 0):
        raise ValueError('need at least two samples at strictly increasing times')
    pt = model.evaluate(r)
    dt = np.diff(t)
    rho = rho0 + _cumulative_trapezoid(np.einsum('ni,nij,nj->n', rdot, pt.Sigma, rdot), dt)
    xi_geometric = -np.einsum('nij,nj->ni', pt.A, rdot)
    xi_dynamic = pt.G * rho[:, None]
    xi = xi_geometric + xi_dynamic
    return Prediction(t=t, rho=rho, xi=xi, geometric=_cumulative_trapezoid(xi_geometric, dt),
                      dynamic=_cumulative_trapezoid(xi_dynamic, dt),
                      pose=integrate_poses(t, xi, pose0), margin=pt.margin)
