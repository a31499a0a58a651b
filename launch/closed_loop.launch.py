"""
Launch the closed loop: demo_setpoints -> dynamics_node -> plant_node, in one namespace.

ros2 launch upspru_dynamics closed_loop.launch.py [use_feedforward:=false]
    [plant_model_file:=heavy.yaml] [params_file:=...] [namespace:=...]

demo_setpoints stamps its setpoints on its schedule (a jitter-free time
axis, which plant_node's time follows) after a 2 s rest phase; every link
keeps a history of ``LOOP_DEPTH`` (10000) messages, so a stall or a loaded
machine delays commands instead of dropping them (up to 10 s of backlog at
1 kHz; beyond, plant_node counts the gaps and says so in its status).
"""

import os

from ament_index_python.packages import get_package_share_directory
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node
from upspru_dynamics.logic.plant_node_parameters import LOOP_DEPTH as DEPTH
from upspru_dynamics.logic.plant_node_parameters import LOOP_MAX_SETPOINT_AGE


def generate_launch_description():
    """Describe the three nodes of the closed loop."""
    share = get_package_share_directory('upspru_dynamics')
    namespace = LaunchConfiguration('namespace')
    return LaunchDescription([
        DeclareLaunchArgument('params_file',
                              default_value=os.path.join(share, 'config', 'dynamics_node.yaml'),
                              description='dynamics_node parameters (--params-file form)'),
        DeclareLaunchArgument('plant_params_file',
                              default_value=os.path.join(share, 'config', 'plant_node.yaml'),
                              description='plant_node parameters (--params-file form)'),
        DeclareLaunchArgument('plant_model_file', default_value="''",
                              description="robot YAML of the simulated plant ('' = packaged)"),
        DeclareLaunchArgument('use_feedforward', default_value='true',
                              description='false: the drives run PD alone'),
        DeclareLaunchArgument('namespace', default_value='', description='of all three nodes'),
        Node(package='upspru_dynamics', executable='plant_node', name='plant_node',
             namespace=namespace, output='screen', emulate_tty=True,
             parameters=[LaunchConfiguration('plant_params_file'),
                         {'use_feedforward': LaunchConfiguration('use_feedforward'),
                          'model_file': LaunchConfiguration('plant_model_file')}]),
        Node(package='upspru_dynamics', executable='dynamics_node', name='dynamics_node',
             namespace=namespace, output='screen', emulate_tty=True,
             parameters=[LaunchConfiguration('params_file'),
                         {'qos.depth': DEPTH, 'max_setpoint_age': LOOP_MAX_SETPOINT_AGE}]),
        Node(package='upspru_dynamics', executable='demo_setpoints', name='demo_setpoints',
             namespace=namespace, output='screen',
             parameters=[{'stamps': 'schedule', 'start_hold': 2.0, 'qos.depth': DEPTH}]),
    ])
