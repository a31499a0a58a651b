"""
Launch dynamics_node with a parameters file, and optionally demo_setpoints beside it.

ros2 launch upspru_dynamics dynamics.launch.py [params_file:=...] [demo:=true]
    [namespace:=...] [log_level:=debug] [use_sim_time:=true]

With ``demo:=true`` and no plant, demo_setpoints' loop ends at
dynamics_node: its motion starts once ``actuator/command`` has a publisher,
and the commands answer its setpoints (flow control).
"""

import os
import runpy

from ament_index_python.packages import get_package_share_directory
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument
from launch.conditions import IfCondition
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node

#: log_level and use_sim_time, as every launch file here takes them (installed beside this file).
SHARED = runpy.run_path(os.path.join(os.path.dirname(os.path.abspath(__file__)),
                                     'shared_arguments.py'))


def generate_launch_description():
    """Describe dynamics_node (+ demo_setpoints when demo:=true) in one namespace."""
    default_params = os.path.join(get_package_share_directory('upspru_dynamics'), 'config',
                                  'dynamics_node.yaml')
    params_file = LaunchConfiguration('params_file')
    namespace = LaunchConfiguration('namespace')
    shared, ros_arguments, sim_time = SHARED['log_and_clock']()
    return LaunchDescription([
        DeclareLaunchArgument('params_file', default_value=default_params,
                              description='dynamics_node parameters (--params-file form)'),
        DeclareLaunchArgument('namespace', default_value='',
                              description='namespace of both nodes'),
        DeclareLaunchArgument('demo', default_value='false',
                              description='also start demo_setpoints (reference example)'),
        *shared,
        Node(package='upspru_dynamics', executable='dynamics_node', name='dynamics_node',
             namespace=namespace, parameters=[params_file, sim_time], output='screen',
             emulate_tty=True, ros_arguments=ros_arguments),
        Node(package='upspru_dynamics', executable='demo_setpoints', name='demo_setpoints',
             namespace=namespace, output='screen', ros_arguments=ros_arguments,
             parameters=[sim_time, {'loop_topics': ['actuator/command']}],
             condition=IfCondition(LaunchConfiguration('demo'))),
    ])
