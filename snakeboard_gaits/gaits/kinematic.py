"""Purely kinematic (PK) gaits: loops of integral curves of the rho_dot = 0 directions (paper §8.1, §9).

The scaled momentum obeys rho_dot = rdot^T Sigma(r) rdot. Where the discriminant -det Sigma is positive
the quadratic form has two null directions; a curve that always moves along one of them (and starts
from rest) keeps rho = 0, so its motion is purely geometric. A loop is closed from four such integral
curves, like the paper's rectangles: two along one family, two along the other, the last two lengths
solved so that the loop closes. The gait stops at each corner (where it switches family), so rdot
stays a null direction at every instant.
"""
import numpy as np
from numpy.polynomial import Chebyshev
from scipy.integrate import solve_ivp
from scipy.optimize import least_squares

from .families import PathGait, PolynomialSegment


class NoNullDirectionError(ValueError):
    """Where the discriminant -det(Sigma) < 0, no velocity keeps rho constant."""


MAX_TURN_COS = 0.5          # a segment may turn at most 60 degrees from its starting direction
ODE_TOL = 1e-12
CHEBYSHEV_DEGREE = 48
CHEBYSHEV_TRIM = 1e-12        # the integration's own tolerance
CLOSURE_TOL = 1e-10
CLOSING_REACH = 2.0         # the closing sides are searched up to twice the given side lengths
REGION_EDGE = 1e-6          # relative discriminant where a traced curve counts as leaving the region


def null_directions(sigma, r=None, clip=False):
    """Unit vectors u with u^T Sigma u = 0, for symmetric 2x2 ``sigma`` (batch shape (..., 2, 2)).

    In the eigenbasis of Sigma (eigenvalues l_min < 0 < l_max) the null directions are
    (sqrt(l_max), +-sqrt(-l_min)) / sqrt(l_max - l_min). They exist where the discriminant
    -det(Sigma) = -l_min l_max is >= 0.

    Parameters
    ----------
    sigma : ndarray, shape (..., 2, 2)
    r : ndarray, shape (..., 2), optional
        The configurations, only used to say where in an error message.
    clip : bool
        Instead of raising where there are none, return the directions minimising |u^T Sigma u|
        (the continuous extension used while locating the region's boundary).

    Returns
    -------
    first, second : ndarray, shape (..., 2)
        The two null directions (their labelling and sign are arbitrary; they coincide where the
        discriminant is zero).

    Raises
    ------
    NoNullDirectionError
        Where the discriminant is negative (both eigenvalues of one sign) or Sigma vanishes.
    """
    sigma = np.asarray(sigma, dtype=float)
    eigenvalues, vectors = np.linalg.eigh(0.5 * (sigma + np.swapaxes(sigma, -1, -2)))
    low, high = eigenvalues[..., 0], eigenvalues[..., 1]
    scale = np.maximum(np.abs(low), np.abs(high))
    bad = (low > 1e-14 * scale) | (high < -1e-14 * scale) | (scale == 0)
    if np.any(bad) and not clip:
        index = np.unravel_index(np.argmax(bad), bad.shape)
        where = f' at (phi1, phi2) = ({r[index][0]:.6g}, {r[index][1]:.6g})' if r is not None else ''
        raise NoNullDirectionError(
            f'no direction keeps rho constant{where}: the discriminant -det(Sigma) = '
            f'{-low[index] * high[index]:.3g} is negative (or Sigma vanishes there); '
            f'a purely kinematic gait cannot pass through this region')
    a = np.sqrt(np.clip(high, 0.0, None))
    b = np.sqrt(np.clip(-low, 0.0, None))
    norm = np.sqrt(a**2 + b**2)[..., None]
    first = (vectors[..., :, 0] * a[..., None] + vectors[..., :, 1] * b[..., None]) / norm
    second = (vectors[..., :, 0] * a[..., None] - vectors[..., :, 1] * b[..., None]) / norm
    return first, second


def null_direction_near(model, r, reference, clip=False):
    """The null direction at ``r`` (one point) closest to ``reference``, oriented along it.

    Parameters
    ----------
    model
        A mechanics model (``model.evaluate_fast(r).Sigma``).
    r, reference : array_like, shape (2,)
    clip : bool
        See :func:`null_directions`.

    Returns
    -------
    ndarray, shape (2,)
        A unit vector u with u^T Sigma(r) u = 0 and u . reference > 0.
    """
    r = np.asarray(r, dtype=float)
    candidates = null_directions(model.evaluate_fast(r).Sigma, r, clip=clip)
    dots = [float(np.dot(c, reference)) for c in candidates]
    best = int(np.argmax(np.abs(dots)))
    return candidates[best] * np.sign(dots[best])


def relative_discriminant(model, r):
    """-det(Sigma) / ||Sigma||^2 at r: in [-1, 1], > 0 where two null directions exist."""
    sigma = model.evaluate_fast(r).Sigma
    return model.discriminant(sigma) / max(np.sum(sigma**2), np.finfo(float).tiny)


def trace_null_curve(model, start, reference, length, strict=True):
    """Follow the null direction closest to ``reference`` from ``start`` for ``length`` rad of arc.

    Parameters
    ----------
    model
        A mechanics model.
    start, reference : array_like, shape (2,)
    length : float
        Arc length in rad (> 0).
    strict : bool
        If False, stop where the null directions cease to exist instead of raising.

    Returns
    -------
    curve : callable
        ``curve(sigma)`` -> points at arc lengths ``sigma``, shape (2, n) (dense output of an
        adaptive 8th-order integration to 1e-12).
    reached : float
        The arc length traced (``length`` unless ``strict`` is False and the region ended).

    Raises
    ------
    NoNullDirectionError
        With ``strict``, if the curve leaves the region with null directions, or turns by more than
        60 degrees from its start (then the two families can no longer be told apart reliably).
    """
    if not length > 0:
        raise ValueError(f'segment length must be positive, got {length!r}')
    # steer by the null direction at the start, not the rough hint: the other family is then far
    reference = null_direction_near(model, start, reference)

    def rhs(_, r):
        return null_direction_near(model, r, reference, clip=True)

    def region_ends(_, r):
        return relative_discriminant(model, r) - REGION_EDGE

    def turns_away(_, r):
        return np.dot(null_direction_near(model, r, reference, clip=True), reference) - MAX_TURN_COS

    for event in (region_ends, turns_away):
        event.terminal = True
    solution = solve_ivp(rhs, (0.0, length), np.asarray(start, dtype=float), method='DOP853',
                         rtol=ODE_TOL, atol=ODE_TOL, dense_output=True, events=(region_ends, turns_away))
    if solution.status < 0:
        raise NoNullDirectionError(f'integrating the null direction field failed: {solution.message}')
    reached = float(solution.t[-1])
    if strict and reached < length:
        end = solution.y[:, -1]
        reason = ('the discriminant -det(Sigma) turns negative there' if solution.t_events[0].size
                  else 'the curve has turned by 60 degrees, the two families are no longer apart')
        raise NoNullDirectionError(
            f'cannot follow a rho-preserving direction beyond (phi1, phi2) = ({end[0]:.6g}, '
            f'{end[1]:.6g}), {reached:.4g} rad along the curve from ({start[0]:.6g}, {start[1]:.6g}): '
            f'{reason}; use a shorter side or another start')
    return solution.sol, reached


def curve_segment(curve, begin, end):
    """The part of a traced curve between arc lengths ``begin`` and ``end`` as a segment, s in [0, 1].

    ``end < begin`` traverses it backwards.

    Returns
    -------
    PolynomialSegment
    """
    series = [Chebyshev.interpolate(lambda s, j=j: curve(begin + s * (end - begin))[j],
                                    CHEBYSHEV_DEGREE, domain=[0.0, 1.0]) for j in range(2)]
    # drop the coefficients below rounding (a straight side keeps degree 1): faster to evaluate
    return PolynomialSegment([c.trim(CHEBYSHEV_TRIM * max(1.0, np.abs(c.coef).max())) for c in series])


def rectangle_loop(model, start, first_direction, lengths, turn=1):
    """Four integral curves forming a closed, rectangle-like loop that keeps rho = 0.

    Sides 1 and 3 follow the null family closest to ``first_direction`` (forwards, then back), sides
    2 and 4 the other family. Side 3 runs from the end of side 2 to where it meets the other-family
    curve through ``start``; side 4 closes the loop along that curve.

    Parameters
    ----------
    model
        A mechanics model.
    start : (float, float)
        First corner in rad.
    first_direction : (float, float)
        Rough direction of side 1, e.g. (1, 1).
    lengths : (float, float)
        Arc lengths of sides 1 and 2 in rad.
    turn : {1, -1}
        1 turns left at each corner (counter-clockwise loop), -1 right.

    Returns
    -------
    list of PolynomialSegment
        Four segments, the last ending at ``start`` (to 1e-10 rad).

    Raises
    ------
    NoNullDirectionError
        If a side leaves the region where null directions exist, or the loop cannot be closed.
    """
    start, first_direction = np.asarray(start, dtype=float), np.asarray(first_direction, dtype=float)
    lengths = np.asarray(lengths, dtype=float)
    if turn not in (1, -1) or start.shape != (2,) or first_direction.shape != (2,) \
            or lengths.shape != (2,) or not np.all(np.isfinite(np.r_[start, first_direction, lengths])) \
            or not np.all(lengths > 0) or not np.any(first_direction):
        raise ValueError(f'a loop needs a finite start (2,), a non-zero first_direction (2,), two '
                         f'positive lengths and turn = +1 or -1; got start={start.tolist()}, '
                         f'first_direction={first_direction.tolist()}, lengths={lengths.tolist()}, '
                         f'turn={turn!r}')
    h1 = null_direction_near(model, start, first_direction)
    h2 = turn * np.array([-h1[1], h1[0]])
    side1, _ = trace_null_curve(model, start, h1, lengths[0])
    corner1 = side1(lengths[0])
    side2, _ = trace_null_curve(model, corner1, h2, lengths[1])
    corner2 = side2(lengths[1])
    reach = CLOSING_REACH * lengths
    back, reach[0] = trace_null_curve(model, corner2, -h1, reach[0], strict=False)
    # side 4 backwards: from start along the second family, the way side 2 went
    home, reach[1] = trace_null_curve(model, start, h2, reach[1], strict=False)
    fit = least_squares(lambda s: back(s[0]) - home(s[1]), np.minimum(lengths, 0.99 * reach),
                        bounds=(1e-9, reach), xtol=1e-15, ftol=1e-15, gtol=1e-15)
    if np.linalg.norm(fit.fun) > CLOSURE_TOL:
        raise NoNullDirectionError(
            f'cannot close a loop of null-direction curves from ({start[0]:.6g}, {start[1]:.6g}) '
            f'with sides {lengths.tolist()}: the closing sides miss each other by '
            f'{np.linalg.norm(fit.fun):.3g} rad (they leave the region with null directions first)')
    s3, s4 = fit.x
    return [curve_segment(side1, 0.0, lengths[0]), curve_segment(side2, 0.0, lengths[1]),
            curve_segment(back, 0.0, s3), curve_segment(home, s4, 0.0)]


def kinematic_gait(model, loops, period=2.0 * np.pi, name='purely_kinematic'):
    """A purely kinematic gait made of one or more rectangle-like null-direction loops.

    Parameters
    ----------
    model
        A mechanics model, at the parameters the gait is designed for (Sigma depends on them).
    loops : sequence of dict
        Keyword arguments of :func:`rectangle_loop` (``start``, ``first_direction``, ``lengths``,
        ``turn``); every loop must start at the same corner (e.g. the two loops of a figure eight).
    period : float
    name : str

    Returns
    -------
    PathGait
        Stops at every corner; durations proportional to arc length.
    """
    segments = []
    for loop in loops:
        segments.extend(rectangle_loop(model, **loop))
    return PathGait(segments, period=period, name=name)
