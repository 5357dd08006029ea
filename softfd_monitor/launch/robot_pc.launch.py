"""The robot PC (docs/deployment.md): the Arduino bridge to the pumps and valves, and nothing else.

    ros2 launch softfd_monitor robot_pc.launch.py port:=/dev/ttyACM0

It subscribes actuator_cmd from whichever host commands the trunk and publishes actuator_state. Before
launching, set the same ROS_DOMAIN_ID on every host and, where multicast is blocked, the unicast profile
(softfd_monitor/config/fastdds_unicast.xml, its addresses edited).
"""

import os

from ament_index_python.packages import get_package_share_directory
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node


def config(package, name):
    return os.path.join(get_package_share_directory(package), 'config', name)


def generate_launch_description():
    return LaunchDescription([
        DeclareLaunchArgument('port', default_value='/dev/ttyACM0', description='the Arduino serial port'),
        Node(package='softfd_arduino_bridge', executable='arduino_bridge', name='arduino_bridge',
             parameters=[config('softfd_arduino_bridge', 'arduino_bridge.yaml'),
                         {'port': LaunchConfiguration('port')}]),
    ])
