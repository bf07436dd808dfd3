"""The experiment description stored beside each bag: what ran, on which robot, with which software."""
import platform
import sys
from datetime import datetime, timezone
from importlib.metadata import PackageNotFoundError, version

import snakeboard_gaits
from snakeboard_gaits.config import parameter_block


def load_robot_config(path):
    """Return the ``/**: ros__parameters`` mapping of a robot.yaml file.

    Parameters
    ----------
    path : str or Path
        A ROS 2 parameter file in the form of ``config/robot.yaml``.

    Returns
    -------
    dict
    """
    return dict(parameter_block(path))


def _version_of(distribution):
    try:
        return version(distribution)
    except PackageNotFoundError:
        return None


def experiment_metadata(gait=None, robot=None, **extra):
    """Describe an experiment for ``experiment.yaml``.

    Parameters
    ----------
    gait : dict, optional
        The commanded gait (name, cycles, period, ...).
    robot : dict, optional
        The robot configuration (the parameters of ``config/robot.yaml``).
    **extra
        Further YAML-serializable entries (e.g. ``twin``, ``bus``, ``command``).

    Returns
    -------
    dict
    """
    return {
        'created': datetime.now(timezone.utc).isoformat(timespec='seconds'),
        'software': {
            'snakeboard_gaits': snakeboard_gaits.__version__,
            'python': platform.python_version(),
            'rclpy': _version_of('ros-jazzy-rclpy'),
            'rosbags': _version_of('rosbags'),
        },
        'command': sys.argv,
        'gait': gait or {},
        'robot': robot or {},
        **extra,
    }
