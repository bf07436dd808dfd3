"""A drive to a goal pose as recorded in a bag: the goal (`/goal_pose`), every plan the motion planner
made (`/planned_path`: the first from the start, the next ones from where each cycle ended) and the
measured and predicted poses; the outcome a lab reports (final poses and their error to the goal).
Pure: no ROS."""
from dataclasses import dataclass

import numpy as np

from ..mechanics.se2 import quaternion_to_yaw
from ..recording import read_bag
from .closed_loop import goal_error
from .experiment import Experiment


def _planar(pose):
    return [pose.position.x, pose.position.y, quaternion_to_yaw(pose.orientation)]


@dataclass
class GoalRun:
    """``goal`` (3,); ``plans`` a list of (N, 3) planned paths in the order planned; ``experiment`` the
    bag's :class:`~.experiment.Experiment` (measured and predicted poses, joints)."""

    goal: np.ndarray
    plans: list
    experiment: Experiment

    @staticmethod
    def _final(series):
        return None if series is None or not len(series.t) else series.pose[-1]

    @property
    def measured_final(self):
        return self._final(self.experiment.measured)

    @property
    def predicted_final(self):
        return self._final(self.experiment.predicted_online)

    def outcome(self):
        """A dict for the summary: goal, final measured and predicted poses ({x, y, theta} or None), the
        error of the measured (else the predicted) final pose to the goal, the number of plans."""
        def pose(p):
            return None if p is None else dict(zip(('x', 'y', 'theta'), map(float, p)))
        final = self.measured_final if self.measured_final is not None else self.predicted_final
        error = None if final is None else dict(zip(('position', 'heading'), goal_error(final, self.goal)))
        return {'goal': pose(self.goal), 'measured_final': pose(self.measured_final),
                'predicted_final': pose(self.predicted_final), 'error': error, 'plans': len(self.plans)}


def load_goal_run(bag, experiment):
    """The :class:`GoalRun` of ``bag`` (its last goal and the plans made for it), ``experiment`` being the
    bag's (:func:`~.experiment.load_experiment`). ValueError if the bag holds no goal."""
    topics = read_bag(bag, ['/goal_pose', '/planned_path'])
    goals = topics.get('/goal_pose', [])
    if not goals:
        raise ValueError(f'{bag}: no /goal_pose message: not a drive to a goal')
    last = goals[-1]
    plans = [np.array([_planar(p.pose) for p in entry.msg.poses]).reshape(-1, 3)
             for entry in topics.get('/planned_path', []) if entry.timestamp >= last.timestamp]
    return GoalRun(goal=np.array(_planar(last.msg.pose)), plans=[p for p in plans if len(p)], experiment=experiment)
