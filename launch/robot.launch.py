"""The robot: gait generator, CAN bridge and estimator on config/robot.yaml (+ each node's file).

    ros2 launch snakeboard_gaits robot.launch.py gait:=KD_VS_1 can_channel:=can0 record:=true

Arguments: gait, can_interface, can_channel, can_bitrate, record (ros2 bag record of the experiment
topics, MCAP), bag (its output directory), and sim (simulated controllers and digital twin instead of
the hardware; launch/sim.launch.py sets it). On the robot the gait waits for
`ros2 service call /gait_generator/start std_srvs/srv/Trigger`; in simulation it starts at once.
"""
import os

from ament_index_python.packages import get_package_share_directory
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument, ExecuteProcess
from launch.conditions import IfCondition
from launch.substitutions import LaunchConfiguration, PathJoinSubstitution
from launch_ros.actions import Node
from launch_ros.substitutions import FindPackagePrefix

from snakeboard_gaits.recording.topics import topic_names

PACKAGE = 'snakeboard_gaits'


def generate_launch_description():
    config = os.path.join(get_package_share_directory(PACKAGE), 'config')
    robot = os.path.join(config, 'robot.yaml')
    sim = LaunchConfiguration('sim')
    interface, channel, bitrate = (LaunchConfiguration(name) for name in ('can_interface', 'can_channel',
                                                                          'can_bitrate'))
    return LaunchDescription([
        DeclareLaunchArgument('gait', default_value='KD_VS_1', description='gait of the library (list_gaits)'),
        DeclareLaunchArgument('can_interface', default_value='socketcan', description='python-can interface'),
        DeclareLaunchArgument('can_channel', default_value='can0', description='python-can channel'),
        DeclareLaunchArgument('can_bitrate', default_value='1000000', description='CAN bitrate [bit/s]'),
        DeclareLaunchArgument('record', default_value='false', description='ros2 bag record the experiment'),
        DeclareLaunchArgument('bag', default_value='experiment', description='bag directory (record:=true)'),
        DeclareLaunchArgument('sim', default_value='false',
                              description='simulated controllers and digital twin instead of the robot'),
        Node(package=PACKAGE, executable='gait_generator', name='gait_generator',
             parameters=[robot, os.path.join(config, 'gait_generator.yaml'),
                         {'gait': LaunchConfiguration('gait'), 'autostart': sim}]),
        Node(package=PACKAGE, executable='can_bridge_node', name='can_bridge',
             parameters=[robot, {'can_interface': interface, 'can_channel': channel, 'can_bitrate': bitrate,
                                 'autostart': sim}]),
        Node(package=PACKAGE, executable='estimator', name='estimator',
             parameters=[robot, os.path.join(config, 'estimator.yaml')]),
        # motor_sim is a plain CLI (no ROS): the same bus options as arguments
        ExecuteProcess(cmd=[PathJoinSubstitution([FindPackagePrefix(PACKAGE), 'lib', PACKAGE, 'motor_sim']),
                            '--config', robot, '--interface', interface, '--channel', channel,
                            '--bitrate', bitrate],
                       condition=IfCondition(sim), output='screen'),
        Node(package=PACKAGE, executable='plant_sim', name='plant_sim', condition=IfCondition(sim),
             parameters=[robot]),
        ExecuteProcess(cmd=['ros2', 'bag', 'record', '--storage', 'mcap', '--output', LaunchConfiguration('bag'),
                            *topic_names()],
                       condition=IfCondition(LaunchConfiguration('record')), output='screen'),
    ])
