"""The reduced-model prediction of a recorded experiment: the online estimator's core, re-run offline.

:class:`~snakeboard_gaits.estimation.ReducedEstimator` integrates a whole recording in one compiled
pass (cubic Hermite joints between samples, Lobatto quadrature on each interval), so the offline
prediction is exactly what the estimator node would have published, and fast enough for the
identification's many runs.
"""
from dataclasses import dataclass

import numpy as np

from snakeboard_gaits.estimation import ReducedEstimator

# The estimator's default: a longer gap between joint samples is not integrated across.
DEFAULT_MAX_GAP = 0.1


@dataclass
class Prediction:
    """Reduced-model prediction at the accepted sample times (every array has the samples first).

    Attributes
    ----------
    t : (N,) s.  rho : (N,) scaled momentum.  xi : (N, 3) body velocity.
    geometric, dynamic : (N, 3) int -A rdot dt and int G rho dt (body displacement phases).
    pose : (N, 3) global (x, y, theta) starting from ``pose0``.  margin : (N,) distance to singular.
    rejected : dict
        The estimator's counters of samples it did not integrate (gaps, singular intervals, ...).
    """

    t: np.ndarray
    rho: np.ndarray
    xi: np.ndarray
    geometric: np.ndarray
    dynamic: np.ndarray
    pose: np.ndarray
    margin: np.ndarray
    rejected: dict


_SERIES = ('t', 'rho', 'xi', 'geometric', 'dynamic', 'pose', 'margin')


def predict(model, t, r, rdot, pose0=(0.0, 0.0, 0.0), max_gap=DEFAULT_MAX_GAP):
    """Run the reduced estimator over sampled joint angles and velocities, from rest at ``pose0``.

    Parameters
    ----------
    model : a mechanics model (``make_model``).
    t : (N,) s, increasing.   r, rdot : (N, 2) joint angles [rad] and velocities [rad/s]
        (``rdot`` may contain NaN where no velocity was measured).
    pose0 : (3,) initial global pose.
    max_gap : float
        Longest interval integrated [s]; across a longer gap the estimator keeps its state and
        starts again at the next sample, as online.

    Returns
    -------
    Prediction
    """
    t = np.asarray(t, dtype=float)
    r = np.asarray(r, dtype=float)
    rdot = np.asarray(rdot, dtype=float)
    if t.ndim != 1 or r.shape != (t.size, 2) or rdot.shape != (t.size, 2):
        raise ValueError(f'need t (N,), r and rdot (N, 2); got {t.shape}, {r.shape}, {rdot.shape}')
    if t.size < 2:
        raise ValueError('need at least two joint samples')
    estimator = ReducedEstimator(model, pose0=pose0, max_gap=max_gap)
    state = estimator.state
    tracks = [{'t': t[:1], 'rho': np.array([state.rho]), 'xi': state.xi[None], 'pose': state.pose[None],
               'geometric': state.geometric[None], 'dynamic': state.dynamic[None],
               'margin': np.array([np.nan])}]
    previous = None
    for tk, rk, vk in zip(t, r, rdot):
        if previous is not None and tk - previous > max_gap:
            tracks.append(estimator.flush())   # push() would integrate up to the gap and drop it
        velocity = None if np.isnan(vk).any() else vk
        if estimator.push(tk, rk, velocity) is None:
            previous = tk
    tracks.append(estimator.flush())
    tracks = [track for track in tracks if track]
    rejected = {k: v for k, v in estimator.counters.items() if k.startswith('rejected') and v}
    return Prediction(**{name: np.concatenate([track[name] for track in tracks]) for name in _SERIES},
                      rejected=rejected)
