"""Spectral cumulative quadrature on Chebyshev-Lobatto nodes.

Under prescribed joint motion every state of the reduced model is a nested integral of known smooth
functions of time, so an ODE solver is not needed: on N Chebyshev-Lobatto nodes of an interval, the
cumulative integral of the interpolating polynomial is a fixed N x N matrix applied to the samples, and
its error falls exponentially with N for analytic integrands.
"""
from functools import lru_cache

import numpy as np
from numpy.polynomial import chebyshev as cheb


@lru_cache(maxsize=32)
def _operators(n):
    """Nodes x on [-1, 1] (increasing) and the cumulative-integral matrix Q with
    (Q f)_j = int_{-1}^{x_j} p_f, p_f the polynomial interpolating f, for n nodes."""
    x = -np.cos(np.pi * np.arange(n) / (n - 1))
    to_coeffs = np.linalg.inv(cheb.chebvander(x, n - 1))
    integrate = cheb.chebint(np.eye(n), lbnd=-1.0)       # column k: the integral of T_k
    Q = cheb.chebvander(x, n) @ integrate @ to_coeffs
    for arr in (x, Q):
        arr.setflags(write=False)
    return x, Q


def nodes(a, b, n):
    """n Chebyshev-Lobatto nodes on [a, b], increasing, endpoints included."""
    x = _operators(n)[0]
    return 0.5 * (a + b) + 0.5 * (b - a) * x


def cumulative_matrix(n):
    """The (n, n) matrix mapping samples on the n nodes of [-1, 1] to their cumulative integrals."""
    return _operators(n)[1]


def cumulative(f, a, b):
    """Cumulative integral from a of samples ``f`` (n, ...) on :func:`nodes` (a, b, n)."""
    Q = _operators(f.shape[0])[1]
    return (0.5 * (b - a)) * (Q @ f)


def interpolate(f, a, b, t):
    """Barycentric interpolation of samples ``f`` (n, ...) on :func:`nodes` (a, b, n) at times ``t``."""
    n = f.shape[0]
    x = nodes(a, b, n)
    w = np.where(np.arange(n) % 2 == 0, 1.0, -1.0)
    w[0] *= 0.5
    w[-1] *= 0.5
    t = np.atleast_1d(np.asarray(t, dtype=float))
    diff = t[:, None] - x[None, :]
    exact = diff == 0.0
    diff[exact] = 1.0
    k = w / diff
    k[exact.any(axis=1)] = exact[exact.any(axis=1)]     # at a node: its sample, exactly
    k /= k.sum(axis=1, keepdims=True)
    return np.tensordot(k, f, axes=(1, 0))
