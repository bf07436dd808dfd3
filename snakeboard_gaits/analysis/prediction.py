"""Batch reduced-model prediction from sampled joint motion (vectorised; used offline and by the fit).

Between two samples the joint motion is the cubic Hermite interpolant of the recorded angles and
velocities; the model is evaluated at the samples and at the interval midpoints, and rho, the
heading, the phases and the global position are integrated with Simpson's rule. In the plane the
heading does not depend on the position, so each of these is a cumulative sum: fourth order in the
sample interval, with no loop over samples. The streaming estimator is the online counterpart.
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


def _steps(h, at_samples, at_mid):
    """Simpson integrals over each interval, (N-1, ...), of a function known at its ends and middle."""
    h = h.reshape((-1,) + (1,) * (at_samples.ndim - 1))
    return h / 6.0 * (at_samples[:-1] + 4.0 * at_mid + at_samples[1:])


def _to_mid(h, at_samples, at_mid):
    """Integrals from each interval's start to its middle (quadratic through the three values)."""
    h = h.reshape((-1,) + (1,) * (at_samples.ndim - 1))
    return h / 24.0 * (5.0 * at_samples[:-1] + 8.0 * at_mid - at_samples[1:])


def _cumulative(start, steps):
    """start + running sum of ``steps``: the values at the samples, first row ``start``."""
    return start + np.concatenate([np.zeros_like(steps[:1]), np.cumsum(steps, axis=0)])


def _integral(h, start, at_samples, at_mid):
    """Running integral at the samples and at the midpoints, from ``start``."""
    at_t = _cumulative(start, _steps(h, at_samples, at_mid))
    return at_t, at_t[:-1] + _to_mid(h, at_samples, at_mid)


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
    h = np.diff(t)
    hc = h[:, None]
    # Cubic Hermite interpolant of (r, rdot) at the interval midpoints.
    r_mid = 0.5 * (r[:-1] + r[1:]) + hc * (rdot[:-1] - rdot[1:]) / 8.0
    rdot_mid = 1.5 * (r[1:] - r[:-1]) / hc - 0.25 * (rdot[:-1] + rdot[1:])
    n = t.size
    pt = model.evaluate(np.concatenate([r, r_mid]))
    rd_all = np.concatenate([rdot, rdot_mid])
    split = (lambda a: (a[:n], a[n:]))
    # rho_dot = f + b rho (b = beta . rdot, zero for the paper's massless middle link), solved as
    # rho = e^B (rho0 + int e^-B f) with B = int b.
    f, f_mid = split(np.einsum('ni,nij,nj->n', rd_all, pt.Sigma, rd_all))
    b, b_mid = split(np.einsum('ni,ni->n', pt.beta, rd_all))
    growth, growth_mid = _integral(h, 0.0, b, b_mid)
    forced, forced_mid = _integral(h, rho0, np.exp(-growth) * f, np.exp(-growth_mid) * f_mid)
    rho, rho_mid = np.exp(growth) * forced, np.exp(growth_mid) * forced_mid
    geo, geo_mid = split(-np.einsum('nij,nj->ni', pt.A, rd_all))
    dyn, dyn_mid = split(pt.G * np.concatenate([rho, rho_mid])[:, None])
    xi, xi_mid = geo + dyn, geo_mid + dyn_mid
    theta, theta_mid = _integral(h, pose0[2], xi[:, 2], xi_mid[:, 2])

    def planar(heading, body):
        c, s = np.cos(heading), np.sin(heading)
        return np.stack([c * body[:, 0] - s * body[:, 1], s * body[:, 0] + c * body[:, 1]], axis=-1)

    position = _cumulative(np.asarray(pose0[:2], dtype=float),
                           _steps(h, planar(theta, xi), planar(theta_mid, xi_mid)))
    return Prediction(t=t, rho=rho, xi=xi, geometric=_cumulative(0.0, _steps(h, geo, geo_mid)),
                      dynamic=_cumulative(0.0, _steps(h, dyn, dyn_mid)),
                      pose=np.column_stack([position, theta]), margin=pt.margin[:n])
