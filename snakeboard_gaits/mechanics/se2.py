"""SE(2): poses g = (x, y, theta), body velocities xi = (v1, v2, omega), with g_dot = g xi (left-invariant)."""
import math

import numpy as np


def body_to_global(theta, xi):
    """Global velocity (x_dot, y_dot, theta_dot) of body velocity ``xi`` at heading ``theta``.

    Vectorised: ``theta`` has shape (...), ``xi`` shape (..., 3).
    """
    theta = np.asarray(theta, dtype=float)
    xi = np.asarray(xi, dtype=float)
    c, s = np.cos(theta), np.sin(theta)
    return np.stack([c * xi[..., 0] - s * xi[..., 1], s * xi[..., 0] + c * xi[..., 1], xi[..., 2]],
                    axis=-1)


def global_to_body(theta, g_dot):
    """Inverse of :func:`body_to_global`."""
    return body_to_global(-np.asarray(theta, dtype=float), g_dot)


def _arc(w):
    """sin(w)/w and (1 - cos(w))/w: the straight-line limit w -> 0 by their Taylor series below
    |w| < 1e-4 (error below 1e-18)."""
    if abs(w) < 1e-4:
        return 1.0 - w * w / 6.0, w / 2.0 - w ** 3 / 24.0
    return np.sin(w) / w, (1.0 - np.cos(w)) / w


def exp(xi, dt=1.0):
    """Group exponential: the relative pose reached by holding body velocity ``xi`` for ``dt``.

    Exact, including the straight-line limit omega -> 0.
    """
    v1, v2, w = (float(c) * dt for c in xi)
    a, b = _arc(w)
    return np.array([a * v1 - b * v2, b * v1 + a * v2, w])


def log(g):
    """Inverse of :func:`exp` (dt = 1): the body velocity held for a unit time that reaches ``g``,
    heading change taken as given (not wrapped)."""
    x, y, w = (float(c) for c in g)
    a, b = _arc(w)
    # exp's (x, y) = [[a, -b], [b, a]] (v1, v2): a rotation-scaling, inverted in closed form
    d = a * a + b * b
    return np.array([(a * x + b * y) / d, (a * y - b * x) / d, w])


def compose(g, h):
    """Group product g h: pose ``h`` (given relative to ``g``) expressed in the frame ``g`` is given in.
    Vectorised over poses (..., 3)."""
    g, h = np.asarray(g, dtype=float), np.asarray(h, dtype=float)
    c, s = np.cos(g[..., 2]), np.sin(g[..., 2])
    return np.stack([g[..., 0] + c * h[..., 0] - s * h[..., 1],
                     g[..., 1] + s * h[..., 0] + c * h[..., 1], g[..., 2] + h[..., 2]], axis=-1)


def inverse(g):
    """Group inverse: compose(g, inverse(g)) is the identity. Vectorised over poses (..., 3)."""
    g = np.asarray(g, dtype=float)
    c, s = np.cos(g[..., 2]), np.sin(g[..., 2])
    return np.stack([-c * g[..., 0] - s * g[..., 1], s * g[..., 0] - c * g[..., 1], -g[..., 2]],
                    axis=-1)


def wrap_angle(a):
    """Angle(s) wrapped to [-pi, pi)."""
    return (np.asarray(a) + np.pi) % (2.0 * np.pi) - np.pi


def yaw_to_quaternion(yaw, quaternion):
    """Set ``quaternion`` (any object with x, y, z, w, e.g. a geometry_msgs/Quaternion) in place to
    the rotation by ``yaw`` about z."""
    quaternion.x, quaternion.y = 0.0, 0.0
    quaternion.z, quaternion.w = math.sin(yaw / 2.0), math.cos(yaw / 2.0)


def quaternion_to_yaw(q):
    """The heading (ZYX yaw, in [-pi, pi]) of a quaternion ``q`` with fields x, y, z, w."""
    return math.atan2(2.0 * (q.w * q.z + q.x * q.y), 1.0 - 2.0 * (q.y * q.y + q.z * q.z))
