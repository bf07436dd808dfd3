"""Experiment bags written directly from arrays (no ROS): for tests, and to analyse simulations offline.

The messages are the ones the nodes publish (JointState, PoseStamped), serialized by rosbags' CDR
serializer and written with :class:`~snakeboard_gaits.recording.BagWriter`.
"""
import numpy as np
from rosbags.typesys import Stores, get_typestore

from snakeboard_gaits.recording import BagWriter, write_experiment_metadata

_STORE = get_typestore(Stores.ROS2_JAZZY)
_T = _STORE.types


def _header(t_ns, frame_id):
    stamp = _T['builtin_interfaces/msg/Time'](sec=int(t_ns // 10**9), nanosec=int(t_ns % 10**9))
    return _T['std_msgs/msg/Header'](stamp=stamp, frame_id=frame_id)


def joint_state_cdr(t_ns, names, position, velocity=()):
    """Serialized sensor_msgs/JointState."""
    msg = _T['sensor_msgs/msg/JointState'](
        header=_header(t_ns, ''), name=list(names), position=np.asarray(position, dtype=float),
        velocity=np.asarray(velocity, dtype=float), effort=np.zeros(0))
    return bytes(_STORE.serialize_cdr(msg, 'sensor_msgs/msg/JointState'))


def pose_stamped_cdr(t_ns, pose, frame_id='odom'):
    """Serialized geometry_msgs/PoseStamped of a planar pose (x, y, theta)."""
    position = _T['geometry_msgs/msg/Point'](x=float(pose[0]), y=float(pose[1]), z=0.0)
    orientation = _T['geometry_msgs/msg/Quaternion'](x=0.0, y=0.0, z=float(np.sin(pose[2] / 2)),
                                                     w=float(np.cos(pose[2] / 2)))
    msg = _T['geometry_msgs/msg/PoseStamped'](
        header=_header(t_ns, frame_id), pose=_T['geometry_msgs/msg/Pose'](position=position,
                                                                          orientation=orientation))
    return bytes(_STORE.serialize_cdr(msg, 'geometry_msgs/msg/PoseStamped'))


def write_experiment_bag(path, joints, measured=None, setpoints=None, metadata=None,
                         joint_names=('front_joint', 'rear_joint'), t0_ns=10**18):
    """Write an experiment bag from sampled series (times in seconds from ``t0_ns``).

    Parameters
    ----------
    path : str or Path
        Bag directory to create.
    joints : tuple (t, r, rdot)
        Joint states: times (N,), angles and velocities (N, 2).
    measured : tuple (t, pose), optional
        Measured poses (M,), (M, 3) -> ``/measured_pose`` (frame ``world``).
    setpoints : tuple (t, r), optional
        Commanded joint angles -> ``/joint_setpoints``.
    metadata : dict, optional
        Written to ``experiment.yaml``.
    joint_names : two str
    t0_ns : int
        Epoch of time 0 [ns].

    Returns
    -------
    Path
        The bag directory.
    """
    def ns(t):
        return t0_ns + int(round(t * 1e9))

    stream = [(ns(t), '/joint_states', joint_state_cdr(ns(t), joint_names, r, v))
              for t, r, v in zip(*joints)]
    if setpoints is not None:
        stream += [(ns(t), '/joint_setpoints', joint_state_cdr(ns(t), joint_names, r))
                   for t, r in zip(*setpoints)]
    if measured is not None:
        stream += [(ns(t), '/measured_pose', pose_stamped_cdr(ns(t), pose, 'world'))
                   for t, pose in zip(*measured)]
    with BagWriter(path) as bag:
        for topic in dict.fromkeys(topic for _, topic, _ in stream):
            msgtype = ('geometry_msgs/msg/PoseStamped' if topic == '/measured_pose'
                       else 'sensor_msgs/msg/JointState')
            bag.add_topic(topic, msgtype)
        for t_ns, topic, data in sorted(stream, key=lambda item: item[0]):
            bag.write(topic, t_ns, data)
        if metadata is not None:
            write_experiment_metadata(bag.path, metadata)
    return bag.path
