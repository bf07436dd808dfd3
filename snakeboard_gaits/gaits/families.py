"""Gait families with exact derivatives: Proposition 2 (zero area) and smoothed polygons/paths.

Both are vectorised over t and periodic with their ``period``.
"""
import numpy as np
from numpy.polynomial import polynomial as npoly

from .base import Gait, check_period, fourier_series

RAMP_EDGE = 1e-3


def smooth_ramp(x):
    """C-infinity ramp S(x) = 1 / (1 + exp(1/x - 1/(1-x))) on (0, 1), 0 before and 1 after; S', S''.

    Every derivative vanishes at both ends, so a motion made of such ramps is smooth (infinitely
    differentiable) even where it stops at a corner: phiddot is continuous and bounded (max |S''| is
    about 9.84 for a unit ramp, max S' = 2), and spectral quadratures of it (the simulation)
    converge fast, unlike a polynomial ramp whose higher derivatives jump.

    Parameters
    ----------
    x : array_like

    Returns
    -------
    s, ds, dds : ndarray
        S(x), dS/dx and d2S/dx2, the shape of ``x``.
    """
    x = np.asarray(x, dtype=float)
    inside = (x > 0.0) & (x < 1.0)
    # below 1e-3 from either end S differs from 0 or 1 by less than exp(-999): clipping is exact
    xc = np.clip(x, RAMP_EDGE, 1.0 - RAMP_EDGE)
    with np.errstate(over='ignore'):
        s = 1.0 / (1.0 + np.exp(1.0 / xc - 1.0 / (1.0 - xc)))
    q = 1.0 / xc**2 + 1.0 / (1.0 - xc)**2
    dq = -2.0 / xc**3 + 2.0 / (1.0 - xc)**3
    ds = s * (1.0 - s) * q
    dds = ds * (1.0 - 2.0 * s) * q + s * (1.0 - s) * dq
    return (np.where(inside, s, (x >= 1.0).astype(float)), np.where(inside, ds, 0.0),
            np.where(inside, dds, 0.0))


class ZeroAreaGait(Gait):
    """Proposition 2 of the paper: both joints are polynomials of one periodic function f(t).

    phi_i(t) = P_i(f(t)), with f(t) = f0 + sum_k a_k sin(k w t) + b_k cos(k w t). The curve runs back
    and forth along the single arc P(f), so the signed area it encloses (and the volume under every
    height function) is zero: ``oint P1 dP2 = oint P1(f) P2'(f) df = 0`` since f(0) = f(period).
    The paper's family is ``poly2 = (0, 1)`` (phi2 = f); any polynomial pair keeps the property.

    Parameters
    ----------
    f_sin, f_cos : sequence of float
        Fourier coefficients of f (harmonic k at index k-1); ``f_cos`` defaults to zeros.
    poly1, poly2 : sequence of float
        Polynomial coefficients, lowest degree first: ``P(f) = c0 + c1 f + c2 f^2 + ...``.
    f_offset : float
        Constant term of f.
    period : float
    name : str
    """

    def __init__(self, f_sin, poly1, poly2=(0.0, 1.0), f_cos=None, f_offset=0.0,
                 period=2.0 * np.pi, name='zero_area'):
        self.f_sin = np.atleast_2d(np.asarray(f_sin, dtype=float))
        self.f_cos = np.zeros_like(self.f_sin) if f_cos is None else \
            np.atleast_2d(np.asarray(f_cos, dtype=float))
        if self.f_sin.shape[0] != 1 or self.f_sin.shape != self.f_cos.shape:
            raise ValueError('f_sin and f_cos must be 1-D coefficient sequences of equal length')
        self.f_offset = np.array([float(f_offset)])
        self.polys = [np.asarray(poly1, dtype=float), np.asarray(poly2, dtype=float)]
        if any(p.ndim != 1 or p.size == 0 for p in self.polys):
            raise ValueError('poly1 and poly2 must be non-empty 1-D coefficient sequences')
        self.period = check_period(period)
        self.name = name

    def evaluate(self, t):
        """Return ``(r, rdot, rddot)``, each of shape ``np.shape(t) + (2,)``."""
        f, df, ddf = (v[..., 0] for v in
                      fourier_series(t, self.f_offset, self.f_sin, self.f_cos, self.period))
        columns = []
        for p in self.polys:
            dp, ddp = npoly.polyder(p), npoly.polyder(p, 2)
            p1 = npoly.polyval(f, dp)
            columns.append((npoly.polyval(f, p), p1 * df, npoly.polyval(f, ddp) * df**2 + p1 * ddf))
        return tuple(np.stack([columns[0][k], columns[1][k]], axis=-1) for k in range(3))


class LineSegment:
    """A straight segment c(s) = start + s (end - start), s in [0, 1]."""

    def __init__(self, start, end):
        self.start = np.asarray(start, dtype=float)
        self.end = np.asarray(end, dtype=float)

    def at(self, s):
        """Return c(s), c'(s), c''(s), each of shape ``np.shape(s) + (2,)``."""
        s = np.asarray(s, dtype=float)[..., None]
        delta = self.end - self.start
        return self.start + s * delta, np.broadcast_to(delta, s.shape[:-1] + (2,)), \
            np.zeros(s.shape[:-1] + (2,))


class PolynomialSegment:
    """A smooth curve c(s), s in [0, 1], given by Chebyshev series per joint (e.g. a fitted ODE path).

    Parameters
    ----------
    series : sequence of two numpy.polynomial.Chebyshev
        Each with domain [0, 1].
    """

    def __init__(self, series):
        self.series = list(series)
        self.derivatives = [(c.deriv(), c.deriv(2)) for c in self.series]
        self.start = np.array([c(0.0) for c in self.series])
        self.end = np.array([c(1.0) for c in self.series])

    def at(self, s):
        """Return c(s), c'(s), c''(s), each of shape ``np.shape(s) + (2,)``."""
        s = np.asarray(s, dtype=float)
        values = [np.stack([c(s), d1(s), d2(s)]) for c, (d1, d2) in zip(self.series, self.derivatives)]
        return tuple(np.stack([values[0][k], values[1][k]], axis=-1) for k in range(3))


def segment_length(segment, samples=257):
    """Arc length of a segment in rad (trapezoid rule on ``samples`` points of |c'(s)|)."""
    s = np.linspace(0.0, 1.0, samples)
    speed = np.linalg.norm(segment.at(s)[1], axis=-1)
    return float(np.sum(0.5 * (speed[1:] + speed[:-1]) * np.diff(s)))


class PathGait(Gait):
    """A closed chain of segments, each traversed with a smooth ramp; neighbours may overlap.

    r(t) = C + sum_k (c_k(S_k(t)) - c_k(0)), where S_k ramps from 0 to 1 over the window of segment k.
    With ``blend = 0`` the windows tile the period: the gait stops at every corner (phidot = phiddot
    = 0 there) and follows each segment exactly, e.g. along integral curves of a direction field.
    With ``0 < blend <= 1`` each window widens by ``blend`` times its duration, so consecutive ramps
    overlap and the corners are cut smoothly. phiddot is continuous and bounded in both cases.

    Parameters
    ----------
    segments : sequence
        Objects with ``at(s) -> (c, c', c'')`` and ``start``/``end``; segment k+1 starts where k ends
        and the last ends where the first starts.
    period : float
    durations : sequence of float, optional
        Relative durations; default: proportional to arc length.
    blend : float
        Corner rounding in [0, 1].
    name : str

    Raises
    ------
    ValueError
        If the chain is not closed, a segment has zero length, or ``blend`` is outside [0, 1].
    """

    CLOSURE_TOL = 1e-9

    def __init__(self, segments, period=2.0 * np.pi, durations=None, blend=0.0, name='path'):
        self.segments = list(segments)
        if not self.segments:
            raise ValueError('a path gait needs at least one segment')
        for k, seg in enumerate(self.segments):
            following = self.segments[(k + 1) % len(self.segments)]
            gap = np.linalg.norm(seg.end - following.start)
            if gap > self.CLOSURE_TOL:
                raise ValueError(f'segment {k} ends at {seg.end} but segment '
                                 f'{(k + 1) % len(self.segments)} starts at {following.start}: '
                                 f'the path must be a closed chain (gap {gap:.3g} rad)')
        if not 0.0 <= blend <= 1.0:
            raise ValueError(f'blend must be in [0, 1], got {blend!r}')
        self.period = check_period(period)
        self.name = name
        self.blend = float(blend)
        weights = np.array([segment_length(s) for s in self.segments] if durations is None
                           else durations, dtype=float)
        if weights.shape != (len(self.segments),) or np.any(~(weights > 0)):
            raise ValueError(f'every segment needs a positive length and duration, got {weights}')
        nominal = weights / weights.sum() * self.period
        begins = np.concatenate([[0.0], np.cumsum(nominal)[:-1]])
        self._width = nominal * (1.0 + self.blend)
        if np.any(self._width > self.period):
            raise ValueError(f'blend {blend} makes a segment\'s ramp longer than the period: '
                             'use more segments or a smaller blend')
        self._begin = np.mod(begins - 0.5 * self.blend * nominal, self.period)
        # C puts the middle of segment 0 at its nominal mid time: the blended path then coincides with
        # the unblended one wherever no two ramps overlap.
        mid = 0.5 * nominal[0]
        self._constant = 0.0
        self._constant = self.segments[0].at(0.5)[0] - self.evaluate(mid)[0]

    def _ramps(self, t):
        """Progress S_k(t) in [0, 1] of every segment and its time derivatives, shape (..., n)."""
        tm = np.mod(np.asarray(t, dtype=float), self.period)[..., None]
        w, a, period = self._width, self._begin, self.period
        wrapped = smooth_ramp((period - a) / w)[0]
        s1, d1, dd1 = smooth_ramp((tm - a) / w)
        s2, d2, dd2 = smooth_ramp((tm + period - a) / w)
        return s1 + s2 - wrapped, (d1 + d2) / w, (dd1 + dd2) / w**2

    def evaluate(self, t):
        """Return ``(r, rdot, rddot)``, each of shape ``np.shape(t) + (2,)``."""
        progress, rate, accel = self._ramps(t)
        shape = np.shape(t) + (2,)
        r, rdot, rddot = np.zeros(shape) + self._constant, np.zeros(shape), np.zeros(shape)
        for k, seg in enumerate(self.segments):
            s = progress[..., k]
            # only a moving segment needs evaluating (a wrapped ramp moves at s = 0 too)
            moving = ((s > 0.0) & (s < 1.0)) | (rate[..., k] != 0.0) | (accel[..., k] != 0.0)
            r += np.where(((s >= 1.0) & ~moving)[..., None], seg.end - seg.start, 0.0)
            if np.any(moving):
                c, dc, ddc = seg.at(s[moving])
                r[moving] += c - seg.start
                rdot[moving] += dc * rate[moving, k, None]
                rddot[moving] += ddc * rate[moving, k, None]**2 + dc * accel[moving, k, None]
        return r, rdot, rddot


class PolygonGait(PathGait):
    """A closed polygon in (phi1, phi2), e.g. the paper's rectangles, with smoothed timing/corners.

    Parameters
    ----------
    vertices : array_like, shape (n, 2)
        Corners in rad, in traversal order (counter-clockwise encloses positive area); the polygon is
        closed automatically (last vertex back to the first).
    period : float
    blend : float
        0: stop at every corner; up to 1: round the corners (see :class:`PathGait`).
    name : str
    """

    def __init__(self, vertices, period=2.0 * np.pi, blend=0.0, name='polygon'):
        vertices = np.asarray(vertices, dtype=float)
        if vertices.ndim != 2 or vertices.shape[1] != 2 or len(vertices) < 2:
            raise ValueError(f'vertices must have shape (n >= 2, 2), got {vertices.shape}')
        self.vertices = vertices
        segments = [LineSegment(p, q) for p, q in zip(vertices, np.roll(vertices, -1, axis=0))]
        super().__init__(segments, period=period, blend=blend, name=name)


def rectangle(center, half_widths, period=2.0 * np.pi, blend=0.0, name='rectangle'):
    """Axis-aligned rectangle gait, counter-clockwise from the corner (c1 + w1, c2 - w2).

    Parameters
    ----------
    center : (float, float)
    half_widths : (float, float)
        Half side lengths along phi1 and phi2; a negative one reverses the orientation.
    period, blend, name : see :class:`PolygonGait`.

    Returns
    -------
    PolygonGait
    """
    (c1, c2), (w1, w2) = center, half_widths
    corners = [(c1 + w1, c2 - w2), (c1 + w1, c2 + w2), (c1 - w1, c2 + w2), (c1 - w1, c2 - w2)]
    return PolygonGait(corners, period=period, blend=blend, name=name)
