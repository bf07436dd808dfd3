"""The gait generator's setpoint schedule: ramps, gaits, switches and stops without a jump.

A schedule is a sequence of segments on one time axis (seconds, any origin). Every change of plan
(start, gait switch, stop, end of the requested cycles) is joined by a quintic blend that matches
position, velocity and acceleration at both ends, so the commanded joints never step in position,
velocity or acceleration. Every segment is checked against the joint limits before it is accepted;
a plan that cannot be made feasible is refused and the current plan is kept. Pure: no ROS.
"""
from dataclasses import dataclass
from typing import Callable, NamedTuple, Optional

import numpy as np

# Samples per checked segment (and per gait period): dense enough that a limit violation between
# samples is below a fraction of a percent for the smooth curves scheduled here.
CHECK_SAMPLES = 2001
# Ramp durations tried, as multiples of the configured ramp time, in order of preference: the
# configured one, then slower ones (lower velocity and acceleration), then faster ones (less overshoot
# when the ramp starts at speed).
RAMP_STRETCH = (1.0, 1.5, 2.0, 3.0, 4.0, 6.0, 8.0, 0.75, 0.5)


class InfeasibleMotionError(ValueError):
    """A requested motion violates the joint limits (or an extra check); nothing was changed."""


@dataclass(frozen=True)
class JointLimits:
    """Symmetric limits per joint: ``|phi| <= position``, ``|phi'| <= velocity``, ``|phi''| <= acceleration``."""

    position: float
    velocity: float
    acceleration: float

    def __post_init__(self):
        for field in ('position', 'velocity', 'acceleration'):
            value = getattr(self, field)
            if not (np.isfinite(value) and value > 0):
                raise ValueError(f'limit {field} must be a positive finite number, got {value!r}')

    def worst(self, t, r, rdot, rddot):
        """Return the largest ratio of a sample to its limit and the text that says where it occurs.

        Parameters
        ----------
        t : ndarray, shape (N,)
            Sample times [s].
        r, rdot, rddot : ndarray, shape (N, 2)
            Joint positions, velocities and accelerations.

        Returns
        -------
        ratio : float
            ``max |value| / limit`` over samples, joints and the three quantities (<= 1 is feasible).
        where : str
            Which quantity of which joint reaches ``ratio``, its value and the time.
        """
        best_ratio, best_where = -np.inf, ''
        for label, values, limit, unit in (('position', r, self.position, 'rad'),
                                           ('velocity', rdot, self.velocity, 'rad/s'),
                                           ('acceleration', rddot, self.acceleration, 'rad/s^2')):
            ratio = np.abs(values) / limit
            k, joint = np.unravel_index(np.argmax(ratio), ratio.shape)
            if ratio[k, joint] > best_ratio:
                best_ratio = float(ratio[k, joint])
                best_where = (f'joint {joint + 1} {label} {values[k, joint]:+.4g} {unit} at t = '
                              f'{t[k]:.3f} s exceeds the limit {limit:g} {unit}')
        return best_ratio, best_where


class Setpoint(NamedTuple):
    """One sample of the schedule: the commanded joints and where the schedule is."""

    r: np.ndarray        # (2,) rad
    rdot: np.ndarray     # (2,) rad/s
    rddot: np.ndarray    # (2,) rad/s^2
    phase: str           # ramp_in | gait | switch | ramp_out | holding
    gait_name: str       # the gait being entered, run or left ('' when holding)
    cycle: int           # completed cycles of the current gait (0 outside the gait)


class _Segment:
    """A piece of the schedule on ``[t0, t1)``; subclasses provide ``_evaluate(t)``."""

    phase = ''

    def __init__(self, t0, t1, gait_name=''):
        self.t0, self.t1, self.gait_name = float(t0), float(t1), gait_name

    def evaluate(self, t):
        return self._evaluate(np.asarray(t, dtype=float))

    def cycle(self, t):
        return 0

    def end_state(self):
        return tuple(np.asarray(x) for x in self.evaluate(self.t1))


class QuinticBlend(_Segment):
    """The quintic on ``[t0, t1]`` from ``(r0, v0, a0)`` to ``(r1, v1, a1)``, per joint.

    With zero end velocities and accelerations it is the minimum-jerk rest-to-rest motion.
    """

    def __init__(self, t0, t1, start, end, phase, gait_name=''):
        super().__init__(t0, t1, gait_name)
        self.phase = phase
        (p0, v0, a0), (p1, v1, a1) = (tuple(np.asarray(x, dtype=float) for x in s) for s in (start, end))
        T = self.t1 - self.t0
        d = p1 - p0
        self._coeffs = np.array([
            p0, v0, a0 / 2.0,
            (20.0 * d - (8.0 * v1 + 12.0 * v0) * T - (3.0 * a0 - a1) * T**2) / (2.0 * T**3),
            (-30.0 * d + (14.0 * v1 + 16.0 * v0) * T + (3.0 * a0 - 2.0 * a1) * T**2) / (2.0 * T**4),
            (12.0 * d - 6.0 * (v1 + v0) * T + (a1 - a0) * T**2) / (2.0 * T**5),
        ])                                                            # (6, 2), c_k of s^k
        self._end = (p1, v1, a1)

    def _evaluate(self, t):
        s = (np.clip(t, self.t0, self.t1) - self.t0)[..., None]
        c = self._coeffs
        r = c[0] + s * (c[1] + s * (c[2] + s * (c[3] + s * (c[4] + s * c[5]))))
        rdot = c[1] + s * (2 * c[2] + s * (3 * c[3] + s * (4 * c[4] + s * 5 * c[5])))
        rddot = 2 * c[2] + s * (6 * c[3] + s * (12 * c[4] + s * 20 * c[5]))
        return r, rdot, rddot

    def end_state(self):
        return self._end


class GaitSegment(_Segment):
    """``cycles`` periods of a gait entered at its phase 0 at ``t0`` (``cycles = 0``: until stopped)."""

    phase = 'gait'

    def __init__(self, t0, gait, cycles):
        t1 = t0 + cycles * gait.period if cycles > 0 else np.inf
        super().__init__(t0, t1, gait.name)
        self.gait = gait

    def _evaluate(self, t):
        return self.gait.evaluate(t - self.t0)

    def cycle(self, t):
        return int(max(0.0, (t - self.t0)) // self.gait.period)


class Hold(_Segment):
    """Rest at ``r`` from ``t0`` on."""

    phase = 'holding'

    def __init__(self, t0, r):
        super().__init__(t0, np.inf)
        self.r = np.asarray(r, dtype=float)

    def _evaluate(self, t):
        r = np.broadcast_to(self.r, np.shape(t) + (2,)).copy()
        return r, np.zeros_like(r), np.zeros_like(r)


class SetpointScheduler:
    """Plans and samples the commanded joint trajectory.

    Parameters
    ----------
    limits : JointLimits
        Limits every scheduled sample must respect.
    home : array_like, shape (2,)
        Where a stop ends, and where a start begins when neither a commanded nor a measured position
        is known.
    ramp_time : float
        Preferred duration of every blend [s]; other durations from ``RAMP_STRETCH`` are tried when
        the limits require.
    check : callable or None
        Extra check of joint positions ``r`` (N, 2) -> None or a reason string (e.g. the distance to
        the singular set); applied to every gait and blend like the limits.
    """

    def __init__(self, limits, home=(0.0, 0.0), ramp_time=2.0,
                 check: Optional[Callable[[np.ndarray], Optional[str]]] = None):
        if not (np.isfinite(ramp_time) and ramp_time > 0):
            raise ValueError(f'ramp_time must be a positive finite number of seconds, got {ramp_time!r}')
        self.limits = limits
        self.home = np.asarray(home, dtype=float).reshape(2)
        self.ramp_time = float(ramp_time)
        self.check = check
        self._segments = []
        reason = self._violation(np.zeros(1), self.home[None], np.zeros((1, 2)), np.zeros((1, 2)))
        if reason:
            raise ValueError(f'home {self.home.tolist()} is infeasible: {reason}')

    # --- queries ---------------------------------------------------------------------------------
    @property
    def active(self):
        """True once a motion has been commanded (the schedule then always has a setpoint)."""
        return bool(self._segments)

    def moving(self, t):
        """True while a gait is being entered or run at ``t`` (a stop is then meaningful)."""
        return bool(self._segments) and self._segment_at(t).phase in ('ramp_in', 'gait', 'switch')

    @property
    def gait_start(self):
        """Time at which the current gait's phase 0 is (or was) entered, or None."""
        for segment in self._segments:
            if isinstance(segment, GaitSegment):
                return segment.t0
        return None

    def sample(self, t):
        """Return the :class:`Setpoint` at time ``t`` or None before any motion was commanded.

        A new plan replaces the old one from its request time on; times before that give the new
        plan's start state.
        """
        if not self._segments:
            return None
        segment = self._segment_at(t)
        r, rdot, rddot = segment.evaluate(t)
        return Setpoint(r, rdot, rddot, segment.phase, segment.gait_name, segment.cycle(t))

    def _segment_at(self, t):
        for segment in self._segments:
            if t < segment.t1:
                return segment
        return self._segments[-1]

    def _state_at(self, t, measured):
        """Where a new plan starts at ``t``: the commanded state, else the measured joints, else home."""
        if self._segments:
            return self._segment_at(t).evaluate(t)
        start = self.home if measured is None else np.asarray(measured, dtype=float).reshape(2)
        return start, np.zeros(2), np.zeros(2)

    # --- plans -----------------------------------------------------------------------------------
    def start(self, t, gait, cycles=0, measured=None):
        """Blend from the current state at ``t`` into ``gait`` (phase 0), run it, then return home.

        Starting while a gait runs is a switch: the blend begins at the commanded state, so there is
        no jump. ``cycles = 0`` runs until :meth:`stop`; otherwise the schedule ramps home after
        ``cycles`` periods and holds there.

        Parameters
        ----------
        t : float
            Time of the request [s]; the new plan applies from ``t`` on.
        gait : Gait
            The gait, already retimed and scaled (``Gait.with_period``, ``Gait.with_amplitude``).
        cycles : int
            Number of periods, 0 = until stopped.
        measured : array_like, shape (2,), optional
            Measured joint positions, used when nothing has been commanded yet.

        Returns
        -------
        float
            The time at which the gait's phase 0 is entered.

        Raises
        ------
        InfeasibleMotionError
            The gait or every blend into it violates a limit; the schedule is unchanged.
        """
        if int(cycles) != cycles or cycles < 0:
            raise ValueError(f'cycles must be a non-negative integer, got {cycles!r}')
        self.check_gait(gait)
        phase = 'switch' if self.moving(t) else 'ramp_in'
        blend_in = self._feasible_blend(t, self._state_at(t, measured), gait.evaluate(0.0), phase,
                                        gait.name)
        segments = [blend_in, GaitSegment(blend_in.t1, gait, int(cycles))]
        if cycles > 0:
            segments += self._ramp_home(segments[-1].t1, segments[-1].end_state(), gait.name)
        self._segments = segments
        return blend_in.t1

    def stop(self, t):
        """Blend from the commanded state at ``t`` to rest at home, then hold.

        Never refused: when no ramp duration satisfies every limit the least violating one is used
        (the drives' own limits clamp). Returns the reason text of that compromise, else None.
        """
        if not self.moving(t):
            return None
        segment = self._segment_at(t)
        ramp = self._ramp_home(t, segment.evaluate(t), segment.gait_name, must=True)
        self._segments = ramp
        return getattr(ramp[0], 'compromise', None)

    def hold(self, t, r):
        """Replace the plan by rest at ``r`` from ``t`` on (to carry a hold over to new limits)."""
        reason = self._violation(np.zeros(1), np.reshape(r, (1, 2)), np.zeros((1, 2)), np.zeros((1, 2)))
        if reason:
            raise InfeasibleMotionError(f'cannot hold at {np.ravel(r).tolist()}: {reason}')
        self._segments = [Hold(t, r)]

    def check_gait(self, gait):
        """Raise :class:`InfeasibleMotionError` unless one period of ``gait`` respects every limit."""
        t = np.linspace(0.0, gait.period, CHECK_SAMPLES)
        reason = self._violation(t, *gait.evaluate(t))
        if reason:
            raise InfeasibleMotionError(f'gait {gait.name!r} is infeasible: {reason}')

    # --- helpers ---------------------------------------------------------------------------------
    def _ramp_home(self, t, state, gait_name, must=False):
        blend = self._feasible_blend(t, state, (self.home, np.zeros(2), np.zeros(2)), 'ramp_out',
                                     gait_name, must=must)
        return [blend, Hold(blend.t1, self.home)]

    def _feasible_blend(self, t, start, end, phase, gait_name, must=False):
        worst = None
        for stretch in RAMP_STRETCH:
            blend = QuinticBlend(t, t + stretch * self.ramp_time, start, end, phase, gait_name)
            times = np.linspace(blend.t0, blend.t1, CHECK_SAMPLES)
            r, rdot, rddot = blend.evaluate(times)
            reason = self._violation(times, r, rdot, rddot)
            if reason is None:
                return blend
            ratio = self.limits.worst(times, r, rdot, rddot)[0]
            if worst is None or ratio < worst[0]:
                worst = (ratio, blend, reason)
        if must:
            worst[1].compromise = worst[2]
            return worst[1]
        raise InfeasibleMotionError(f'no {phase} blend within the limits '
                                    f'(ramp {RAMP_STRETCH[0] * self.ramp_time:g} s .. '
                                    f'{max(RAMP_STRETCH) * self.ramp_time:g} s): {worst[2]}')

    def _violation(self, t, r, rdot, rddot):
        ratio, where = self.limits.worst(t, r, rdot, rddot)
        if ratio > 1.0:
            return where
        return self.check(r) if self.check is not None else None

