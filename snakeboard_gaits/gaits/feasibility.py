"""Feasibility of a gait on the robot: joint angle, velocity and acceleration limits, and distance to
the singular set, from ``limits`` in config/robot.yaml. An infeasible gait is rejected with a message
naming the limit, the joint, the value and the time of each violation.
"""
from dataclasses import dataclass

import numpy as np

SAMPLES = 4001           # per period: a smooth peak between samples is missed by ~(w dt)^2 / 8 relative
                         # (3e-7 for the fundamental of a 2 pi s gait, 3e-6 for its 3rd harmonic)
JOINTS = ('front_joint', 'rear_joint')


class InfeasibleGaitError(ValueError):
    """A gait that violates a limit; ``violations`` lists every one."""

    def __init__(self, message, violations):
        super().__init__(message)
        self.violations = violations


@dataclass(frozen=True)
class Limits:
    """Symmetric joint limits and the smallest allowed distance to the singular set.

    Attributes
    ----------
    position : float      |phi_i| [rad]
    velocity : float      |dphi_i/dt| [rad/s]
    acceleration : float  |d2phi_i/dt2| [rad/s^2]
    singular_margin : float
        Smallest allowed sine of the angle between the two wheel constraints (``model.margin``).
    """

    position: float
    velocity: float
    acceleration: float
    singular_margin: float

    def __post_init__(self):
        for name in ('position', 'velocity', 'acceleration', 'singular_margin'):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not value > 0 \
                    or not np.isfinite(value):
                raise ValueError(f'limits.{name} must be a positive finite number, got {value!r}')

    @classmethod
    def from_parameters(cls, params):
        """From flattened robot parameters (``limits.position``, ...), e.g. ``config.load_parameters()``."""
        try:
            return cls(**{name: params[f'limits.{name}'] for name in
                          ('position', 'velocity', 'acceleration', 'singular_margin')})
        except KeyError as err:
            raise ValueError(f'robot parameters lack {err.args[0]}') from None


@dataclass(frozen=True)
class Violation:
    """One violated limit: where it is worst over the period."""

    limit: str
    joint: str
    value: float
    bound: float
    time: float
    unit: str

    def __str__(self):
        unit = f' {self.unit}' if self.unit else ''
        return (f'{self.limit} limit: {self.joint} reaches {self.value:+.4g}{unit} at '
                f't = {self.time:.4g} s (limit {self.bound:g}{unit})')


def violations(gait, limits, model=None, samples=SAMPLES, joint_names=JOINTS):
    """Every limit one period of ``gait`` violates, worst sample of each.

    Parameters
    ----------
    gait : Gait
    limits : Limits
    model : optional
        A mechanics model; if given, its ``margin`` is checked against ``limits.singular_margin``.
    samples : int
        Samples over one period.
    joint_names : (str, str)

    Returns
    -------
    list of Violation
        Empty if feasible. Joint limits first (per limit and joint), then the singular margin.
    """
    t = np.linspace(0.0, gait.period, samples)
    r, rdot, rddot = gait.evaluate(t)
    found = []
    for limit, values, bound, unit in (('position', r, limits.position, 'rad'),
                                       ('velocity', rdot, limits.velocity, 'rad/s'),
                                       ('acceleration', rddot, limits.acceleration, 'rad/s^2')):
        for joint, name in enumerate(joint_names):
            worst = int(np.argmax(np.abs(values[:, joint])))
            if not abs(values[worst, joint]) <= bound:            # NaN counts as a violation
                found.append(Violation(limit, f'{name} (phi{joint + 1})', float(values[worst, joint]),
                                       bound, float(t[worst]), unit))
    if model is not None:
        margin = np.asarray(model.margin(r), dtype=float)
        worst = int(np.argmin(np.where(np.isnan(margin), -np.inf, margin)))
        if not margin[worst] >= limits.singular_margin:
            found.append(Violation('singular_margin',
                                   f'both joints at (phi1, phi2) = ({r[worst, 0]:+.4f}, {r[worst, 1]:+.4f})',
                                   float(margin[worst]), limits.singular_margin, float(t[worst]), ''))
    return found


def require_feasible(gait, limits, model=None, samples=SAMPLES, joint_names=JOINTS):
    """Raise :class:`InfeasibleGaitError` unless ``gait`` respects every limit (see :func:`violations`).

    Returns
    -------
    Gait
        ``gait`` itself, when feasible.
    """
    found = violations(gait, limits, model=model, samples=samples, joint_names=joint_names)
    if found:
        raise InfeasibleGaitError(f'gait {gait.name!r} is infeasible: ' + '; '.join(map(str, found)),
                                  found)
    return gait
