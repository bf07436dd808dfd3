"""Pose estimation by integrating the reduced model along measured joint samples.

Samples (t, r, r_dot) are checked one by one as they arrive (:meth:`ReducedEstimator.push`, a few
microseconds) and integrated in batches (:meth:`ReducedEstimator.flush`), all intervals of a batch at
once: between two samples r(t) is the cubic Hermite interpolant of the measured positions and
velocities, and on each interval rho, the body displacement and the pose are nested cumulative
quadratures on a few Chebyshev-Lobatto nodes (the offline simulation's method, see
mechanics/simulate.py), in one compiled loop over the intervals.
"""
import math
from dataclasses import dataclass, field

import numpy as np
from numba import njit

from ..mechanics import quadrature

# Nodes per sample interval: exact for polynomial integrands of degree 4; at 50-1000 Hz sampling the
# Hermite interpolation, not this quadrature, limits the accuracy.
_INTERVAL_NODES = 5
_S = quadrature.nodes(0.0, 1.0, _INTERVAL_NODES)
_Q = 0.5 * quadrature.cumulative_matrix(_INTERVAL_NODES)      # for an interval of unit length


@dataclass
class EstimatorState:
    """The estimate at measurement time ``t``.

    pose: global (x, y, theta) in the odom frame; xi: body velocity; rho, p: scaled and generalized
    momentum; zeta: body displacement int xi dt since the last reset, split into its geometric
    (int -A r_dot dt) and dynamic (int G rho dt) parts; margin: distance to the singular set.
    """

    t: float = float('nan')
    pose: np.ndarray = field(default_factory=lambda: np.zeros(3))
    xi: np.ndarray = field(default_factory=lambda: np.zeros(3))
    rho: float = 0.0
    p: float = 0.0
    zeta: np.ndarray = field(default_factory=lambda: np.zeros(3))
    geometric: np.ndarray = field(default_factory=lambda: np.zeros(3))
    dynamic: np.ndarray = field(default_factory=lambda: np.zeros(3))
    margin: float = float('nan')


def _hermite_basis(s):
    """Cubic Hermite basis (h00, h10, h01, h11) and its derivatives at s in [0, 1], shape (4, n)."""
    values = np.stack([2 * s**3 - 3 * s**2 + 1, s**3 - 2 * s**2 + s, -2 * s**3 + 3 * s**2, s**3 - s**2])
    slopes = np.stack([6 * s**2 - 6 * s, 3 * s**2 - 4 * s + 1, -6 * s**2 + 6 * s, 3 * s**2 - 2 * s])
    return values, slopes


_BASIS, _BASIS_SLOPE = _hermite_basis(_S)


@njit(cache=True)
def _hermite(t, r, v0, v1, basis, slope):
    """Cubic Hermite r and r_dot at the interval nodes between consecutive samples t (K + 1,),
    r (K + 1, 2), with end slopes v0, v1 (K, 2): two (K, n, 2) arrays. ``basis`` and ``slope``
    (4, n) are h00, h10, h01, h11 and their derivatives."""
    K, n = r.shape[0] - 1, basis.shape[1]
    rn, vn = np.empty((K, n, 2)), np.empty((K, n, 2))
    for k in range(K):
        dt = t[k + 1] - t[k]
        for j in range(n):
            for c in range(2):
                a, b, da, db = r[k, c], r[k + 1, c], dt * v0[k, c], dt * v1[k, c]
                rn[k, j, c] = basis[0, j] * a + basis[1, j] * da + basis[2, j] * b + basis[3, j] * db
                vn[k, j, c] = (slope[0, j] * a + slope[1, j] * da + slope[2, j] * b
                               + slope[3, j] * db) / dt
    return rn, vn


# Columns of the per-sample track the integration kernel writes.
_TRACK = {'pose': slice(0, 3), 'xi': slice(3, 6), 'rho': 6, 'geometric': slice(7, 10),
          'dynamic': slice(10, 13)}


@njit(cache=True)
def _row_dot(Q, j, values):
    acc = 0.0
    for i in range(values.shape[0]):
        acc += Q[j, i] * values[i]
    return acc


@njit(cache=True)
def _integrate_intervals(dt, vn, A, G, Sigma, beta, Q, state):
    """Nested cumulative quadrature over consecutive intervals, carried from ``state``
    (x, y, theta, xi (3), rho, geometric (3), dynamic (3)); one output row per interval end.

    On each interval of nodes j: rho_dot = source + rate rho is solved by variation of constants,
    xi = -A r_dot + G rho, theta = theta0 + int xi3, (x, y) = (x0, y0) + int R(theta) (xi1, xi2).
    """
    K, n = vn.shape[0], vn.shape[1]
    out = np.empty((K, 13))
    x, y, th, rho0 = state[0], state[1], state[2], state[6]
    geo, dyn = state[7:10].copy(), state[10:13].copy()
    source, rate, E = np.empty(n), np.empty(n), np.empty(n)
    xi_g, xi_d, gdot = np.empty((n, 3)), np.empty((n, 3)), np.empty((n, 2))
    rho, theta = np.empty(n), np.empty(n)
    for k in range(K):
        h = dt[k]
        for j in range(n):
            v1, v2 = vn[k, j, 0], vn[k, j, 1]
            source[j] = Sigma[k, j, 0, 0] * v1 * v1 + 2.0 * Sigma[k, j, 0, 1] * v1 * v2 \
                + Sigma[k, j, 1, 1] * v2 * v2
            rate[j] = beta[k, j, 0] * v1 + beta[k, j, 1] * v2
        for j in range(n):
            E[j] = math.exp(h * _row_dot(Q, j, rate))
        for j in range(n):
            acc = 0.0
            for i in range(n):
                acc += Q[j, i] * source[i] / E[i]
            rho[j] = E[j] * (rho0 + h * acc)
        for j in range(n):
            v1, v2 = vn[k, j, 0], vn[k, j, 1]
            for c in range(3):
                xi_g[j, c] = -(A[k, j, c, 0] * v1 + A[k, j, c, 1] * v2)
                xi_d[j, c] = G[k, j, c] * rho[j]
        for j in range(n):
            acc = 0.0
            for i in range(n):
                acc += Q[j, i] * (xi_g[i, 2] + xi_d[i, 2])
            theta[j] = th + h * acc
            ct, st = math.cos(theta[j]), math.sin(theta[j])
            u1, u2 = xi_g[j, 0] + xi_d[j, 0], xi_g[j, 1] + xi_d[j, 1]
            gdot[j, 0], gdot[j, 1] = ct * u1 - st * u2, st * u1 + ct * u2
        last = n - 1
        for c in range(3):
            geo[c] += h * _row_dot(Q, last, xi_g[:, c])
            dyn[c] += h * _row_dot(Q, last, xi_d[:, c])
        x += h * _row_dot(Q, last, gdot[:, 0])
        y += h * _row_dot(Q, last, gdot[:, 1])
        th, rho0 = theta[last], rho[last]
        out[k, 0], out[k, 1], out[k, 2] = x, y, th
        for c in range(3):
            out[k, 3 + c] = xi_g[last, c] + xi_d[last, c]
            out[k, 7 + c], out[k, 10 + c] = geo[c], dyn[c]
        out[k, 6] = rho0
    return out


class ReducedEstimator:
    """Integrates a reduced model (a MixedSystem) from measured joint samples.

    Parameters
    ----------
    model : MixedSystem
    pose0 : initial (x, y, theta) in the odom frame; the board starts at rest (rho = 0).
    max_gap : float
        Longest interval between samples that is integrated [s]; a longer gap is not integrated, and
        the sample after it becomes the new starting point.
    """

    def __init__(self, model, pose0=(0.0, 0.0, 0.0), max_gap=0.1):
        if not (math.isfinite(max_gap) and max_gap > 0):
            raise ValueError(f'max_gap must be a positive number of seconds, got {max_gap!r}')
        self.model = model
        self.max_gap = float(max_gap)
        self.pose0 = np.asarray(pose0, dtype=float)
        self.counters = {'accepted': 0, 'rejected_nonfinite': 0, 'rejected_time': 0,
                         'rejected_gap': 0, 'rejected_singular': 0}
        self._last = None          # (t, r, rdot) of the last accepted sample
        self._pending = []         # accepted samples not integrated yet, after self._anchor
        self._anchor = None        # the sample the state refers to
        self.state = EstimatorState(pose=self.pose0.copy())

    def reset(self, pose=None):
        """Restart the prediction from rest at ``pose`` (default pose0); the stream continues."""
        self.flush()
        self.state = EstimatorState(t=self.state.t, pose=np.asarray(
            self.pose0 if pose is None else pose, dtype=float).copy(), margin=self.state.margin)

    def push(self, t, r, rdot=None):
        """Check one sample and queue it. Returns None if accepted, else the reason it was rejected.

        ``rdot`` may be None where no velocity is measured: the interval then uses the secant slope
        (second-order accurate instead of fourth).
        """
        t = float(t)
        r = (float(r[0]), float(r[1]))
        rdot = None if rdot is None else (float(rdot[0]), float(rdot[1]))
        values = (t,) + r + (rdot or ())
        if not all(math.isfinite(v) for v in values):
            self.counters['rejected_nonfinite'] += 1
            return 'non-finite time, position or velocity'
        if self._last is not None:
            dt = t - self._last[0]
            if dt <= 0.0:
                self.counters['rejected_time'] += 1
                return f'time not after the previous sample ({dt:+.6f} s)'
            if dt > self.max_gap:
                self.counters['rejected_gap'] += 1
                self.flush()
                self._anchor = self._last = (t, r, rdot)
                self.state.t = t
                return f'gap of {dt:.3f} s > max_gap {self.max_gap:.3f} s: not integrated, restarting here'
        self.counters['accepted'] += 1
        self._last = (t, r, rdot)
        if self._anchor is None:
            self._anchor = self._last
            self.state.t = t
        else:
            self._pending.append(self._last)
        return None

    def flush(self):
        """Integrate the queued samples. Returns the states at their times as a dict of arrays
        (keys of :class:`EstimatorState`), empty if nothing was queued."""
        if not self._pending:
            return {}
        samples = [self._anchor] + self._pending
        self._pending = []
        self._anchor = samples[-1]
        t = np.array([s[0] for s in samples])
        r = np.array([s[1] for s in samples])
        v = np.array([s[2] if s[2] is not None else (np.nan, np.nan) for s in samples])
        dt = np.diff(t)
        v0, v1 = v[:-1], v[1:]
        if np.isnan(v).any():
            # No measured velocity: the secant slope at that end.
            secant = np.diff(r, axis=0) / dt[:, None]
            v0, v1 = np.where(np.isnan(v0), secant, v0), np.where(np.isnan(v1), secant, v1)
        rn, vn = _hermite(t, r, np.ascontiguousarray(v0), np.ascontiguousarray(v1), _BASIS,
                          _BASIS_SLOPE)
        K, n = rn.shape[:2]
        pt = self.model.evaluate_fast(rn.reshape(-1, 2), strict=False)
        bad = pt.singular.reshape(K, n).any(axis=1)
        if np.any(bad):
            return self._integrate_around_singular(samples, bad)
        return self._integrate(t, dt, rn, vn, pt)

    def _integrate_around_singular(self, samples, bad):
        """Integrate the regular runs of ``samples``; an interval touching the singular set is
        skipped and counted, and the sample after it restarts the integration."""
        tracks, start = [], 0
        for k in np.flatnonzero(bad).tolist() + [len(samples) - 1]:
            if k > start:
                self._anchor, self._pending = samples[start], samples[start + 1:k + 1]
                tracks.append(self.flush())
            if k < len(samples) - 1 and bad[k]:
                self.counters['rejected_singular'] += 1
                self.state.t = samples[k + 1][0]
                start = k + 1
        self._anchor, self._pending = samples[-1], []
        tracks = [tr for tr in tracks if tr]
        return {key: np.concatenate([tr[key] for tr in tracks]) for key in tracks[0]} if tracks else {}

    def _integrate(self, t, dt, rn, vn, pt):
        K, n = rn.shape[:2]
        st = self.state
        state = np.concatenate([st.pose, st.xi, [st.rho], st.geometric, st.dynamic])
        out = _integrate_intervals(dt, vn, pt.A.reshape(K, n, 3, 2), pt.G.reshape(K, n, 3),
                                   pt.Sigma.reshape(K, n, 2, 2), pt.beta.reshape(K, n, 2), _Q, state)
        track = {key: out[:, cols] for key, cols in _TRACK.items()}
        track.update(t=t[1:], p=track['rho'] / pt.h.reshape(K, n)[:, -1],
                     zeta=track['geometric'] + track['dynamic'], margin=pt.margin.reshape(K, n)[:, -1])
        self.state = EstimatorState(**{key: (value[-1].copy() if np.ndim(value[-1]) else
                                             float(value[-1])) for key, value in track.items()})
        return track
