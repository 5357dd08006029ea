"""Hardware bring-up: the Arduino bridge, mocap_state on the mocap driver's output, and fd_monitor.

    ros2 launch softfd_monitor hardware.launch.py port:=/dev/ttyACM0 model_file:=model.npz \
        thresholds_file:=thresholds.yaml mocap_input:=pose

(Start the mocap driver, e.g. vrpn_mocap or natnet, separately; remap its topic to mocap/pose.)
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
        DeclareLaunchArgument('model_file', description='model .npz written by train'),
        DeclareLaunchArgument('thresholds_file', default_value=config('softfd_monitor', 'fd_monitor.yaml')),
        DeclareLaunchArgument('mocap_input', default_value='pose', description='markers | pose'),
        Node(package='softfd_arduino_bridge', executable='arduino_bridge', name='arduino_bridge',
             parameters=[config('softfd_arduino_bridge', 'arduino_bridge.yaml'),
                         {'port': LaunchConfiguration('port')}]),
        Node(package='softfd_monitor', executable='mocap_state', name='mocap_state',
             parameters=[config('softfd_monitor', 'mocap_state.yaml'),
                         {'input': LaunchConfiguration('mocap_input')}]),
        Node(package='softfd_monitor', executable='fd_monitor', name='fd_monitor',
             parameters=[config('softfd_monitor', 'fd_monitor.yaml'), LaunchConfiguration('thresholds_file'),
                         {'model_file': LaunchConfiguration('model_file')}]),
    ])
