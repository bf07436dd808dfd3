"""The gait interface: a closed curve r(t) = (phi1(t), phi2(t)) with exact derivatives."""
from abc import ABC, abstractmethod

import numpy as np


class Gait(ABC):
    """A periodic joint trajectory with analytic first and second derivatives.

    Subclasses implement :meth:`evaluate`; ``period`` is the time of one cycle in seconds.
    """

    name: str = 'gait'
    period: float = 2.0 * np.pi

    @abstractmethod
    def evaluate(self, t):
        """Return ``(r, rdot, rddot)``, each of shape ``np.shape(t) + (2,)``, in rad, rad/s, rad/s^2."""

    def __call__(self, t):
        return self.evaluate(t)[0]


class SinusoidGait(Gait):
    """phi_i(t) = offset_i + sum_k a_ik sin(k w t) + b_ik cos(k w t), w = 2 pi / period.

    ``sin_coeffs`` and ``cos_coeffs`` have shape (2, K): row i is joint i, column k-1 is harmonic k.
    """

    def __init__(self, sin_coeffs, cos_coeffs=None, offset=(0.0, 0.0), period=2.0 * np.pi,
                 name='sinusoid'):
        self.sin_coeffs = np.atleast_2d(np.asarray(sin_coeffs, dtype=float))
        if cos_coeffs is None:
            cos_coeffs = np.zeros_like(self.sin_coeffs)
        self.cos_coeffs = np.atleast_2d(np.asarray(cos_coeffs, dtype=float))
        if self.sin_coeffs.shape != self.cos_coeffs.shape or self.sin_coeffs.shape[0] != 2:
            raise ValueError('sin_coeffs and cos_coeffs must both have shape (2, K)')
        self.offset = np.asarray(offset, dtype=float)
        if not (np.isfinite(period) and period > 0):
            raise ValueError(f'period must be a positive finite number, got {period!r}')
        self.period = float(period)
        self.name = name

    def evaluate(self, t):
        t = np.asarray(t, dtype=float)
        w = 2.0 * np.pi / self.period
        k = np.arange(1, self.sin_coeffs.shape[1] + 1)
        phase = np.multiply.outer(t, k * w)                  # (..., K)
        s, c = np.sin(phase), np.cos(phase)
        a, b = self.sin_coeffs, self.cos_coeffs              # (2, K)
        kw = k * w
        r = self.offset + s @ a.T + c @ b.T
        rdot = c @ (a * kw).T - s @ (b * kw).T
        rddot = -(s @ (a * kw**2).T) - c @ (b * kw**2).T
        return r, rdot, rddot
