"""Compiled loops over the generated VIS closed forms (numba: one call for N points costs about as much
as ten numpy operations, where the same arithmetic in numpy costs hundreds).

``cache=True`` keeps the machine code in __pycache__ between runs where that folder is writable.
"""
import math

import numpy as np
from numba import njit

from . import _vis_closed_form

_point = njit(error_model='numpy', cache=True)(_vis_closed_form.point)
_height = njit(error_model='numpy', cache=True)(_vis_closed_form.height)

POINT_WIDTH = 16    # A (6, row-major), G (3), Sigma11, Sigma12, Sigma22, h, beta (2), margin


@njit(error_model='numpy', cache=True)
def vis_points(phi, params):
    """Closed forms and constraint margin at each row of ``phi`` (N, 2): an (N, 16) array."""
    m, j, R, H, m0, j0 = params[0], params[1], params[2], params[3], params[4], params[5]
    out = np.empty((phi.shape[0], POINT_WIDTH))
    for i in range(phi.shape[0]):
        s1, c1 = math.sin(phi[i, 0]), math.cos(phi[i, 0])
        s2, c2 = math.sin(phi[i, 1]), math.cos(phi[i, 1])
        values = _point(s1, c1, s2, c2, m, j, R, H, m0, j0, math.sqrt)
        for k in range(15):
            out[i, k] = values[k]
        # Sine of the angle between the constraint rows a = (-s1, c1, R + H c1), b = (s2, -c2, R + H c2).
        a3, b3 = R + H * c1, R + H * c2
        x, y, z = c1 * b3 + a3 * c2, a3 * s2 + s1 * b3, s1 * c2 - c1 * s2
        out[i, 15] = math.sqrt((x * x + y * y + z * z) / ((1.0 + a3 * a3) * (1.0 + b3 * b3)))
    return out


@njit(error_model='numpy', cache=True)
def vis_point(phi1, phi2, m, j, R, H, m0, j0):
    """The closed forms at one point as a tuple: A (6, row-major), G (3), Sigma11, Sigma12, Sigma22,
    h, beta (2)."""
    return _point(math.sin(phi1), math.cos(phi1), math.sin(phi2), math.cos(phi2), m, j, R, H, m0, j0,
                  math.sqrt)


@njit(error_model='numpy', cache=True)
def vis_heights(phi, params):
    """Height functions at each row of ``phi`` (N, 2): an (N, 3) array."""
    out = np.empty((phi.shape[0], 3))
    for i in range(phi.shape[0]):
        s1, c1 = math.sin(phi[i, 0]), math.cos(phi[i, 0])
        s2, c2 = math.sin(phi[i, 1]), math.cos(phi[i, 1])
        values = _height(s1, c1, s2, c2, params[0], params[1], params[2], params[3], params[4],
                         params[5], math.sqrt)
        for k in range(3):
            out[i, k] = values[k]
    return out
