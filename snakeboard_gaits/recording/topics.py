"""The experiment topics: one list shared by the recorder node and the launch files' `ros2 bag record`."""

# (fully qualified topic, ROS 2 type) in the order a reader meets them along the chain:
# goal -> command -> motors -> estimator -> measurement -> the scene (board_visualizer) -> health.
EXPERIMENT_TOPICS = [
    ('/goal_pose', 'geometry_msgs/msg/PoseStamped'),
    ('/planned_path', 'nav_msgs/msg/Path'),
    ('/joint_setpoints', 'sensor_msgs/msg/JointState'),
    ('/joint_states', 'sensor_msgs/msg/JointState'),
    ('/predicted_pose', 'geometry_msgs/msg/PoseStamped'),
    ('/predicted_odom', 'nav_msgs/msg/Odometry'),
    ('/predicted_path', 'nav_msgs/msg/Path'),
    ('/estimator_internals', 'sensor_msgs/msg/JointState'),
    ('/measured_pose', 'geometry_msgs/msg/PoseStamped'),
    ('/pose_error', 'geometry_msgs/msg/PoseStamped'),
    ('/board_markers', 'visualization_msgs/msg/MarkerArray'),
    ('/measured_path', 'nav_msgs/msg/Path'),
    ('/diagnostics', 'diagnostic_msgs/msg/DiagnosticArray'),
]


def topic_names(topics=EXPERIMENT_TOPICS):
    """Return the topic names of ``topics``, e.g. as the arguments of ``ros2 bag record``.

    Parameters
    ----------
    topics : list of (str, str)
        ``(topic, type)`` pairs.

    Returns
    -------
    list of str
    """
    return [name for name, _ in topics]
