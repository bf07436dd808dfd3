"""Pose estimation by integrating the reduced model along measured joint samples.

Samples (t, r, r_dot) are checked one by one as they arrive (:meth:`ReducedEstimator.push`, a few
microseconds) and integrated in batches (:meth:`ReducedEstimator.flush`), all intervals of a batch at
once: between two samples r(t) is the cubic Hermite interpolant of the measured positions and
velocities, and on each interval rho, the body displacement and the pose are nested cumulative
quadratures on a few Chebyshev-Lobatto nodes (the offline simulation's method, see
mechanics/simulate.py), in one compiled loop over the intervals.

Bad input is never integrated and never stops the stream: a sample that is not finite or beyond the
bounds (:class:`~.screening.SampleBounds`) is rejected; one that does not continue the stream (its
stamp not after the previous one or more than ``max_gap`` after it, or motion beyond the bounds) is
held: the next sample that continues the stream discards it as an outlier, while ``CONFIRM`` held
samples in a row that continue each other restart the stream at the first of them (a gap, a
restarted clock). A batch whose result is not finite is dropped and the estimator resets.
"""
import math
from dataclasses import dataclass, field
from typing import Dict, Optional, Sequence, Union

import numpy as np
from numba import njit

from ..mechanics import quadrature
from .screening import SampleBounds

# Nodes per sample interval: exact for polynomial integrands of degree 4; at 50-1000 Hz sampling the
# Hermite interpolation, not this quadrature, limits the accuracy.
_INTERVAL_NODES = 5
_S = quadrature.nodes(0.0, 1.0, _INTERVAL_NODES)
_Q = 0.5 * quadrature.cumulative_matrix(_INTERVAL_NODES)      # for an interval of unit length


@dataclass
class EstimatorState:
    """The estimate at measurement time ``t`` (as pushed: an int stays exact).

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
def _finite(values):
    """True if every element of ``values`` is finite."""
    for value in values.flat:
        if not math.isfinite(value):
            return False
    return True


# error_model='numpy': a division by zero gives inf or nan (caught by _finite), not an exception.
@njit(cache=True, error_model='numpy')
def _hermite(t, r, v0, v1, basis, slope):
    """Cubic Hermite r and r_dot at the interval nodes between consecutive samples t (K + 1,),
    r (K + 1, 2), with end slopes v0, v1 (K, 2): two (K, n, 2) arrays, and whether both are finite.
    ``basis`` and ``slope`` (4, n) are h00, h10, h01, h11 and their derivatives."""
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
    return rn, vn, _finite(rn) and _finite(vn)


# Columns of the per-sample track the integration kernel writes.
_TRACK = {'pose': slice(0, 3), 'xi': slice(3, 6), 'rho': 6, 'geometric': slice(7, 10),
          'dynamic': slice(10, 13), 'zeta': slice(13, 16), 'p': 16, 'margin': 17}


@njit(cache=True)
def _row_dot(Q, j, values):
    acc = 0.0
    for i in range(values.shape[0]):
        acc += Q[j, i] * values[i]
    return acc


@njit(cache=True, error_model='numpy')
def _integrate_intervals(dt, vn, A, G, Sigma, beta, h_end, margin_end, Q, state, first, stop):
    """Nested cumulative quadrature over the consecutive intervals first..stop-1, carried from
    ``state`` (x, y, theta, xi (3), rho, geometric (3), dynamic (3)); one output row per interval
    end (the columns of _TRACK; p = rho / h and the margin at the interval end from ``h_end``,
    ``margin_end``), and whether all of it is finite.

    On each interval of nodes j: rho_dot = source + rate rho is solved by variation of constants,
    xi = -A r_dot + G rho, theta = theta0 + int xi3, (x, y) = (x0, y0) + int R(theta) (xi1, xi2).
    """
    n = vn.shape[1]
    out = np.empty((stop - first, 18))
    x, y, th, rho0 = state[0], state[1], state[2], state[6]
    geo, dyn = state[7:10].copy(), state[10:13].copy()
    source, rate, E = np.empty(n), np.empty(n), np.empty(n)
    xi_g, xi_d, gdot = np.empty((n, 3)), np.empty((n, 3)), np.empty((n, 2))
    rho, theta = np.empty(n), np.empty(n)
    for k in range(first, stop):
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
        row = out[k - first]
        row[0], row[1], row[2] = x, y, th
        for c in range(3):
            row[3 + c] = xi_g[last, c] + xi_d[last, c]
            row[7 + c], row[10 + c], row[13 + c] = geo[c], dyn[c], geo[c] + dyn[c]
        row[6], row[16], row[17] = rho0, rho0 / h_end[k], margin_end[k]
    return out, _finite(out)


# Held samples in a row that continue each other, and not the stream, before the stream restarts at
# them: one corrupt stamp, even two in a row, is an outlier; three are the stream itself. A real
# restart waits two sample periods for it and loses nothing (the held samples are integrated then).
CONFIRM = 3
# ReducedEstimator.counters: what happened to each sample (or batch); see its docstring.
COUNTERS = ('accepted', 'rejected_nonfinite', 'rejected_bounds', 'rejected_time', 'rejected_outlier',
            'rejected_motion', 'rejected_gap', 'rejected_singular', 'reset_nonfinite')


def _finite_pose(pose):
    """``pose`` as a (3,) float array; ValueError unless it is three finite numbers."""
    array = np.array(pose, dtype=float)
    if array.shape != (3,) or not np.isfinite(array).all():
        raise ValueError(f'a pose is three finite numbers (x, y, theta), got {pose!r:.200}')
    return array


class ReducedEstimator:
    """Integrates a reduced model (a MixedSystem) from measured joint samples.

    Parameters
    ----------
    model : MixedSystem
    pose0 : (3,) float
        Initial (x, y, theta) in the odom frame; the board starts at rest (rho = 0).
    max_gap : float
        Longest interval between samples that is integrated [s]; across a longer one the stream
        restarts (see the module docstring).
    bounds : SampleBounds
        What a sample may be; the default accepts any finite sample.
    time_unit : float
        Seconds per unit of the pushed times: 1e-9 for integer nanosecond stamps, which then stay
        exact (differences are taken before any conversion to float).

    Attributes
    ----------
    state : EstimatorState
        The estimate at the last integrated sample (or at the sample that started the stream);
        every value finite, except ``t`` and ``margin``: NaN until the first sample.
    counters : dict
        ``accepted``; ``rejected_nonfinite`` and ``rejected_bounds`` (a value not finite or beyond the
        bounds); held samples discarded as outliers: ``rejected_time`` (stamped at or before the
        previous sample), ``rejected_outlier`` (more than max_gap after it), ``rejected_motion``
        (implying motion beyond the bounds); ``rejected_gap`` (restarts of the stream: the interval
        across the jump is not integrated); ``rejected_singular`` (intervals touching the singular
        set, skipped); ``reset_nonfinite`` (batches whose result was not finite: dropped, reset).
    """

    def __init__(self, model, pose0: Sequence[float] = (0.0, 0.0, 0.0), max_gap: float = 0.1,
                 bounds: SampleBounds = SampleBounds(), time_unit: float = 1.0) -> None:
        if not (math.isfinite(max_gap) and max_gap > 0):
            raise ValueError(f'max_gap must be a positive number of seconds, got {max_gap!r}')
        if not (math.isfinite(time_unit) and time_unit > 0):
            raise ValueError(f'time_unit must be a positive number of seconds, got {time_unit!r}')
        self.model = model
        self.time_unit = float(time_unit)
        self.max_gap = float(max_gap)
        self.pose0 = _finite_pose(pose0)
        self.bounds = bounds
        self.counters = dict.fromkeys(COUNTERS, 0)
        self._fault = None
        self.reset()

    def reset(self, pose: Optional[Sequence[float]] = None) -> None:
        """Restart from rest at ``pose`` (default pose0), from any state.

        Samples queued, held or integrated but not yet returned by :meth:`flush` are dropped; the
        next sample starts a new stream, whatever its stamp. The counters keep counting.

        Raises
        ------
        ValueError
            ``pose`` is not three finite numbers; nothing changes.
        """
        pose = self.pose0 if pose is None else _finite_pose(pose)
        self.state = EstimatorState(pose=pose.copy())
        self._last = None          # (t, r, rdot) of the newest sample of the stream
        self._anchor = None        # the sample the state refers to
        self._pending = []         # accepted samples after the anchor, not integrated yet
        self._held = []            # (sample, counter if discarded) that may start a new stream
        self._tracks = []          # integrated, not yet returned by flush()

    def push(self, t: Union[int, float], r: Sequence[float],
             rdot: Optional[Sequence[float]] = None) -> Optional[str]:
        """Screen one sample and queue it.

        Parameters
        ----------
        t : int or float
            Measurement time [time_unit]: a float, or an int64 stamp (kept exact).
        r : two floats
            Joint angles [rad].
        rdot : two floats or None
            Joint velocities [rad/s]; None where none is measured: the interval then uses the secant
            slope (second-order accurate instead of fourth).

        Returns
        -------
        str or None
            None if the sample was accepted (or completed a restart), else why not (at most a few
            hundred characters).
        """
        if isinstance(t, (int, np.integer)):   # an int64 stamp stays exact; beyond int64 it is no time
            t = int(t) if -2**63 <= t < 2**63 else math.inf
        else:
            t = float(t)
        r = (float(r[0]), float(r[1]))
        rdot = None if rdot is None else (float(rdot[0]), float(rdot[1]))
        if not all(map(math.isfinite, (t,) + r + (rdot or ()))):
            self.counters['rejected_nonfinite'] += 1
            return 'non-finite time, position or velocity'
        reason = self.bounds.check(r, rdot)
        if reason:
            self.counters['rejected_bounds'] += 1
            return reason
        sample = (t, r, rdot)
        if self._last is None:
            self.counters['accepted'] += 1
            self._last = sample
            self._start(sample)
            return None
        mismatch = self._follows(self._last, sample)
        if mismatch is None:
            if self._held:
                self._discard_held()
            self.counters['accepted'] += 1
            self._last = sample
            self._pending.append(sample)
            return None
        return self._hold(sample, *mismatch)

    def _follows(self, previous, sample):
        """None if ``sample`` continues the stream from ``previous``, else the counter of a discarded
        sample of its kind and the reason."""
        dt = (sample[0] - previous[0]) * self.time_unit
        if dt <= 0.0:
            return 'rejected_time', f'time not after the previous sample ({dt:+.6g} s)'
        if dt > self.max_gap:
            return 'rejected_outlier', f'gap of {dt:.6g} s > max_gap {self.max_gap:.6g} s'
        reason = self.bounds.motion(previous, sample, dt)
        return ('rejected_motion', reason) if reason else None

    def _hold(self, sample, counter, reason):
        """Hold a sample that does not continue the stream; CONFIRM in a row restart it there."""
        if self._held and self._follows(self._held[-1][0], sample) is None:
            self._held.append((sample, counter))
        else:
            self._discard_held()
            self._held = [(sample, counter)]
        if len(self._held) < CONFIRM:
            return f'{reason}: held ({len(self._held)} of {CONFIRM} in a row restart the stream)'
        samples = [held for held, _ in self._held]
        self._held = []
        self._integrate_pending()              # the old stream up to its last sample
        self.counters['rejected_gap'] += 1
        self.counters['accepted'] += len(samples)
        self._last, self._pending = samples[-1], samples[1:]
        self._start(samples[0])
        return None

    def _start(self, sample):
        """``sample`` starts a stream: the state refers to it, at its distance to the singular set."""
        self._anchor = sample
        self.state.t = sample[0]
        margin = float(self.model.evaluate_fast(np.array([sample[1]]), strict=False).margin[0])
        self.state.margin = margin if math.isfinite(margin) else 0.0

    def _discard_held(self):
        """The stream went on without the held samples: they were outliers."""
        for _, counter in self._held:
            self.counters[counter] += 1
        self._held = []

    def flush(self) -> Dict[str, np.ndarray]:
        """Integrate the queued samples.

        Returns
        -------
        dict
            The states at the samples integrated since the last flush, as arrays (keys of
            :class:`EstimatorState`, every value finite); empty if there are none.
        """
        self._integrate_pending()
        tracks, self._tracks = self._tracks, []
        if len(tracks) < 2:
            return tracks[0] if tracks else {}
        return {key: np.concatenate([track[key] for track in tracks]) for key in tracks[0]}

    def take_fault(self) -> Optional[str]:
        """Why the estimator last reset itself (a non-finite result), once; None if it has not since."""
        fault, self._fault = self._fault, None
        return fault

    def _integrate_pending(self):
        """Integrate the anchor and the pending samples; an interval touching the singular set is
        skipped and counted, and the sample after it restarts the integration."""
        if not self._pending:
            return
        samples = [self._anchor] + self._pending
        self._anchor, self._pending = samples[-1], []
        stamps = [s[0] for s in samples]
        # Seconds from the first sample: exact differences, whatever the stamps' type and size.
        t = np.array([(stamp - stamps[0]) * self.time_unit for stamp in stamps])
        r = np.array([s[1] for s in samples])
        v = np.array([s[2] if s[2] is not None else (np.nan, np.nan) for s in samples])
        dt = np.diff(t)
        v0, v1 = v[:-1], v[1:]
        if np.isnan(v).any():
            # No measured velocity: the secant slope at that end (inf where absurd: caught below).
            with np.errstate(all='ignore'):
                secant = np.diff(r, axis=0) / dt[:, None]
            v0, v1 = np.where(np.isnan(v0), secant, v0), np.where(np.isnan(v1), secant, v1)
        rn, vn, finite = _hermite(t, r, np.ascontiguousarray(v0), np.ascontiguousarray(v1), _BASIS, _BASIS_SLOPE)
        if not finite:
            self._fail(stamps, 'the joint interpolation')
            return
        K, n = rn.shape[:2]
        pt = self.model.evaluate_fast(rn.reshape(-1, 2), strict=False)
        model = (pt.A.reshape(K, n, 3, 2), pt.G.reshape(K, n, 3), pt.Sigma.reshape(K, n, 2, 2),
                 pt.beta.reshape(K, n, 2), pt.h.reshape(K, n)[:, -1], pt.margin.reshape(K, n)[:, -1])
        bad = pt.singular.reshape(K, n).any(axis=1)
        first = 0
        for k in np.flatnonzero(bad).tolist() + [K]:
            if k > first and not self._integrate(stamps, dt, vn, model, first, k):
                return                                 # not finite: the estimator was reset
            if k < K:
                self.counters['rejected_singular'] += 1
                self.state.t = stamps[k + 1]
                first = k + 1

    def _integrate(self, stamps, dt, vn, model, first, stop):
        """Integrate the regular intervals first..stop-1 between samples at ``stamps`` (lengths
        ``dt`` [s]) from the state. Returns False (after resetting the estimator) if the result is
        not finite."""
        st = self.state
        state = np.concatenate([st.pose, st.xi, [st.rho], st.geometric, st.dynamic])
        out, finite = _integrate_intervals(dt, vn, *model, _Q, state, first, stop)
        if not finite:
            self._fail(stamps[first:stop + 1], 'the integration')
            return False
        track = {key: out[:, cols] for key, cols in _TRACK.items()}
        self.state = EstimatorState(t=stamps[stop], **{key: (value[-1].copy() if np.ndim(value[-1]) else
                                                             float(value[-1])) for key, value in track.items()})
        track['t'] = np.array(stamps[first + 1:stop + 1])
        self._tracks.append(track)
        return True

    def _fail(self, stamps, where):
        """A non-finite result: nothing of it comes out; reset and say why."""
        self.counters['reset_nonfinite'] += 1
        duration = (stamps[-1] - stamps[0]) * self.time_unit
        self._fault = (f'non-finite result in {where} of {len(stamps) - 1} intervals over {duration:.6g} s '
                       f'from t = {stamps[0]}: reset to rest at pose0')
        self.reset()


def warm_up(model):
    """Compile the integration kernels now (or load them from numba's cache), not at the first joint
    samples: a cold compile holds the interpreter for seconds, while samples pile up and are dropped."""
    estimator = ReducedEstimator(model)
    for k in range(4):
        estimator.push(0.01 * k, [0.1 * k, 0.0], [1.0, 0.0])
    estimator.flush()
