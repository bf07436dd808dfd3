"""Joint angle <-> motor position, in one place: belt ratio, encoder resolution, direction, zero offset.

motor_rev = direction * belt_ratio * joint_rad / (2 pi) + zero_offset_rev, and
motor_units = motor_rev * units_per_rev, where ``units_per_rev`` is the encoder's counts per
revolution for CiA 402 drives and 1 for ODrive (which speaks revolutions).
"""
import math
from dataclasses import dataclass, replace


@dataclass(frozen=True)
class Transmission:
    """The drive train of one joint.

    Attributes
    ----------
    belt_ratio : float
        Motor revolutions per joint revolution (sprocket teeth ratio), > 0.
    units_per_rev : float
        Motor units per motor revolution (encoder counts, or 1 for revolutions), > 0.
    direction : int
        +1 or -1: sign between motor and joint rotation.
    zero_offset_rev : float
        Motor position [rev] at joint angle zero.
    torque_constant : float
        Motor torque per current [N m / A] (effort = joint torque).
    """

    belt_ratio: float
    units_per_rev: float
    direction: int = 1
    zero_offset_rev: float = 0.0
    torque_constant: float = 0.0

    def __post_init__(self):
        if not (math.isfinite(self.belt_ratio) and self.belt_ratio > 0):
            raise ValueError(f'belt_ratio must be a positive number, got {self.belt_ratio!r}')
        if not (math.isfinite(self.units_per_rev) and self.units_per_rev > 0):
            raise ValueError(f'units_per_rev must be a positive number, got {self.units_per_rev!r}')
        if self.direction not in (1, -1):
            raise ValueError(f'direction must be +1 or -1, got {self.direction!r}')
        if not math.isfinite(self.zero_offset_rev):
            raise ValueError(f'zero_offset_rev must be finite, got {self.zero_offset_rev!r}')

    @property
    def _scale(self):
        """Motor units per joint radian (signed)."""
        return self.direction * self.belt_ratio * self.units_per_rev / (2.0 * math.pi)

    def to_motor(self, angle):
        """Joint angle [rad] -> motor position [motor units]."""
        return angle * self._scale + self.zero_offset_rev * self.units_per_rev

    def to_joint(self, position):
        """Motor position [motor units] -> joint angle [rad]."""
        return (position - self.zero_offset_rev * self.units_per_rev) / self._scale

    def velocity_to_motor(self, rate):
        """Joint velocity [rad/s] -> motor velocity [motor units/s]."""
        return rate * self._scale

    def velocity_to_joint(self, rate):
        """Motor velocity [motor units/s] -> joint velocity [rad/s]."""
        return rate / self._scale

    def effort(self, current):
        """Joint torque [N m] from motor current [A] through the belt."""
        return self.direction * self.torque_constant * self.belt_ratio * current

    def zeroed_at(self, position):
        """A copy whose joint zero is the motor position ``position`` [motor units]."""
        if not math.isfinite(position):
            raise ValueError(f'cannot zero at a non-finite motor position {position!r}')
        return replace(self, zero_offset_rev=position / self.units_per_rev)
