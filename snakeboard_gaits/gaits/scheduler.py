"""The gait generator's setpoint schedule: ramps, gaits, switches and stops without a jump.

A schedule is a sequence of segments on one time axis (seconds, any origin). Every change of plan
(start, gait switch, stop, end of the requested cycles) is joined by a quintic blend that matches
position, velocity and acceleration at both ends, so the commanded joints never step in position,
velocity or acceleration. Every segment is checked against the joint limits before it is accepted
(proven between samples: the blends and holds enclose themselves exactly); a plan that cannot be made
feasible is refused and the current plan is kept. :meth:`SetpointScheduler.emit` checks each sample
once more before it goes out. Pure: no ROS.
"""
import copy
from typing import NamedTuple

import numpy as np
from numpy.polynomial import polynomial as npoly

from snakeboard_gaits.gaits.base import Gait
from snakeboard_gaits.gaits.feasibility import ROUNDING, margin_slope, margin_within, violations

# Samples per checked blend: dense enough that a limit violation between samples is below a fraction
# of a percent for the smooth quintics scheduled here.
CHECK_SAMPLES = 2001
# Ramp durations tried, as multiples of the configured ramp time, in order of preference: the
# configured one, then slower ones (lower velocity and acceleration), then faster ones (less overshoot
# when the ramp starts at speed).
RAMP_STRETCH = (1.0, 1.5, 2.0, 3.0, 4.0, 6.0, 8.0, 0.75, 0.5)
# The schedule's time axis [s] ends here: a double still resolves 15 ns at 1e8 s (three years), so
# no plan, cycle count or blend may reach beyond it.
HORIZON = 1e8
# Allowed excess of a step between two emitted setpoints over what the limits allow [rad, rad/s]:
# rounding at the joins of segments and a gait's periodicity tolerance, nothing physical.
STEP_TOLERANCE = 1e-6
QUANTITIES = (('position', 'rad'), ('velocity', 'rad/s'), ('acceleration', 'rad/s^2'))


class InfeasibleMotionError(ValueError):
    """A requested motion violates the limits (joints or singular margin); nothing was changed."""


def excess(found):
    """How far beyond its limits a motion goes: the largest value/limit ratio (<= 1 when feasible)."""
    ratios = [1.0]
    for v in found:
        if v.limit == 'singular_margin':
            ratios.append(v.bound / max(v.value, 1e-12))
        else:
            ratios.append(abs(v.value) / v.bound if np.isfinite(v.value) else np.inf)
    return max(ratios)


class _SegmentGait(Gait):
    """A schedule segment seen as a gait of one 'period' (its duration), for the feasibility check."""

    def __init__(self, segment, duration):
        self.segment, self.period, self.name = segment, duration, segment.phase

    def evaluate(self, t):
        return self.segment.evaluate(self.segment.t0 + np.asarray(t, dtype=float))

    def enclose(self, lo, hi):
        return self.segment.enclose(self.segment.t0 + np.asarray(lo, dtype=float),
                                    self.segment.t0 + np.asarray(hi, dtype=float))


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

    def enclose(self, lo, hi):
        """Bounds over each ``[lo_i, hi_i]`` as :meth:`Gait.enclose`; None for segments without."""
        return None

    def shifted(self, dt):
        """The same motion ``dt`` later (every segment evaluates relative to its ``t0``)."""
        later = copy.copy(self)
        later.t0, later.t1 = self.t0 + dt, self.t1 + dt
        return later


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

    def enclose(self, lo, hi):
        """The ranges of the quintic and its two derivatives over each interval, from the values at
        its ends and at the polynomial's critical points inside it (exact up to rounding)."""
        s_lo, s_hi = (np.clip(np.asarray(x, dtype=float), self.t0, self.t1) - self.t0 for x in (lo, hi))
        span = self.t1 - self.t0
        polys = [self._coeffs]
        for _ in range(4):
            polys.append(npoly.polyder(polys[-1], axis=0))
        result = []
        for order in range(3):
            lower, upper = np.empty(s_lo.shape + (2,)), np.empty(s_lo.shape + (2,))
            for joint in range(2):
                p, dp, ddp = (c[:, joint] for c in polys[order:order + 3])
                ends = np.stack([npoly.polyval(s_lo, p), npoly.polyval(s_hi, p)])
                lower[:, joint], upper[:, joint] = ends.min(axis=0), ends.max(axis=0)
                # any real part of a root is a point of the polynomial: extra points cost no soundness
                for c in np.real(npoly.polyroots(npoly.polytrim(dp))) if np.any(dp) else ():
                    inside = (s_lo <= c) & (c <= s_hi)
                    value = npoly.polyval(c, p)
                    lower[inside, joint] = np.minimum(lower[inside, joint], value)
                    upper[inside, joint] = np.maximum(upper[inside, joint], value)
                # Horner's rounding, and a root found 1e-8 span off (double roots) missing the peak
                slack = 1e-13 * npoly.polyval(span, np.abs(p)) + 1e-16 * span**2 * npoly.polyval(span, np.abs(ddp))
                lower[:, joint] -= slack
                upper[:, joint] += slack
            result.append((lower, upper))
        return result


class GaitSegment(_Segment):
    """``cycles`` periods of a gait entered at its phase 0 at ``t0`` (``cycles = 0``: until stopped)."""

    phase = 'gait'

    def __init__(self, t0, gait, cycles):
        t1 = t0 + cycles * gait.period if cycles > 0 else np.inf
        super().__init__(t0, t1, gait.name)
        self.gait = gait

    def _evaluate(self, t):
        # Exactly periodic: one period is what the feasibility check proved.
        return self.gait.evaluate(np.mod(t - self.t0, self.gait.period))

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

    def enclose(self, lo, hi):
        r, zero, _ = self._evaluate(np.asarray(lo, dtype=float))
        return [(r, r), (zero, zero), (zero, zero)]


class SetpointScheduler:
    """Plans and samples the commanded joint trajectory.

    Parameters
    ----------
    limits : snakeboard_gaits.gaits.feasibility.Limits
        Joint position, velocity, acceleration limits and the singular margin every scheduled sample
        must respect.
    home : array_like, shape (2,)
        Where a stop ends, and where a start begins when neither a commanded nor a measured position
        is known.
    ramp_time : float
        Preferred duration of every blend [s]; other durations from ``RAMP_STRETCH`` are tried when
        the limits require.
    model : optional
        A mechanics model whose ``margin`` is checked against ``limits.singular_margin``.
    """

    def __init__(self, limits, home=(0.0, 0.0), ramp_time=2.0, model=None):
        if not (0 < ramp_time <= HORIZON / max(RAMP_STRETCH)):
            raise ValueError(f'ramp_time must be a positive number of seconds up to '
                             f'{HORIZON / max(RAMP_STRETCH):g}, got {ramp_time!r}')
        self.limits = limits
        self.home = np.asarray(home, dtype=float).reshape(2)
        self.ramp_time = float(ramp_time)
        self.model = model
        self._segments = []
        self._emitted = None          # (t, r, rdot) of the last setpoint emit() let out
        self._margin_at = None        # (r, margin) where the gate last evaluated the model's margin
        self._margin_slope = None if model is None else margin_slope(model, limits.position)
        found = self._violations(Hold(0.0, self.home), 1.0)
        if found:
            raise ValueError(f'home {self.home.tolist()} is infeasible: {"; ".join(map(str, found))}')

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

    def emit(self, t):
        """The setpoint to publish at ``t``, checked once more: the last gate before the drives.

        :meth:`sample` goes out only if every value is finite and within the limits (and the
        singular margin), and if it is reachable from the previous emitted setpoint within them
        (``|dr| <= v_max dt``, ``|drdot| <= a_max dt``). Otherwise the plan is replaced by a hold at
        the previous emitted position (dropped when there is none) and the reason is returned.

        Returns
        -------
        setpoint : Setpoint or None
            What to publish; None before any motion was commanded or when the plan was dropped.
        reason : str or None
            Why the plan was replaced, else None.
        """
        setpoint = self.sample(t)
        if setpoint is None:
            return None, None
        reason = self._gate(t, setpoint)
        if reason is not None:
            if self._emitted is None:
                self.release()
                return None, reason
            self._segments = [Hold(t, self._emitted[1])]
            setpoint = self.sample(t)
        self._emitted = (t, setpoint.r.tolist(), setpoint.rdot.tolist())
        return setpoint, reason

    def release(self):
        """Drop the plan: nothing is commanded, and the next start begins at the measured joints."""
        self._segments = []
        self._emitted = None

    def _margin_kept(self, r):
        """Whether the margin at ``r`` is known to be kept from the last one evaluated, by its slope
        (the model costs ~0.1 ms a point; a gait far from the singular set needs it every few ticks)."""
        if self._margin_at is None:
            return False
        r_at, margin = self._margin_at
        distance = max(abs(r[0] - r_at[0]), abs(r[1] - r_at[1]))
        return margin - self._margin_slope * distance >= self.limits.singular_margin * (1.0 - ROUNDING)

    def _gate(self, t, setpoint):
        """The reason ``setpoint`` at ``t`` must not go out, or None. Plain floats: this runs at the
        setpoint rate, and numpy costs microseconds per call on two numbers."""
        limits = self.limits
        values = [setpoint.r.tolist(), setpoint.rdot.tolist(), setpoint.rddot.tolist()]
        bounds = (limits.position, limits.velocity, limits.acceleration)
        for (name, unit), row, bound in zip(QUANTITIES, values, bounds):
            for joint, value in enumerate(row):
                if not abs(value) <= bound * (1.0 + ROUNDING):             # NaN is refused too
                    return (f'{name} {value:+.4g} {unit} of phi{joint + 1} at t = {t:.4f} s is beyond '
                            f'the limit {bound:g} {unit}')
        if self.model is not None and not self._margin_kept(values[0]):
            margin = float(self.model.margin(setpoint.r))
            self._margin_at = (values[0], margin)
            if not margin_within(margin, limits.singular_margin):
                return (f'singular margin {margin:.4g} at (phi1, phi2) = ({values[0][0]:+.4f}, '
                        f'{values[0][1]:+.4f}), t = {t:.4f} s, is below {limits.singular_margin:g}')
        if self._emitted is None or t < self._emitted[0]:
            return None                 # nothing to compare with (or the clock went back)
        dt = t - self._emitted[0]
        for (name, unit), now, before, rate in zip(QUANTITIES, values, self._emitted[1:], bounds[1:]):
            allowed = rate * dt * (1.0 + ROUNDING) + STEP_TOLERANCE      # v_max dt, a_max dt
            for joint in range(2):
                step = abs(now[joint] - before[joint])
                if step > allowed:
                    return (f'{name} of phi{joint + 1} steps by {step:.4g} {unit} in {dt * 1e3:.4g} ms at '
                            f't = {t:.4f} s, more than the limits allow ({allowed:.4g} {unit})')
        return None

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
    def start(self, t, gait, cycles=0, measured=None, ready=None):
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
        ready : callable, optional
            The clock, read once the plan is made and checked: a start from rest begins then, not at
            ``t`` (the checks take a second on a busy machine; a plan begun in the past would enter
            its ramp part-way, with a jump). A switch keeps ``t``: its start state moves meanwhile.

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
        self.check_gait(gait, cycles)
        phase = 'switch' if self.moving(t) else 'ramp_in'
        blend_in = self._feasible_blend(t, self._state_at(t, measured), gait.evaluate(0.0), phase,
                                        gait.name)
        segments = [blend_in, GaitSegment(blend_in.t1, gait, int(cycles))]
        if cycles > 0:
            segments += self._ramp_home(segments[-1].t1, segments[-1].end_state(), gait.name)
        # From rest the state stays that of t until the new plan takes over: it may begin later.
        late = max(0.0, ready() - t) if ready is not None and phase == 'ramp_in' else 0.0
        self._segments = [segment.shifted(late) for segment in segments]
        return blend_in.t1 + late

    @property
    def begins(self):
        """When the current plan begins (its first segment's start), None without a plan."""
        return self._segments[0].t0 if self._segments else None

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
        hold = Hold(t, r)
        found = self._violations(hold, 1.0)
        if found:
            raise InfeasibleMotionError(f'cannot hold at {np.ravel(r).tolist()}: {"; ".join(map(str, found))}')
        self._segments = [hold]

    def check_gait(self, gait, cycles=0):
        """Raise :class:`InfeasibleMotionError` unless one period of ``gait`` respects every limit and
        ``cycles`` of them (0: one, the plan runs until stopped) end within the schedule's horizon."""
        if not max(int(cycles), 1) * gait.period <= HORIZON:
            raise InfeasibleMotionError(f'cycles x period = {int(cycles)} x {gait.period:g} s ends beyond the '
                                        f'schedule\'s horizon of {HORIZON:g} s')
        found = violations(gait, self.limits, model=self.model)
        if found:
            raise InfeasibleMotionError(f'gait {gait.name!r} is infeasible: {"; ".join(map(str, found))}')

    # --- helpers ---------------------------------------------------------------------------------
    def _ramp_home(self, t, state, gait_name, must=False):
        blend = self._feasible_blend(t, state, (self.home, np.zeros(2), np.zeros(2)), 'ramp_out',
                                     gait_name, must=must)
        return [blend, Hold(blend.t1, self.home)]

    def _feasible_blend(self, t, start, end, phase, gait_name, must=False):
        worst = None
        for stretch in RAMP_STRETCH:
            blend = QuinticBlend(t, t + stretch * self.ramp_time, start, end, phase, gait_name)
            found = self._violations(blend, blend.t1 - blend.t0)
            if not found:
                return blend
            if worst is None or excess(found) < worst[0]:
                worst = (excess(found), blend, '; '.join(map(str, found)))
        if must:
            worst[1].compromise = worst[2]
            return worst[1]
        raise InfeasibleMotionError(f'no {phase} blend within the limits (ramp {min(RAMP_STRETCH) * self.ramp_time:g} '
                                    f's .. {max(RAMP_STRETCH) * self.ramp_time:g} s; times from the blend '
                                    f'start): {worst[2]}')

    def _violations(self, segment, duration):
        return violations(_SegmentGait(segment, duration), self.limits, model=self.model, samples=CHECK_SAMPLES)
