"""The mocap PC (docs/deployment.md): mocap_state beside the mocap driver, so that the stamps and the
velocity estimate come from the host whose clock took the frames, and 100 Hz of end_effector (a few
hundred bytes each) is what crosses the network instead of the markers.

    ros2 launch softfd_monitor mocap_pc.launch.py mocap_input:=pose

(Start the mocap driver, e.g. vrpn_mocap or natnet, separately; remap its topic to mocap/pose or
mocap/markers.)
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
        DeclareLaunchArgument('mocap_input', default_value='pose', description='markers | pose'),
        Node(package='softfd_monitor', executable='mocap_state', name='mocap_state',
             parameters=[config('softfd_monitor', 'mocap_state.yaml'),
                         {'input': LaunchConfiguration('mocap_input')}]),
    ])
