"""Monitoring on a running robot (or a replayed bag): mocap_state from the mocap driver and fd_monitor.

    ros2 launch softfd_monitor monitoring.launch.py model_file:=model.npz thresholds_file:=thresholds.yaml \
        mocap_input:=pose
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
        DeclareLaunchArgument('model_file', description='model .npz written by train'),
        DeclareLaunchArgument('thresholds_file', default_value=config('softfd_monitor', 'fd_monitor.yaml'),
                              description='calibrate_thresholds output'),
        DeclareLaunchArgument('mocap_input', default_value='markers', description='markers | pose'),
        DeclareLaunchArgument('use_sim_time', default_value='false', description='true when replaying a bag'),
        Node(package='softfd_monitor', executable='mocap_state', name='mocap_state',
             parameters=[config('softfd_monitor', 'mocap_state.yaml'),
                         {'input': LaunchConfiguration('mocap_input'),
                          'use_sim_time': LaunchConfiguration('use_sim_time')}]),
        Node(package='softfd_monitor', executable='fd_monitor', name='fd_monitor',
             parameters=[config('softfd_monitor', 'fd_monitor.yaml'), LaunchConfiguration('thresholds_file'),
                         {'model_file': LaunchConfiguration('model_file'),
                          'use_sim_time': LaunchConfiguration('use_sim_time')}]),
    ])
