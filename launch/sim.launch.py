"""The simulated robot: robot.launch.py with sim:=true (simulated controllers, digital twin, autostart).

    ros2 launch snakeboard_gaits sim.launch.py gait:=PD_VS_1 record:=true

The simulated controllers and the bridge share a bus that processes can share: socketcan on vcan0 by
default (`ip link add vcan0 type vcan && ip link set vcan0 up`); every argument of robot.launch.py
applies.
"""
import os

from ament_index_python.packages import get_package_share_directory
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument, IncludeLaunchDescription
from launch.launch_description_sources import PythonLaunchDescriptionSource
from launch.substitutions import LaunchConfiguration

PACKAGE = 'snakeboard_gaits'
FORWARDED = {'gait': 'KD_VS_1', 'can_interface': 'socketcan', 'can_channel': 'vcan0',
             'can_bitrate': '1000000', 'record': 'false', 'bag': 'experiment'}


def generate_launch_description():
    robot_launch = os.path.join(get_package_share_directory(PACKAGE), 'launch', 'robot.launch.py')
    arguments = [DeclareLaunchArgument(name, default_value=default) for name, default in FORWARDED.items()]
    forwarded = {name: LaunchConfiguration(name) for name in FORWARDED}
    return LaunchDescription(arguments + [
        IncludeLaunchDescription(PythonLaunchDescriptionSource(robot_launch),
                                 launch_arguments={**forwarded, 'sim': 'true'}.items()),
    ])
