"""A plan over gait cycles drawn to scale: the planned path (the model's pose through every cycle),
the board at each cycle's end, the goal, and for an executed run the measured and predicted poses after
each cycle (:class:`~snakeboard_gaits.analysis.closed_loop.Run`); and a recorded drive to a goal
(:class:`~snakeboard_gaits.analysis.goal_run.GoalRun`): its plans, the measured and predicted paths."""
import numpy as np

from ..mechanics import simulate
from .board import GOAL_COLOUR, MEASURED_COLOUR, PREDICTED_COLOUR, board_outline, wheel_bars

SAMPLES_PER_CYCLE = 200


def planned_poses(model, plan):
    """(N, 3) the model's poses along every cycle of ``plan`` (the wiggle within cycles included)."""
    out = [plan.start[None]]
    for planned in plan.cycles:
        cycle = planned.cycle
        res = simulate(model, cycle.gait, rho0=cycle.rho0, pose0=planned.start, singular_margin=None)
        out.append(res.at(np.linspace(0.0, cycle.gait.period, SAMPLES_PER_CYCLE + 1)[1:])['pose'])
    return np.concatenate(out)


def _board(ax, pose, R, H, colour, alpha):
    home = (0.0, 0.0)
    outline = board_outline(pose, home, R, H)
    ax.plot(outline[:, 0], outline[:, 1], '-', color=colour, alpha=alpha, lw=1.5)
    for bar in wheel_bars(pose, home, R, H):
        ax.plot(bar[:, 0], bar[:, 1], '-', color='k', alpha=alpha, lw=2)


def draw_plan(path, model, plan, run=None, title=None):
    """Write the drawing of ``plan`` (and of ``run``, if given) to the image file ``path``."""
    R, H = model.params['R'], model.params['H']
    fig, ax = _figure()
    poses = planned_poses(model, plan)
    ax.plot(poses[:, 0], poses[:, 1], '-', color=PREDICTED_COLOUR, lw=1, label='planned (model)')
    for planned in plan.cycles:
        _board(ax, planned.predicted, R, H, PREDICTED_COLOUR, 0.35)
    _board(ax, plan.start, R, H, 'grey', 0.8)
    _goal(ax, plan.goal, R, H)
    if run is not None and run.cycles:
        measured = np.array([plan.start] + [c.measured for c in run.cycles])
        predicted = np.array([c.predicted for c in run.cycles])
        ax.plot(measured[:, 0], measured[:, 1], 'o-', color=MEASURED_COLOUR, ms=4, label='measured after each cycle')
        ax.plot(predicted[:, 0], predicted[:, 1], 'x', color=PREDICTED_COLOUR, label='predicted after each cycle')
        _board(ax, run.cycles[-1].measured, R, H, MEASURED_COLOUR, 0.9)
    _save(fig, ax, path, title or f'{len(plan.cycles)} cycles of {plan.period:g} s')


def draw_goal_run(path, goal_run, R, H, title):
    """Write the drawing of a recorded drive to a goal to the image file ``path``: the first plan (solid)
    and the re-plans (faint), each starting with the board where its plan began, the measured and the
    predicted paths, the final measured board and the goal; ``R``, ``H`` the board's dimensions."""
    fig, ax = _figure()
    for k, planned in enumerate(goal_run.plans):
        ax.plot(planned[:, 0], planned[:, 1], '-', color=GOAL_COLOUR, lw=1.2 if k == 0 else 0.6,
                alpha=1.0 if k == 0 else 0.4, label='first plan' if k == 0 else ('re-plans' if k == 1 else None))
        _board(ax, planned[0], R, H, 'grey', 0.5)
    for series, colour, label in ((goal_run.experiment.predicted_online, PREDICTED_COLOUR, 'predicted (estimator)'),
                                  (goal_run.experiment.measured, MEASURED_COLOUR, 'measured (motion capture)')):
        if series is not None and len(series.t):
            ax.plot(series.pose[:, 0], series.pose[:, 1], '-', color=colour, lw=1, label=label)
            _board(ax, series.pose[-1], R, H, colour, 0.9)
    _goal(ax, goal_run.goal, R, H)
    _save(fig, ax, path, title)


def _figure():
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    return plt.subplots(figsize=(7, 7))


def _goal(ax, goal, R, H):
    _board(ax, goal, R, H, GOAL_COLOUR, 0.9)
    ax.quiver(*goal[:2], np.cos(goal[2]), np.sin(goal[2]), color=GOAL_COLOUR, label='goal',
              angles='xy', scale_units='xy', scale=1.0 / R)     # an arrow R long


def _save(fig, ax, path, title):
    import matplotlib.pyplot as plt
    ax.set_aspect('equal')
    ax.set_xlabel('x [m] (odom)')
    ax.set_ylabel('y [m] (odom)')
    ax.set_title(title)
    ax.legend(loc='best', fontsize=8)
    ax.grid(alpha=0.3)
    fig.savefig(path, dpi=90)
    plt.close(fig)
