"""Rest-to-rest gait cycles: one cycle that starts and ends with the joints at home, still, and the
board without momentum, and moves the board by a requested body-frame displacement.

Why rest to rest: with the joints held still the scaled momentum rho stays constant and the board
coasts (xi = G rho, nothing in the model brakes it), so a cycle that ends with momentum moves the
board on after it. A cycle ending at rho = 0 with phi, phi_dot, phi_ddot = 0 ends at rest: cycles
then compose exactly (the pose after k cycles is the product of their displacements), any two join
continuously in phi, phi_dot and phi_ddot, and a plan can stop after any of them.

The family (:class:`RestToRestFamily`): per joint a Fourier series of degree M (offset, sine and
cosine terms) with phi = phi_dot = phi_ddot = 0 at the cycle's start (so at its end); the free
coefficients are coordinates of that subspace, orthonormal for the joint effort int |phi_dot|^2 dt.
The cycle map p -> (dx, dy, dtheta, rho_end) is the spectral simulation of one period from momentum
``rho0`` (0 at rest; a board still coasting, in closed loop, has rho0 != 0). From rest it does not
depend on the period (retiming scales r_dot and rho alike), so the period only sets what the
velocity and acceleration limits see.

:func:`solve_cycle` finds a cycle for a request by damped Gauss-Newton on the simulation with
minimum-norm steps (in effort-orthonormal coordinates: the step that changes the effort least), from
the previous cycle's parameters when re-planning, else from a fixed set of generic starts (the least
effort of the solutions within the limits is kept). A second-order (height-function) first guess does
not work here: at home (0, 0) the mirror symmetry y -> -y, phi -> -phi makes dy and dtheta odd in
the amplitude, so their quadratic terms vanish and only dx and rho have them. The result is checked
against the limits on a grid; :func:`prove_cycle` proves a solution between samples.
"""
from dataclasses import dataclass
from functools import cached_property

import numpy as np

from ..gaits.base import SinusoidGait
from ..gaits.feasibility import violations
from ..mechanics import ConvergenceError, SingularConfigurationError, simulate
from .synthesis import length_scale

SEARCH_TOL = 1e-9         # quadrature tolerance that sets the solver's node count
JACOBIAN_STEP = 1e-7      # forward-difference step [rad] of the map's Jacobian
TOLERANCE = 1e-8          # |request - achieved| per scaled output (m by the board's length, rad, ...)
MAX_ITERATIONS = 25
SEED_GAIN = 0.07          # scaled dx per rad^2 of effort-normalised amplitude at home (the family's x term)
SEED_SIZE = (0.2, 1.2)    # [rad] smallest and largest amplitude of a generic start
GRID = 200                # samples of a cycle on which the solver checks the limits
FINAL_TOL = 1e-11         # quadrature tolerance of the displacement reported for a solution


class CycleError(ValueError):
    """No rest-to-rest cycle of the family gives the request within the limits; says why."""


@dataclass(frozen=True)
class RestToRestFamily:
    """phi_i(t) = c_i0 + sum_k a_ik sin(k w t) + b_ik cos(k w t), k = 1..``degree``, with phi, phi_dot and
    phi_ddot zero at t = 0 (and so at t = period); ``home`` is added (the rest position)."""

    period: float = 4.0
    degree: int = 3
    home: tuple = (0.0, 0.0)

    @property
    def omega(self):
        return 2.0 * np.pi / self.period

    @cached_property
    def _coordinates(self):
        """(2 M, M - 1) each for the sine and the cosine terms: a = S alpha, b = C beta, columns
        orthonormal in the effort metric int (a_k k w)^2 + (b_k k w)^2 ... dt = (T/2) sum (k w)^2 (a^2 + b^2)."""
        k = np.arange(1, self.degree + 1, dtype=float)
        root = np.sqrt(0.5 * self.period) * k * self.omega       # effort = |root * a|^2 + |root * b|^2
        out = []
        for constraint in (k, k**2):                              # phi_dot(0): sum k a = 0; phi_ddot(0): sum k^2 b
            # a = alpha / root with (constraint / root) . alpha = 0: an orthonormal null space of that row
            row = constraint / root
            _, _, vt = np.linalg.svd(row[None, :])
            out.append(vt[1:].T / root[:, None])
        return tuple(out)

    @property
    def size(self):
        return 4 * (self.degree - 1)

    def coefficients(self, p):
        """(sin_coeffs, cos_coeffs, offset) of the SinusoidGait: (2, M), (2, M), (2,)."""
        S, C = self._coordinates
        q = np.asarray(p, dtype=float).reshape(2, 2, self.degree - 1)
        sin_coeffs = q[:, 0] @ S.T
        cos_coeffs = q[:, 1] @ C.T
        return sin_coeffs, cos_coeffs, np.asarray(self.home, dtype=float) - cos_coeffs.sum(axis=1)

    def gait(self, p, name='planned cycle'):
        sin_coeffs, cos_coeffs, offset = self.coefficients(p)
        return SinusoidGait(sin_coeffs, cos_coeffs, offset=offset, period=self.period, name=name)

    def effort(self, p):
        """int_0^T |phi_dot|^2 dt [rad^2/s]: |p|^2 by the choice of coordinates."""
        return float(np.sum(np.square(p)))

    def basis(self, t):
        """(r - home, r_dot, r_ddot) = B_o(t) p: three arrays (len(t), 2, size), the family being linear."""
        out = [np.empty((len(t), 2, self.size)) for _ in range(3)]
        shifted = RestToRestFamily(self.period, self.degree)
        for j, e in enumerate(np.eye(self.size)):
            for o, values in enumerate(shifted.gait(e).evaluate(t)):
                out[o][:, :, j] = values
        return out

    def expressions(self, p):
        """phi1(t), phi2(t) as expressions of the gait generator's whitelist (t in s), exact to 17 digits."""
        # Python floats: numpy >= 2 writes a numpy scalar's repr as 'np.float64(...)', which the whitelist refuses.
        sin_coeffs, cos_coeffs, offset = (np.asarray(c).tolist() for c in self.coefficients(p))
        w = float(self.omega)
        out = []
        for i in range(2):
            terms = [f'{offset[i]!r}']
            for k in range(self.degree):
                terms.append(f'{sin_coeffs[i][k]!r}*sin({(k + 1) * w!r}*t)')
                terms.append(f'{cos_coeffs[i][k]!r}*cos({(k + 1) * w!r}*t)')
            out.append(' + '.join(terms).replace('+ -', '- '))
        return tuple(out)


@dataclass(frozen=True)
class Cycle:
    """A solved cycle: its parameters and gait, the displacement (dx, dy, dtheta) it gives from
    momentum ``rho0`` and the momentum it ends with (0 up to the solver's tolerance)."""

    params: np.ndarray
    gait: SinusoidGait
    rho0: float
    displacement: np.ndarray
    rho_end: float

    @property
    def effort(self):
        return float(np.sum(np.square(self.params)))


class CycleMap:
    """The map from a family's parameters to one cycle's outcome on a model, with what the solver needs:
    its scaled outputs, Jacobian and the limits on a grid.

    Outputs are scaled to be comparable: dx, dy by the board's length L, dtheta as is, and rho_end by
    how far that momentum would carry the board during one more period at home, in board lengths.
    """

    def __init__(self, model, family, limits):
        self.model, self.family, self.limits = model, family, limits
        L = length_scale(model)
        coast = np.linalg.norm(model.evaluate_fast(np.asarray(family.home, float)[None]).G[0][:2])
        self.scale = np.array([L, L, 1.0, L / (coast * family.period)])
        self.t = np.linspace(0.0, family.period, GRID, endpoint=False)
        self._basis = [b.reshape(-1, family.size) for b in family.basis(self.t)]
        self._r_basis = family.basis(self.t)[0]

    def outcome(self, p, rho0=0.0, nodes=None, tol=SEARCH_TOL):
        """(dx, dy, dtheta, rho_end) of one cycle from momentum ``rho0`` (unscaled): on ``nodes``
        quadrature nodes, else adaptive to ``tol``."""
        res = simulate(self.model, self.family.gait(p), rho0=rho0, singular_margin=None, nodes=nodes, tol=tol)
        return np.append(res.final_pose, res.rho[-1]), res.t.size

    def scaled(self, p, rho0, nodes):
        return self.outcome(p, rho0, nodes)[0] / self.scale

    def jacobian(self, p, rho0, nodes, base):
        return np.stack([(self.scaled(p + JACOBIAN_STEP * e, rho0, nodes) - base) / JACOBIAN_STEP
                         for e in np.eye(self.family.size)], axis=1)

    def newton(self, p, goal, rho0=0.0):
        """Damped Gauss-Newton with minimum-norm steps from ``p`` towards the scaled ``goal``:
        (p, max |residual|).

        On the node count the adaptive quadrature takes at the start (finite differences need one
        fixed quadrature); again on a larger count if the solution needs more nodes."""
        p = np.asarray(p, dtype=float)
        for _ in range(3):
            nodes = self.outcome(p, rho0)[1]
            p, error = self._newton(p, goal, rho0, nodes)
            if error > TOLERANCE or self.outcome(p, rho0)[1] <= nodes:
                break
        return p, error

    def _newton(self, p, goal, rho0, nodes):
        value = self.scaled(p, rho0, nodes)
        residual = value - goal
        for _ in range(MAX_ITERATIONS):
            error = np.max(np.abs(residual))
            if error <= TOLERANCE:
                break
            step = np.linalg.lstsq(self.jacobian(p, rho0, nodes, value), -residual, rcond=None)[0]
            for _ in range(8):              # halve the step until the residual falls
                trial = p + step
                try:
                    trial_value = self.scaled(trial, rho0, nodes)
                except (ConvergenceError, SingularConfigurationError):
                    step = step / 2.0
                    continue
                if np.max(np.abs(trial_value - goal)) < error:
                    p, value = trial, trial_value
                    residual = value - goal
                    break
                step = step / 2.0
            else:
                break
        return p, float(np.max(np.abs(residual)))

    def excess(self, p):
        """The largest ratio of |phi - home|, |phi_dot|, |phi_ddot| to its limit on the grid, and of
        the singular margin's bound to the margin (<= 1: within every limit on the grid)."""
        bounds = (self.limits.position, self.limits.velocity, self.limits.acceleration)
        home = np.tile(np.asarray(self.family.home, float), GRID)
        values = [self._basis[0] @ p + home] + [B @ p for B in self._basis[1:]]
        ratios = [np.max(np.abs(v)) / b for v, b in zip(values, bounds)]
        margin = np.min(self.model.margin(self._r_basis @ p + np.asarray(self.family.home, float)))
        ratios.append(self.limits.singular_margin / max(margin, 1e-12))
        return max(ratios)


def solve_cycle(cycle_map, request, rho0=0.0, warm=None, seeds=8):
    """A rest-to-rest cycle of ``cycle_map``'s family moving the board by ``request`` = (dx, dy, dtheta)
    [m, m, rad] from momentum ``rho0``, ending with zero momentum, within the limits on the grid.

    Parameters
    ----------
    cycle_map : CycleMap
    request : (3,) body-frame displacement of the cycle.
    rho0 : float
        Scaled momentum at the cycle's start (0: the board at rest).
    warm : (n,), optional
        Parameters to start Gauss-Newton from (the previous cycle's, in closed loop): when it
        converges within the limits that solution is returned; otherwise the generic starts follow.
    seeds : int
        Generic starts; the least-effort solution within the limits among them is returned.

    Returns
    -------
    Cycle

    Raises
    ------
    CycleError
        No solution found, or the one found leaves a limit (which one and by how much).
    """
    request = np.asarray(request, dtype=float)
    if request.shape != (3,) or not np.all(np.isfinite(request)) or not np.isfinite(rho0):
        raise ValueError(f'a cycle request is three finite numbers and a finite momentum, got '
                         f'{request.tolist()} and {rho0!r}')
    goal = np.append(request, 0.0) / cycle_map.scale
    if not np.any(goal) and rho0 == 0.0:
        return _cycle(cycle_map, np.zeros(cycle_map.family.size), rho0)
    tried, found = [], []
    starts = ([] if warm is None else [np.asarray(warm, dtype=float)]) + _seeds(cycle_map, goal, seeds)
    for k, start in enumerate(starts):
        try:
            p, error = cycle_map.newton(start, goal, rho0)
        except (ConvergenceError, SingularConfigurationError) as err:
            tried.append(f'start {k}: {err}')
            continue
        if error > TOLERANCE:
            tried.append(f'start {k} stopped {error:.2g} (scaled) short')
            continue
        excess = cycle_map.excess(p)
        if excess > 1.0:
            tried.append(f'start {k} found one {excess:.3g} times its tightest limit')
            continue
        if k == 0 and warm is not None:
            return _cycle(cycle_map, p, rho0)        # re-planning: the warm start's neighbour will do
        found.append(p)
    if found:
        return _cycle(cycle_map, min(found, key=lambda p: p @ p), rho0)
    raise CycleError(f'no rest-to-rest cycle for (dx, dy, dtheta) = {np.round(request, 6).tolist()} from '
                     f'momentum {rho0:.6g} within the limits: ' + '; '.join(tried or ['no start found']))


def _seeds(cycle_map, goal, count):
    """Generic starting points, sized so that a displacement quadratic in the amplitude (dx's order at
    home) would be about the request's: a fixed sequence, so that a plan is reproducible."""
    size = float(np.clip(np.sqrt(np.linalg.norm(goal[:3]) / SEED_GAIN), *SEED_SIZE))
    rng = np.random.default_rng(0)
    return [rng.normal(size=cycle_map.family.size) * size / np.sqrt(cycle_map.family.size) for _ in range(count)]


def _cycle(cycle_map, p, rho0):
    outcome = cycle_map.outcome(p, rho0, tol=FINAL_TOL)[0]
    return Cycle(params=p, gait=cycle_map.family.gait(p), rho0=float(rho0), displacement=outcome[:3],
                 rho_end=float(outcome[3]))


def prove_cycle(cycle_map, cycle):
    """The limit violations of a cycle between samples too (empty: proven within every limit)."""
    return violations(cycle.gait, cycle_map.limits, model=cycle_map.model)
