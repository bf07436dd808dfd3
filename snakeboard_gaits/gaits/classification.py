"""Classification of a gait (paper §8): purely kinematic, purely dynamic or kino-dynamic.

- Geometric side: the signed volume under each height function F_i over the region the loop
  encloses, counted with its winding number (a figure eight's two lobes count with opposite signs).
  It is computed from ``model.height_functions`` row by row: on each line phi2 = const the winding
  number is piecewise constant between the loop's crossings, and F_i is integrated exactly there
  by Gauss-Legendre quadrature. By Stokes it equals oint A_i . dr (checked in the tests).
- Dynamic side: the scaled momentum rho(t) from rest, from the simulation.
A gait is PK if rho stays ~0 (no dynamic phase), else PD if every volume is ~0 (no geometric phase
to first order), else KD.
"""
from dataclasses import dataclass

import numpy as np

from ..mechanics import simulate

LOOP_SAMPLES = 4096       # polygon approximating the loop (error ~ 1/LOOP_SAMPLES^2)
ROWS = 256                # rows in phi2 (split over the bands between tangent rows)
MIN_ROWS_PER_BAND = 16
NODES_PER_PIECE = 8       # Gauss-Legendre nodes along phi1 on each constant-winding piece
RELATIVE_TOL = 1e-4       # |volume| or |rho| below this fraction of its scale counts as zero
VOLUME_FLOOR = 1e-6       # a direction the loop barely moves (e.g. the OS's y) is judged on this
                          # fraction of the largest scale, not on its own (possibly zero) scale


def _row_pieces(loop, y):
    """Pieces (x0, x1, winding) of the line phi2 = y inside a closed polygon ``loop`` (n, 2)."""
    a, b = loop, np.roll(loop, -1, axis=0)
    up = (a[:, 1] <= y) & (b[:, 1] > y)
    down = (b[:, 1] <= y) & (a[:, 1] > y)
    crossing = up | down
    if not np.any(crossing):
        return []
    fraction = (y - a[crossing, 1]) / (b[crossing, 1] - a[crossing, 1])
    x = a[crossing, 0] + fraction * (b[crossing, 0] - a[crossing, 0])
    direction = np.where(up[crossing], 1, -1)
    order = np.argsort(x)
    x, direction = x[order], direction[order]
    # winding number of a point = signed count of crossings to its right (counter-clockwise positive)
    winding = np.cumsum(direction[::-1])[::-1]
    return [(x[k - 1], x[k], winding[k]) for k in range(1, len(x)) if winding[k] != 0]


def _row_rule(loop, rows):
    """Rows (phi2 values) and weights for integrating a row integral over the loop's phi2 range.

    The row integral has square-root kinks where a row is tangent to the loop (at every local
    extremum of phi2 along it), so the range is cut there and each band gets a Gauss-Legendre rule
    in the angle theta of y = mid - half cos(theta), which absorbs the square roots.
    """
    y = loop[:, 1]
    slope = np.sign(np.roll(y, -1) - y)
    turning = y[(slope != np.roll(slope, 1)) & (slope != 0)]
    edges = np.unique(np.concatenate([turning, [y.min(), y.max()]]))
    nodes, weights = np.polynomial.legendre.leggauss(max(MIN_ROWS_PER_BAND, rows // max(1, len(edges) - 1)))
    theta, w_theta = 0.5 * np.pi * (nodes + 1.0), 0.5 * np.pi * weights
    ys, ws = [], []
    for y0, y1 in zip(edges[:-1], edges[1:]):
        mid, half = 0.5 * (y0 + y1), 0.5 * (y1 - y0)
        ys.append(mid - half * np.cos(theta))
        ws.append(half * np.sin(theta) * w_theta)
    return np.concatenate(ys), np.concatenate(ws)


def winding_integral(loop, function, rows=ROWS, nodes=NODES_PER_PIECE):
    """Integral of ``function`` over the plane weighted by the winding number of a closed polygon.

    Parameters
    ----------
    loop : ndarray, shape (n, 2)
        Closed polygon (last vertex joins the first), in (phi1, phi2).
    function : callable
        ``function(points (..., 2)) -> (..., k)``, vectorised.
    rows, nodes : int
        Total rows in phi2 and Gauss-Legendre nodes per constant-winding piece in phi1.

    Returns
    -------
    ndarray, shape (k,)
    """
    gx, wx = np.polynomial.legendre.leggauss(nodes)
    points, weights = [], []
    for y, w_row in zip(*_row_rule(loop, rows)):
        for x0, x1, winding in _row_pieces(loop, y):
            half = 0.5 * (x1 - x0)
            points.append(np.stack([x0 + half * (gx + 1.0), np.full(nodes, y)], axis=-1))
            weights.append(w_row * winding * half * wx)
    if not points:
        return np.zeros(np.shape(function(loop[:1]))[-1])
    values = function(np.concatenate(points))
    return np.concatenate(weights) @ values


def loop_polygon(gait, samples=LOOP_SAMPLES):
    """The gait's closed curve sampled at ``samples`` equally spaced times, shape (samples, 2)."""
    return gait.evaluate(np.arange(samples) * (gait.period / samples))[0]


def enclosed_area(gait, samples=LOOP_SAMPLES):
    """Signed area oint phi1 dphi2 enclosed by the gait (counter-clockwise positive), in rad^2.

    Uses the exact derivative: the trapezoid rule on a periodic smooth integrand converges fast.
    """
    t = np.arange(samples) * (gait.period / samples)
    r, rdot, _ = gait.evaluate(t)
    return float(np.mean(r[:, 0] * rdot[:, 1]) * gait.period)


def height_volumes(model, gait, rows=ROWS):
    """Signed volume under each height function over the loop, shape (3,).

    Raises
    ------
    ValueError
        If a height function is not finite inside the loop (a singular point enclosed).
    """
    volumes = winding_integral(loop_polygon(gait), model.height_functions, rows=rows)
    if not np.all(np.isfinite(volumes)):
        raise ValueError(f'gait {gait.name!r} encloses a point where the height functions are not '
                         'finite (a singular configuration)')
    return volumes


def connection_line_integral(model, gait, samples=LOOP_SAMPLES):
    """oint A_i . dr and oint |A_i . dr| over one period, each shape (3,) (the geometric phase is
    minus the first; the second is the scale volumes are compared with)."""
    t = np.arange(samples) * (gait.period / samples)
    r, rdot, _ = gait.evaluate(t)
    integrand = np.einsum('nij,nj->ni', model.evaluate_fast(r).A, rdot)
    dt = gait.period / samples
    return integrand.sum(axis=0) * dt, np.abs(integrand).sum(axis=0) * dt


@dataclass
class Classification:
    """What moves a gait: its family and the numbers behind it.

    Attributes
    ----------
    family : str
        'PK' (rho ~ 0), else 'PD' (all volumes ~ 0), else 'KD'.
    volumes : ndarray (3,)
        Signed volume under F_1, F_2, F_3 (winding-number weighted).
    volume_scale : ndarray (3,)
        oint |A_i . dr|: what a volume is compared with.
    rho_max : float
        max |rho(t)| over the period, from rest.
    rho_scale : float
        int ||Sigma|| |rdot|^2 dt: the |rho| a generic motion of that speed would reach.
    area : float
        Signed area enclosed in (phi1, phi2).
    """

    family: str
    volumes: np.ndarray
    volume_scale: np.ndarray
    rho_max: float
    rho_scale: float
    area: float

    def as_dict(self):
        """JSON-friendly view."""
        return {'family': self.family, 'volumes': self.volumes.tolist(),
                'volume_scale': self.volume_scale.tolist(), 'rho_max': self.rho_max,
                'rho_scale': self.rho_scale, 'area': self.area}


def classify(model, gait, result=None, tol=RELATIVE_TOL):
    """Classify ``gait`` on ``model`` (paper §8).

    Parameters
    ----------
    model
        A mechanics model.
    gait : Gait
    result : SimulationResult, optional
        One period of ``simulate(model, gait)``, if already computed.
    tol : float
        Relative tolerance below which a volume or rho counts as zero.

    Returns
    -------
    Classification
    """
    result = simulate(model, gait) if result is None else result
    volumes = height_volumes(model, gait)
    _, volume_scale = connection_line_integral(model, gait)
    t = np.arange(LOOP_SAMPLES) * (gait.period / LOOP_SAMPLES)
    r, rdot, _ = gait.evaluate(t)
    sigma_norm = np.linalg.norm(model.evaluate_fast(r).Sigma, ord=2, axis=(-2, -1))
    rho_scale = float(np.sum(sigma_norm * np.sum(rdot**2, axis=-1)) * gait.period / LOOP_SAMPLES)
    rho_max = float(np.max(np.abs(result.rho)))
    if rho_max <= tol * rho_scale:
        family = 'PK'
    elif np.all(np.abs(volumes) <= tol * np.maximum(volume_scale, VOLUME_FLOOR * volume_scale.max())):
        family = 'PD'
    else:
        family = 'KD'
    return Classification(family=family, volumes=volumes, volume_scale=volume_scale, rho_max=rho_max,
                          rho_scale=rho_scale, area=enclosed_area(gait))
