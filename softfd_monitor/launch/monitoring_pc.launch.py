"""The monitoring PC (docs/deployment.md): fd_monitor on end_effector from the mocap PC and actuator_cmd
from the commanding host; its fault_alarm, fault_status and fault_diagnosis are echoed here.

    ros2 launch softfd_monitor monitoring_pc.launch.py model_file:=model.npz thresholds_file:=thresholds.yaml

For isolation, add ``bank_folder: /path/to/bank`` (train_bank's output) under ``ros__parameters`` of the
thresholds file (calibrate_thresholds writes a parameter file); fd_monitor reads it at start.
Record here too if the bag should be on this host: `ros2 run softfd_identify record`.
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
        Node(package='softfd_monitor', executable='fd_monitor', name='fd_monitor',
             parameters=[config('softfd_monitor', 'fd_monitor.yaml'), LaunchConfiguration('thresholds_file'),
                         {'model_file': LaunchConfiguration('model_file')}]),
    ])
