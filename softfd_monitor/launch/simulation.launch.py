"""Simulation bring-up: fem_sim, mocap_state on the simulated markers, the excitation input, and (with
model_file) fd_monitor, all on the simulator's clock. fem_sim runs in lockstep with the excitation
(each command acts one step after its stamp, as in the scenario runner and the recorded bags: the trunk
a model was trained on); ``lockstep:=false`` for a controller that does not answer every /clock. The trunk is the demo's by default (the
converged trunk, quadratic tetrahedra stepped by the shipped hyper-reduced model, `softfd_sim.PROTOTYPE_REDUCED_MODEL`),
so that a demo's model monitors the plant it was trained on; ``element_order:=1 reduced_model:=''`` runs the
full linear FEM (fem_sim's own default, docs/demo.md).

    ros2 launch softfd_monitor simulation.launch.py [model_file:=model.npz thresholds_file:=thresholds.yaml]
"""

import os

from ament_index_python.packages import get_package_share_directory
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument
from launch.conditions import IfCondition
from launch.substitutions import LaunchConfiguration, PythonExpression
from launch_ros.actions import Node

from softfd_sim import PROTOTYPE_REDUCED_MODEL


def config(package, name):
    return os.path.join(get_package_share_directory(package), 'config', name)


def generate_launch_description():
    model = LaunchConfiguration('model_file')
    return LaunchDescription([
        DeclareLaunchArgument('mesh', default_value='default', description='default | medium | fine | paper'),
        DeclareLaunchArgument('plant', default_value='prototype', description='prototype | legacy'),
        DeclareLaunchArgument('element_order', default_value='2', description='1: linear | 2: quadratic tetrahedra'),
        DeclareLaunchArgument('reduced_model', default_value=str(PROTOTYPE_REDUCED_MODEL),
                              description="a reduced_model .npz for this mesh and plant; '' for the full FEM"),
        DeclareLaunchArgument('real_time', default_value='true', description='pace sim time to the wall clock'),
        DeclareLaunchArgument('lockstep', default_value='true',
                              description='each excitation command acts one step after its stamp, whatever the load'),
        DeclareLaunchArgument('mocap_noise_std', default_value='1.0e-4', description='m per marker coordinate'),
        DeclareLaunchArgument('program', default_value=config('softfd_sim', 'training_program.yaml')),
        DeclareLaunchArgument('model_file', default_value='', description='model .npz: also start fd_monitor'),
        DeclareLaunchArgument('thresholds_file', default_value=config('softfd_monitor', 'fd_monitor.yaml'),
                              description='calibrate_thresholds output'),
        Node(package='softfd_sim', executable='fem_sim', name='fem_sim',
             parameters=[config('softfd_sim', 'fem_sim.yaml'),
                         {'mesh': LaunchConfiguration('mesh'), 'plant': LaunchConfiguration('plant'),
                          'element_order': LaunchConfiguration('element_order'),
                          'reduced_model': LaunchConfiguration('reduced_model'),
                          'real_time': LaunchConfiguration('real_time'),
                          'lockstep': LaunchConfiguration('lockstep'),
                          'mocap_noise_std': LaunchConfiguration('mocap_noise_std')}]),
        Node(package='softfd_monitor', executable='mocap_state', name='mocap_state',
             parameters=[config('softfd_monitor', 'mocap_state.yaml'),
                         {'use_sim_time': True}]),
        Node(package='softfd_identify', executable='excitation', name='excitation',
             parameters=[{'use_sim_time': True, 'program': LaunchConfiguration('program')}]),
        Node(package='softfd_monitor', executable='fd_monitor', name='fd_monitor',
             condition=IfCondition(PythonExpression(["'", model, "' != ''"])),
             parameters=[config('softfd_monitor', 'fd_monitor.yaml'), LaunchConfiguration('thresholds_file'),
                         {'use_sim_time': True, 'model_file': model}]),
    ])
