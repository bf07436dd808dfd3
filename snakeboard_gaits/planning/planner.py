"""Motion planning over gait cycles: from a start pose to a goal pose (x, y, theta in odom) by a
sequence of rest-to-rest cycles (:mod:`.cycles`).

The plan: the relative goal g = start^-1 goal (heading change wrapped to [-pi, pi)) is split into n
equal cycles along the constant body velocity that reaches it in unit time (the screw motion
log g): each cycle moves the board by exp(log(g) / n), so n cycles of the one solved gait compose
to g exactly, and the predicted path is the arc of that screw. n is the fewest cycles whose step
is within :data:`MAX_STEP` and whose cycle the solver finds within the limits (one more each time
it does not, up to ``max_cycles``).

A board that still moves at the start (closed loop: its momentum ``rho0`` measured) gets a first
cycle of its own that moves it by the same step from that momentum and ends at rest.

Consecutive cycles join at rest (phi = home, phi_dot = phi_ddot = 0): continuous in phi, phi_dot and
phi_ddot, and the plan can stop after any cycle.
"""
from dataclasses import dataclass, field
import time

import numpy as np

from ..mechanics.se2 import compose, exp, inverse, log, wrap_angle
from .cycles import CycleError, solve_cycle

MAX_STEP = (0.08, 0.5)   # [m, rad] largest translation and rotation asked of one cycle: about 80 % of
                         # what robot.yaml's limits give along x (the hardest direction, ~0.1 m at 4 s)
MAX_CYCLES = 60
AT_GOAL = 1e-9           # scaled distance to the goal below which a board at rest needs no cycle
EXTRA_TRIES = 6          # cycle counts tried beyond the first when the solver finds no feasible cycle


class PlanningError(ValueError):
    """No plan within the limits and the cycle budget; says why."""


@dataclass(frozen=True)
class PlannedCycle:
    """One cycle of a plan: the solved cycle and the predicted poses before and after it (odom)."""

    cycle: object
    start: np.ndarray
    predicted: np.ndarray


@dataclass
class Plan:
    """Cycles from ``start`` to ``goal``; ``predicted_final`` is the model's pose after the last one."""

    start: np.ndarray
    goal: np.ndarray
    cycles: list
    period: float
    planning_time: float = 0.0
    notes: list = field(default_factory=list)

    @property
    def predicted_final(self):
        return self.cycles[-1].predicted.copy() if self.cycles else self.start.copy()

    def path(self, samples_per_cycle=20):
        """(N, 3) predicted poses along the plan: each cycle's screw arc between its end poses (the
        board's own wiggle within a cycle is not drawn)."""
        points = [self.start[None]]
        for planned in self.cycles:
            twist = log(compose(inverse(planned.start), planned.predicted))
            points.append(np.array([compose(planned.start, exp(twist, s))
                                    for s in np.linspace(0.0, 1.0, samples_per_cycle + 1)[1:]]))
        return np.concatenate(points)

    def summary(self, family):
        """A dict for JSON: the goal, every cycle (gait parameters, expressions, predicted pose) and
        the predicted final pose."""
        def pose(g):
            return dict(zip(('x', 'y', 'theta'), (float(v) for v in g)))

        cycles = []
        for k, planned in enumerate(self.cycles):
            phi1, phi2 = family.expressions(planned.cycle.params)
            cycles.append({'index': k + 1, 'params': [float(v) for v in planned.cycle.params],
                           'period': self.period, 'phi1': phi1, 'phi2': phi2, 'rho0': planned.cycle.rho0,
                           'displacement': pose(planned.cycle.displacement), 'effort': planned.cycle.effort,
                           'predicted': pose(planned.predicted)})
        return {'start': pose(self.start), 'goal': pose(self.goal), 'cycles': cycles,
                'predicted_final': pose(self.predicted_final), 'period': self.period,
                'planning_time': self.planning_time, 'notes': list(self.notes)}


def relative_goal(start, goal):
    """start^-1 goal with the heading change wrapped to [-pi, pi): the shortest turn."""
    g = compose(inverse(np.asarray(start, dtype=float)), np.asarray(goal, dtype=float))
    g[2] = wrap_angle(g[2])
    return g


def cycle_count(twist, max_step=MAX_STEP):
    """The fewest cycles whose equal steps along ``twist`` are within ``max_step``."""
    return max(1, int(np.ceil(max(np.hypot(twist[0], twist[1]) / max_step[0], abs(twist[2]) / max_step[1]))))


def plan(cycle_map, start, goal, rho0=0.0, warm=None, max_cycles=MAX_CYCLES, max_step=MAX_STEP, seeds=8):
    """Plan rest-to-rest cycles from ``start`` to ``goal`` (x, y, theta in odom; m, m, rad).

    Parameters
    ----------
    cycle_map : CycleMap
        Model, family (period, home) and limits.
    start, goal : (3,)
    rho0 : float
        The board's scaled momentum at the start (0 at rest).
    warm : (n,), optional
        Gait parameters to start the solver from (the previous plan's): a re-plan.
    max_cycles : int
    max_step : (m, rad)
    seeds : int
        Generic solver starts when there is no warm start or it fails.

    Returns
    -------
    Plan
        No cycles when the board is at rest within :data:`AT_GOAL` of the goal.

    Raises
    ------
    PlanningError
        The goal is not finite, or needs more than ``max_cycles`` cycles, or no cycle count tried has
        a cycle within the limits (the solver's reasons).
    ValueError
        From the solver on non-finite input.
    """
    began = time.perf_counter()
    start, goal = (np.asarray(v, dtype=float) for v in (start, goal))
    for name, value in (('start', start), ('goal', goal)):
        if value.shape != (3,) or not np.all(np.isfinite(value)):
            raise PlanningError(f'{name} must be three finite numbers (x, y, theta), got {value.tolist()}')
    twist = log(relative_goal(start, goal))
    period = cycle_map.family.period
    if np.max(np.abs(twist / cycle_map.scale[:3])) <= AT_GOAL and rho0 == 0.0:
        return Plan(start, goal, [], period, time.perf_counter() - began)
    first = cycle_count(twist, max_step)
    if first > max_cycles:
        raise PlanningError(f'the goal needs at least {first} cycles of at most {max_step[0]} m and {max_step[1]} rad '
                            f'each, more than max_cycles = {max_cycles}')
    reasons = []
    for n in range(first, min(first + EXTRA_TRIES, max_cycles) + 1):
        step = exp(twist / n)
        try:
            at_rest = solve_cycle(cycle_map, step, warm=warm, seeds=seeds) if n > 1 or rho0 == 0.0 else None
            lead = (at_rest if rho0 == 0.0 else
                    solve_cycle(cycle_map, step, rho0=rho0, warm=warm if at_rest is None else at_rest.params,
                                seeds=seeds))
        except CycleError as error:
            reasons.append(f'{n} cycles: {error}')
            continue
        cycles, pose = [], start
        for k in range(n):
            cycle = lead if k == 0 else at_rest
            after = compose(pose, cycle.displacement)
            cycles.append(PlannedCycle(cycle=cycle, start=pose, predicted=after))
            pose = after
        return Plan(start, goal, cycles, period, time.perf_counter() - began)
    raise PlanningError('no plan within the limits: ' + ' | '.join(reasons))
