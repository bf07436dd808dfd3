"""Driving the digital twin to a goal, cycle by cycle: open loop (the plan made at the start, run to
its end) or closed loop (after every cycle: re-identify the model from everything measured so far,
re-plan from the measured pose and momentum).

Why identification and not only re-planning: with robot.yaml's default mismatch (the twin's centre
link has mass m0 = 1 kg, the model's none) one cycle's displacement differs from the model's by up
to half of it, and small turns even go the other way (a requested +0.05 rad gives -0.015 rad), so
re-planning from the measured pose alone would walk away from the goal. The first cycle's motion-
capture frames fix j, m0 and j0 (:func:`~.identify.identify`), and the next plans use them.

:class:`GoalPursuit` is the decision logic, fed with what was measured (the motion_planner node
feeds it from topics); :func:`drive_to_goal` runs it on a twin in process. Between cycles the joints
hold at home for ``settle`` seconds, over which the frames give the end pose and the body velocity (a
line fit, :func:`settled_state`), and from the velocity the momentum the next cycle starts with. In
:func:`drive_to_goal` the joints follow the planned gait exactly (the bridge's tracking is the
in-process chain's business, :mod:`.twin_chain`). Pure: no ROS.
"""
from dataclasses import dataclass, field

import numpy as np

from ..mechanics import make_model
from ..mechanics.se2 import global_to_body, wrap_angle
from ..planning.cycles import CycleMap
from ..planning.planner import PlanningError, plan
from .experiment import Experiment, JointSeries, PoseSeries
from .identify import identify

JOINT_RATE = 100.0        # [Hz] joint samples fed to the twin (the bridge's feedback rate)
SETTLE = 0.5              # [s] joints held at home after a cycle while the frames give pose and velocity
TOLERANCE = (0.01, 0.05)  # [m, rad] the goal is reached within these
# [m/s] slower than this the board counts as still: the line fit's velocity noise is ~0.5 mm/s at
# robot.yaml's mocap noise and 0.5 s of 120 Hz frames, and 2 mm/s coasts 8 mm in a 4 s cycle, which
# the next re-plan sees in the pose
STILL_SPEED = 2e-3
IDENTIFIED = ('j', 'm0', 'j0')   # what the closed loop re-fits (the mass scale m stays: it is not observable)


@dataclass
class CycleRecord:
    """One executed cycle: the plan's prediction for it, and what the frames showed after it."""

    index: int
    params: np.ndarray
    predicted: np.ndarray
    measured: np.ndarray
    true: np.ndarray
    speed: float
    model: dict
    planning_time: float


@dataclass
class Run:
    """Outcome of :func:`drive_to_goal`."""

    goal: np.ndarray
    closed_loop: bool
    cycles: list = field(default_factory=list)
    reached: bool = False
    reason: str = ''

    @property
    def measured_final(self):
        return self.cycles[-1].measured if self.cycles else None

    @property
    def true_final(self):
        return self.cycles[-1].true if self.cycles else None

    def error(self, pose=None):
        """(distance [m], |heading error| [rad]) of ``pose`` (default: the final measured) to the goal."""
        pose = self.measured_final if pose is None else pose
        return goal_error(pose, self.goal)


def goal_error(pose, goal):
    """(distance [m], |heading error| wrapped [rad]) from ``pose`` to ``goal``."""
    pose, goal = np.asarray(pose, dtype=float), np.asarray(goal, dtype=float)
    return float(np.hypot(*(pose[:2] - goal[:2]))), float(abs(wrap_angle(pose[2] - goal[2])))


def settled_state(t, poses, t_end, window=SETTLE):
    """Pose at ``t_end`` and global velocity from a line fit to the frames (t, poses) of the last
    ``window`` seconds before it (heading unwrapped); None with fewer than three frames there."""
    t, poses = np.asarray(t, dtype=float), np.asarray(poses, dtype=float)
    inside = (t >= t_end - window) & (t <= t_end)
    if np.count_nonzero(inside) < 3:
        return None
    local = t[inside] - t_end
    values = poses[inside].copy()
    values[:, 2] = np.unwrap(values[:, 2])
    coefficients = np.linalg.lstsq(np.column_stack([np.ones_like(local), local]), values, rcond=None)[0]
    return coefficients[0], coefficients[1]


def experiment_from_samples(joints, frames):
    """The :class:`Experiment` :meth:`GoalPursuit.cycle_done` identifies from, out of samples as a node
    buffers them: ``joints`` rows (t, phi1, phi2, phi1_dot, phi2_dot), ``frames`` rows (t, x, y, theta),
    in arrival order. Each is put in time order with repeated stamps dropped (messages may arrive out
    of order) and the headings unwrapped (a frame's yaw comes wrapped to [-pi, pi])."""
    def ordered(rows, width):
        rows = np.asarray(rows, dtype=float).reshape(-1, width)
        rows = rows[np.argsort(rows[:, 0], kind='stable')]
        return rows[np.concatenate([[True], np.diff(rows[:, 0]) > 0])] if len(rows) else rows

    joints, frames = ordered(joints, 5), ordered(frames, 4)
    poses = np.column_stack([frames[:, 1:3], np.unwrap(frames[:, 3])])
    return Experiment(joints=JointSeries(joints[:, 0], joints[:, 1:3], joints[:, 3:5]),
                      measured=PoseSeries(frames[:, 0], poses))


def momentum(model, home, pose, velocity):
    """The scaled momentum that makes the model at rest at ``home`` move with the global ``velocity``:
    xi = G rho there, so rho is the least-squares solution of that (one unknown)."""
    G = model.evaluate_fast(np.asarray(home, dtype=float)[None]).G[0]
    xi = global_to_body(pose[2], velocity)
    return float(G @ xi / (G @ G))


class GoalPursuit:
    """Cycle-by-cycle decisions towards one goal.

    Call :meth:`next_cycle` with the settled pose and velocity: it returns the cycle to run (a
    :class:`~snakeboard_gaits.planning.planner.PlannedCycle`), or None when done (``reached`` and
    ``reason`` say why). After running it call :meth:`cycle_done` with the settled state and, in closed
    loop, everything measured since the start (joints and frames, from rest) for the identification.

    Parameters
    ----------
    params : dict
        The model's parameters to begin with (robot.yaml's).
    limits : Limits
    family : RestToRestFamily
    goal : (3,) x, y, theta (odom).
    closed_loop : bool
        False: plan once, run every cycle of that plan.
    tolerance : (m, rad)
    max_cycles : int
    identify_model : bool
        Closed loop: fit j, m0 and j0 after every cycle (VIS only).
    system : 'vis' or 'os'
    """

    def __init__(self, params, limits, family, goal, closed_loop=True, tolerance=TOLERANCE, max_cycles=40,
                 identify_model=True, system='vis'):
        self.goal = np.asarray(goal, dtype=float)
        if self.goal.shape != (3,) or not np.all(np.isfinite(self.goal)):
            raise ValueError(f'the goal must be three finite numbers (x, y, theta), got {self.goal.tolist()}')
        self.params, self.limits, self.family, self.system = dict(params), limits, family, system
        self.closed_loop, self.tolerance, self.max_cycles = closed_loop, tolerance, max_cycles
        self.identify_model = identify_model and closed_loop and system == 'vis'
        self.cycle_map = CycleMap(make_model(system, **self.params), family, limits)
        self.run = Run(goal=self.goal, closed_loop=closed_loop)
        self.plan = None
        self._queued, self._current, self._warm, self._planning_time = [], None, None, 0.0

    @property
    def done(self):
        return bool(self.run.reason)

    def next_cycle(self, pose, velocity):
        """The next cycle to run from the settled ``pose`` and global ``velocity``, or None when done."""
        if self.done:
            return None
        run = self.run
        if len(run.cycles) >= self.max_cycles:
            return self._finish(f'stopped after max_cycles = {self.max_cycles}')
        if self.closed_loop:
            distance, heading = goal_error(pose, self.goal)
            if distance <= self.tolerance[0] and heading <= self.tolerance[1]:
                return self._finish(f'within {self.tolerance[0]} m and {self.tolerance[1]} rad', reached=True)
            moving = np.hypot(*np.asarray(velocity)[:2]) > STILL_SPEED
            rho0 = momentum(self.cycle_map.model, self.family.home, pose, velocity) if moving else 0.0
            if not self._replan(pose, rho0):
                return None
            self._queued = self.plan.cycles[:1]
        elif self.plan is None:
            if not self._replan(pose, 0.0):
                return None
            self._queued = list(self.plan.cycles)
        if not self._queued:
            reached = all(e <= t for e, t in zip(goal_error(pose, self.goal), self.tolerance))
            return self._finish('plan complete' if not self.closed_loop else 'at the goal', reached=reached)
        self._current = self._queued.pop(0)
        return self._current

    def _replan(self, pose, rho0):
        try:
            self.plan = plan(self.cycle_map, pose, self.goal, rho0=rho0, warm=self._warm)
            self._planning_time = self.plan.planning_time
            if self.plan.cycles:        # the next plan's cycles from rest start from this one's
                self._warm = self.plan.cycles[-1].cycle.params
        except PlanningError as error:
            self._finish(f'planning failed: {error}')
            return False
        return True

    def _finish(self, reason, reached=False):
        self.run.reason, self.run.reached = reason, reached
        return None

    def cycle_done(self, pose, velocity, experiment=None, true_pose=None):
        """Record the cycle just run; in closed loop re-identify from ``experiment`` (everything since the
        start, from rest). Returns the :class:`CycleRecord`."""
        step, self._current = self._current, None
        record = CycleRecord(index=len(self.run.cycles) + 1, params=step.cycle.params, predicted=step.predicted,
                             measured=np.asarray(pose, dtype=float).copy(),
                             true=None if true_pose is None else np.asarray(true_pose, dtype=float),
                             speed=float(np.hypot(*np.asarray(velocity)[:2])),
                             model={k: self.params[k] for k in IDENTIFIED if k in self.params},
                             planning_time=self._planning_time)
        self._planning_time = 0.0
        self.run.cycles.append(record)
        if self.identify_model and experiment is not None:
            fitted = identify([experiment], self.params)
            self.params.update({k: fitted.values[k] for k in IDENTIFIED})
            self.cycle_map = CycleMap(make_model(self.system, **self.params), self.family, self.limits)
        return record


class _Recorder:
    """The twin fed sample by sample, and everything it was fed and showed."""

    def __init__(self, twin, home):
        self.twin, self.home = twin, np.asarray(home, dtype=float)
        self.t = 0.0
        self.joints, self.frames = [], []
        self._feed(0.0, self.home, np.zeros(2))

    def _feed(self, t, r, rdot):
        self.twin.add_joint_sample(t, r, rdot)
        self.joints.append((t, *r, *rdot))
        self.frames += [(f.stamp, *f.pose) for f in self.twin.pop_frames()]

    def run(self, gait, duration):
        """The joints along ``gait`` for ``duration`` (from its phase 0), at JOINT_RATE."""
        steps = max(1, int(round(duration * JOINT_RATE)))
        for k in range(1, steps + 1):
            tau = duration * k / steps
            r, rdot, _ = gait.evaluate(np.array([tau]))
            self._feed(self.t + tau, r[0], rdot[0])
        self.t += duration

    def hold(self, duration):
        """The joints still at home for ``duration``, then the settled state (see :func:`settled_state`)."""
        steps = max(1, int(round(duration * JOINT_RATE)))
        for k in range(1, steps + 1):
            self._feed(self.t + duration * k / steps, self.home, np.zeros(2))
        self.t += duration
        frames = np.array(self.frames)
        return settled_state(frames[:, 0], frames[:, 1:], self.t, duration)

    def experiment(self):
        joints = np.array(self.joints)
        frames = np.array(self.frames)
        return Experiment(joints=JointSeries(joints[:, 0], joints[:, 1:3], joints[:, 3:5]),
                          measured=PoseSeries(frames[:, 0], frames[:, 1:]))


def drive_to_goal(params, limits, family, twin, goal, closed_loop=True, settle=SETTLE, **options):
    """Drive ``twin`` (a fresh :class:`~snakeboard_gaits.plant.twin.Twin`, no joint sample fed yet) to
    ``goal`` with a :class:`GoalPursuit` (``options``: its tolerance, max_cycles, identify_model,
    system); each cycle is followed by ``settle`` seconds at home. Returns the pursuit's :class:`Run`."""
    pursuit = GoalPursuit(params, limits, family, goal, closed_loop=closed_loop, **options)
    recorder = _Recorder(twin, family.home)
    state = recorder.hold(settle)
    while (step := pursuit.next_cycle(*state)) is not None:
        recorder.run(step.cycle.gait, family.period)
        state = recorder.hold(settle)
        pursuit.cycle_done(*state, experiment=recorder.experiment() if pursuit.identify_model else None,
                           true_pose=twin.pose)
    return pursuit.run
