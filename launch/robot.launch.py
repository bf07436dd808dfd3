"""The robot: gait generator, CAN bridge, estimator, motion planner and board visualizer on
config/robot.yaml (+ each node's file); robot_state_publisher with the board's URDF where it is installed.

    ros2 launch snakeboard_gaits robot.launch.py gait:=KD_VS_1 can_channel:=can0 record:=true rviz:=true

Arguments: gait, can_interface, can_channel, can_bitrate, record (ros2 bag record of the experiment
topics, MCAP), bag (its output directory), params_file (a parameter file of your own, applied to every
node after the package's: your robot's limits, transmission, timeouts), sim (simulated controllers
and digital twin instead of the hardware; launch/sim.launch.py sets it) and rviz (RViz on
config/snakeboard.rviz). Launch arguments win over every file (they reach the nodes as the last /**
parameter file). The URDF robot_state_publisher gets is generated from robot.yaml and params_file, so
that the robot model has the lengths and joint names the nodes run with. On the robot the bridge
waits for `ros2 lifecycle set /can_bridge configure` and `activate`, the gait for
`ros2 service call /gait_generator/start std_srvs/srv/Trigger`; in simulation both start by
themselves (the gait once the bridge reports its drives enabled).
"""
import os

from ament_index_python.packages import PackageNotFoundError, get_package_prefix, get_package_share_directory
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument, ExecuteProcess, LogInfo, OpaqueFunction
from launch.conditions import IfCondition
from launch.substitutions import LaunchConfiguration, PathJoinSubstitution
from launch_ros.actions import Node
from launch_ros.substitutions import FindPackagePrefix

from snakeboard_gaits.recording.topics import topic_names
from snakeboard_gaits.visualization.urdf import robot_urdf, robot_values

PACKAGE = 'snakeboard_gaits'
ARGUMENTS = [('gait', 'KD_VS_1', 'gait of the library (list_gaits)'),
             ('can_interface', 'socketcan', 'python-can interface'),
             ('can_channel', 'can0', 'python-can channel'),
             ('can_bitrate', '1000000', 'CAN bitrate [bit/s]'),
             ('record', 'false', 'ros2 bag record the experiment'),
             ('bag', 'experiment', 'bag directory (record:=true)'),
             ('params_file', '', "parameter file applied to every node after the package's ('': none)"),
             ('sim', 'false', 'simulated controllers and digital twin instead of the robot'),
             ('rviz', 'false', 'open RViz on config/snakeboard.rviz')]


def nodes(context):
    """The nodes, each on robot.yaml, its own file, the user's params_file, then the launch arguments."""
    config = os.path.join(get_package_share_directory(PACKAGE), 'config')
    robot = os.path.join(config, 'robot.yaml')
    user = [path] if (path := LaunchConfiguration('params_file').perform(context)) else []
    sim = LaunchConfiguration('sim')
    bus = {name: LaunchConfiguration(name) for name in ('can_interface', 'can_channel', 'can_bitrate')}
    return [
        Node(package=PACKAGE, executable='gait_generator', name='gait_generator',
             parameters=[robot, os.path.join(config, 'gait_generator.yaml'), *user,
                         {'gait': LaunchConfiguration('gait'), 'autostart': sim}]),
        Node(package=PACKAGE, executable='can_bridge_node', name='can_bridge',
             parameters=[robot, *user, {**bus, 'autostart': sim}]),
        Node(package=PACKAGE, executable='estimator', name='estimator',
             parameters=[robot, os.path.join(config, 'estimator.yaml'), *user]),
        # idle until a goal_pose arrives (RViz's 2D Goal Pose); then it drives the gait generator
        Node(package=PACKAGE, executable='motion_planner', name='motion_planner',
             parameters=[robot, os.path.join(config, 'motion_planner.yaml'), *user]),
        # motor_sim is a plain program (no ROS): the same robot file and bus as arguments
        ExecuteProcess(cmd=[PathJoinSubstitution([FindPackagePrefix(PACKAGE), 'lib', PACKAGE, 'motor_sim']),
                            '--config', robot, '--interface', bus['can_interface'], '--channel',
                            bus['can_channel'], '--bitrate', bus['can_bitrate']],
                       condition=IfCondition(sim), output='screen'),
        Node(package=PACKAGE, executable='plant_sim', name='plant_sim', condition=IfCondition(sim),
             parameters=[robot, *user]),
        Node(package=PACKAGE, executable='board_visualizer', name='board_visualizer',
             parameters=[robot, os.path.join(config, 'board_visualizer.yaml'), *user]),
        ExecuteProcess(cmd=['ros2', 'bag', 'record', '--storage', 'mcap', '--output', LaunchConfiguration('bag'),
                            *topic_names()],
                       condition=IfCondition(LaunchConfiguration('record')), output='screen'),
    ] + viewers(config, [robot, *user])


def installed(package):
    """Whether ``package`` is in the ament index (robot_state_publisher and rviz2 come with a full ROS 2
    install, not with the PyPI wheels)."""
    try:
        get_package_prefix(package)
    except PackageNotFoundError:
        return False
    return True


def viewers(config, robot_files):
    """robot_state_publisher with the URDF of ``robot_files`` and, with rviz:=true, RViz; where one is
    not installed, a line says so and the robot runs without it."""
    rviz = IfCondition(LaunchConfiguration('rviz'))
    if installed('robot_state_publisher'):
        model = Node(package='robot_state_publisher', executable='robot_state_publisher', name='robot_state_publisher',
                     parameters=[{'robot_description': robot_urdf(robot_values(robot_files))}])
    else:
        model = LogInfo(msg='robot_state_publisher is not installed: no robot model on TF '
                            '(board_markers draws the board)')
    if installed('rviz2'):
        viewer = Node(package='rviz2', executable='rviz2', name='rviz2',
                      arguments=['-d', os.path.join(config, 'snakeboard.rviz')], condition=rviz)
    else:
        viewer = LogInfo(msg='rviz:=true, but rviz2 is not installed', condition=rviz)
    return [model, viewer]


def generate_launch_description():
    return LaunchDescription([DeclareLaunchArgument(name, default_value=default, description=text)
                              for name, default, text in ARGUMENTS] + [OpaqueFunction(function=nodes)])
