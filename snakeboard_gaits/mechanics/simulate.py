"""Simulation of a gait on the reduced model by nested spectral quadrature.

With r(t) prescribed, rho(t) = rho0 + int r_dot^T Sigma r_dot (a linear equation solved by variation of
constants where beta != 0, see reduction.py), then xi = -A r_dot + G rho is known,
theta = theta0 + int xi3, and (x, y) = int R(theta) (xi1, xi2): three nested quadratures of smooth
functions, done per segment (at most one gait period) on Chebyshev-Lobatto nodes whose number doubles
until the estimated error is below the tolerance.
"""
from dataclasses import dataclass, field

import numpy as np

from . import quadrature
from .reduction import SINGULAR_MARGIN
from .se2 import body_to_global
from .singular import require_clear

_FIRST_NODES = 33
_MAX_NODES = 4097


class ConvergenceError(RuntimeError):
    """The quadrature did not reach the tolerance with the largest node count."""


@dataclass
class SimulationResult:
    """Time series of a simulated gait, on the quadrature nodes (all arrays share the first axis).

    Attributes
    ----------
    t : (N,) s.   r, rdot : (N, 2) rad, rad/s.   rho : (N,) scaled momentum.   p : (N,) momentum.
    xi : (N, 3) body velocity.   zeta : (N, 3) body displacement int xi dt.
    pose : (N, 3) global (x, y, theta).   geometric, dynamic : (N, 3) int -A r_dot dt and int G rho dt.
    margin : (N,) distance to the singular set (sine of the angle between the wheel constraints).
    segments : list of (t_start, t_end, slice) for interpolation with :meth:`at`.
    """

    t: np.ndarray
    r: np.ndarray
    rdot: np.ndarray
    rho: np.ndarray
    p: np.ndarray
    xi: np.ndarray
    zeta: np.ndarray
    pose: np.ndarray
    geometric: np.ndarray
    dynamic: np.ndarray
    margin: np.ndarray
    segments: list = field(default_factory=list)

    @property
    def final_pose(self):
        return self.pose[-1].copy()

    _SERIES = ('r', 'rdot', 'rho', 'p', 'xi', 'zeta', 'pose', 'geometric', 'dynamic', 'margin')

    def at(self, t):
        """Every series interpolated (spectrally) at times ``t``: a dict of arrays, plus 't'."""
        t = np.atleast_1d(np.asarray(t, dtype=float))
        if t.min() < self.t[0] - 1e-12 or t.max() > self.t[-1] + 1e-12:
            raise ValueError(f'times must lie in [{self.t[0]}, {self.t[-1]}]')
        out = {name: np.empty((t.size,) + getattr(self, name).shape[1:]) for name in self._SERIES}
        for a, b, sl in self.segments:
            inside = (t >= a) & (t <= b)
            for name in self._SERIES:
                out[name][inside] = quadrature.interpolate(getattr(self, name)[sl], a, b, t[inside])
        out['t'] = t
        return out


def _nested(a, b, rdot, Sigma, beta, A, G, rho0, pose0, zeta0, geo0, dyn0):
    """The nested quadratures on one segment, given the model along the gait at its nodes."""
    source = np.einsum('ni,nij,nj->n', rdot, Sigma, rdot)
    rate = np.einsum('ni,ni->n', beta, rdot)
    if np.any(rate):
        # rho_dot = source + rate rho, by variation of constants: rho = E (rho0 + int source / E).
        E = np.exp(quadrature.cumulative(rate, a, b))
        rho = E * (rho0 + quadrature.cumulative(source / E, a, b))
    else:
        rho = rho0 + quadrature.cumulative(source, a, b)
    xi_geo = -np.einsum('nij,nj->ni', A, rdot)
    xi_dyn = G * rho[:, None]
    xi = xi_geo + xi_dyn
    moves = quadrature.cumulative(np.concatenate([xi_geo, xi_dyn], axis=1), a, b)
    geometric, dynamic = geo0 + moves[:, :3], dyn0 + moves[:, 3:]
    zeta = zeta0 + (moves[:, :3] + moves[:, 3:])
    theta = pose0[2] + (zeta[:, 2] - zeta0[2])
    xy = pose0[:2] + quadrature.cumulative(body_to_global(theta, xi)[:, :2], a, b)
    return dict(rho=rho, xi=xi, zeta=zeta, pose=np.column_stack([xy, theta]), geometric=geometric,
                dynamic=dynamic)


def _final(result):
    return np.append(result['pose'][-1], result['rho'][-1])


def _segment(model, gait, a, b, n, state, estimate=True):
    """One segment on n nodes, and its error estimate (None unless ``estimate``): the difference of
    the final pose and rho to the same quadrature on every other node (no further model evaluation).

    The n-node result is much closer to the truth than the (n+1)/2-node one both for analytic gaits
    (geometric convergence) and for gaits that are only a few times differentiable (algebraic
    convergence), so the difference bounds the error; extrapolating from it is not safe before the
    convergence is regular (seen on a C2 gait).
    """
    t = quadrature.nodes(a, b, n)
    r, rdot, _ = gait.evaluate(t)
    pt = model.evaluate_fast(r)
    fine = _nested(a, b, rdot, pt.Sigma, pt.beta, pt.A, pt.G, **state)
    error = None
    if estimate:
        coarse = _nested(a, b, rdot[::2], pt.Sigma[::2], pt.beta[::2], pt.A[::2], pt.G[::2], **state)
        error = np.max(np.abs(_final(fine) - _final(coarse)))
    return error, dict(t=t, r=r, rdot=rdot, p=fine['rho'] / pt.h, margin=pt.margin, **fine)


def simulate(model, gait, cycles=1, t_end=None, tol=1e-10, rho0=0.0, pose0=(0.0, 0.0, 0.0), t0=0.0,
             singular_margin=SINGULAR_MARGIN, nodes=None):
    """Simulate ``gait`` on ``model`` from t0 for ``cycles`` periods (or until ``t_end``).

    Parameters
    ----------
    model : MixedSystem
    gait : Gait
    cycles : float
        Number of gait periods; ignored if ``t_end`` is given.
    t_end : float, optional
    tol : float
        Target absolute error per segment on the final rho and pose.
    rho0, pose0 : initial scaled momentum and global pose (default: rest at the identity).
    singular_margin : float or None
        Smallest margin the path must keep everywhere, between the nodes too (:mod:`.singular`).
        None: not checked here, for a caller that proves the path itself (gait synthesis proves
        only the gait it returns, by the feasibility check, not each trial of its search).
    nodes : int, optional
        Every segment on this many nodes, ``tol`` not checked: the result is then a smooth function
        of the gait, which finite differences of neighbouring gaits need (adaptive node counts jump).

    Raises
    ------
    SingularConfigurationError
        If the path comes within ``singular_margin`` of the singular set (or crosses it) anywhere.
    ConvergenceError
        If the tolerance is not met with the largest node count.
    """
    period = float(gait.period)
    t_end = t0 + cycles * period if t_end is None else float(t_end)
    if not (np.isfinite(t_end) and t_end > t0):
        raise ValueError(f'the simulated time must be positive, got t0 = {t0}, t_end = {t_end}')
    if singular_margin is not None:
        require_clear(model, gait, t0, t_end, singular_margin)
    n_seg = max(1, int(np.ceil((t_end - t0) / period - 1e-9)))
    edges = np.linspace(t0, t_end, n_seg + 1)
    state = dict(rho0=float(rho0), pose0=np.asarray(pose0, dtype=float), zeta0=np.zeros(3),
                 geo0=np.zeros(3), dyn0=np.zeros(3))
    pieces, segments, start = [], [], 0
    for a, b in zip(edges[:-1], edges[1:]):
        n = _FIRST_NODES if nodes is None else int(nodes)
        while True:
            error, piece = _segment(model, gait, a, b, n, state, estimate=nodes is None)
            if nodes is not None or error <= tol:
                break
            if n >= _MAX_NODES:
                raise ConvergenceError(
                    f'quadrature error {error:.2e} > tol {tol:.1e} on [{a:.6g}, {b:.6g}] s with {n} '
                    f'nodes: the gait is not smooth enough or passes too close to the singular set '
                    f'(margin {piece["margin"].min():.2e})')
            n = 2 * n - 1
        state = dict(rho0=piece['rho'][-1], pose0=piece['pose'][-1], zeta0=piece['zeta'][-1],
                     geo0=piece['geometric'][-1], dyn0=piece['dynamic'][-1])
        keep = slice(0 if not pieces else 1, None)      # segments share their end points
        pieces.append({k: v[keep] for k, v in piece.items()})
        length = n - (0 if len(pieces) == 1 else 1)
        segments.append((a, b, slice(max(start - 1, 0), start + length)))
        start += length
    series = {k: np.concatenate([p[k] for p in pieces]) for k in pieces[0]}
    return SimulationResult(**series, segments=segments)


def integrate_ode(model, gait, cycles=1, rtol=1e-12, atol=1e-13):
    """The same motion by an adaptive ODE solver (DOP853) on (rho, x, y, theta) with the general
    reduction: an independent, slow check of :func:`simulate`. Returns (final pose, final rho)."""
    from scipy.integrate import solve_ivp  # the check only: scipy.integrate costs 0.5 s to import

    def rhs(t, y):
        r, rdot, _ = gait.evaluate(np.array([t]))
        pt = model.evaluate(r)
        xi = -pt.A[0] @ rdot[0] + pt.G[0] * y[0]
        rho_dot = rdot[0] @ pt.Sigma[0] @ rdot[0] + (pt.beta[0] @ rdot[0]) * y[0]
        return np.concatenate([[rho_dot], body_to_global(y[3], xi)])
    sol = solve_ivp(rhs, (0.0, cycles * gait.period), np.zeros(4), method='DOP853', rtol=rtol,
                    atol=atol)
    return sol.y[1:, -1], sol.y[0, -1]
