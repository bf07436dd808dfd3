"""A motor behind a cascaded position/velocity/current controller, in motor revolutions."""
import math
from dataclasses import dataclass


@dataclass
class MotorParams:
    """Controller bandwidths [Hz], limits (rev/s, A), torque constant [N m/A], inertia [kg m^2]."""

    position_bandwidth: float
    velocity_bandwidth: float
    velocity_limit: float
    current_limit: float
    torque_constant: float
    inertia: float
    counts_per_rev: float


class MotorModel:
    """P position loop with velocity feed-forward, P velocity loop, saturated current; Euler steps.

    ``mode`` of :meth:`step`: ``'position'`` follows (target, velocity feed-forward); ``'brake'``
    drives the velocity to zero within the current limit; ``'off'`` coasts (no current).
    """

    SUBSTEP = 5e-4
    VISCOUS = 0.5  # 1/s: the belt's and bearings' damping while coasting

    def __init__(self, params, position=0.0):
        self.params = params
        self.position = position
        self.velocity = 0.0
        self.current = 0.0

    def step(self, dt, mode, target=0.0, velocity_ff=0.0):
        """Advance ``dt`` seconds."""
        p = self.params
        kp = 2 * math.pi * p.position_bandwidth
        kv = 2 * math.pi * p.velocity_bandwidth
        steps = max(1, int(math.ceil(dt / self.SUBSTEP)))
        h = dt / steps
        for _ in range(steps):
            if mode == 'off':
                self.current = 0.0
                accel = -self.VISCOUS * self.velocity
            else:
                wanted = velocity_ff + kp * (target - self.position) if mode == 'position' else 0.0
                wanted = max(-p.velocity_limit, min(p.velocity_limit, wanted))
                current = 2 * math.pi * p.inertia * kv * (wanted - self.velocity) / p.torque_constant
                self.current = max(-p.current_limit, min(p.current_limit, current))
                accel = p.torque_constant * self.current / (2 * math.pi * p.inertia)
            self.velocity += accel * h
            self.position += self.velocity * h

    def encoder_counts(self):
        """The quantized position an incremental encoder reports [counts]."""
        return math.floor(self.position * self.params.counts_per_rev)
