"""
Launch dynamics_node with a parameters file, and optionally demo_setpoints beside it.

ros2 launch upspru_dynamics dynamics.launch.py [params_file:=...] [demo:=true] [namespace:=...]
"""

import os

from ament_index_python.packages import get_package_share_directory
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument
from launch.conditions import IfCondition
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node


def generate_launch_description():
    """Describe dynamics_node (+ demo_setpoints when demo:=true) in one namespace."""
    default_params = os.path.join(get_package_share_directory('upspru_dynamics'), 'config',
                                  'dynamics_node.yaml')
    params_file = LaunchConfiguration('params_file')
    namespace = LaunchConfiguration('namespace')
    return LaunchDescription([
        DeclareLaunchArgument('params_file', default_value=default_params,
                              description='dynamics_node parameters (--params-file form)'),
        DeclareLaunchArgument('namespace', default_value='',
                              description='namespace of both nodes'),
        DeclareLaunchArgument('demo', default_value='false',
                              description='also start demo_setpoints (reference example)'),
        Node(package='upspru_dynamics', executable='dynamics_node', name='dynamics_node',
             namespace=namespace, parameters=[params_file], output='screen',
             emulate_tty=True),
        Node(package='upspru_dynamics', executable='demo_setpoints', name='demo_setpoints',
             namespace=namespace, output='screen',
             condition=IfCondition(LaunchConfiguration('demo'))),
    ])
