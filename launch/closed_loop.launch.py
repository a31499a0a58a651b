"""
Launch the closed loop: demo_setpoints -> dynamics_node -> plant_node, in one namespace.

ros2 launch upspru_dynamics closed_loop.launch.py [use_feedforward:=false]
    [plant_model_file:=heavy.yaml] [params_file:=...] [plant_params_file:=...]
    [namespace:=...] [rviz:=true] [log_level:=debug] [use_sim_time:=true]

demo_setpoints runs with its defaults but three (``LOOP_DEMO_PARAMETERS``:
each setpoint as one message on setpoint/point, answered by the plant's
joint_states alone, within flow_timeout 0.2 s): every setpoint stamped with its schedule time,
nothing published before its subscribers are matched, a 2 s rest phase
once plant_node publishes joint_states, and at most a few setpoints ahead
of the plant's answers (a loaded machine slows the loop down instead of
losing commands). Every link also keeps a history of
``LOOP_DEPTH`` (10000) messages. ``rviz:=true`` starts rviz2 with
``config/upspru.rviz`` (robot_markers and sim/robot_markers, fixed frame
``base``) where rviz2 is installed, and says so where it is not.
``log_level`` (default info) and ``use_sim_time`` (default false) apply
to every node.
"""

import os
import runpy

from ament_index_python.packages import get_package_share_directory, PackageNotFoundError
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument, LogInfo, OpaqueFunction
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node
from upspru_dynamics.logic.loop_wiring import LOOP_DEMO_PARAMETERS
from upspru_dynamics.logic.loop_wiring import LOOP_DEPTH as DEPTH
from upspru_dynamics.logic.loop_wiring import LOOP_MAX_SETPOINT_AGE

PACKAGE = 'upspru_dynamics'

#: log_level and use_sim_time, as every launch file here takes them (installed beside this file).
SHARED = runpy.run_path(os.path.join(os.path.dirname(os.path.abspath(__file__)),
                                     'shared_arguments.py'))


def rviz(context, share, sim_time):
    """rviz2 with config/upspru.rviz when ``rviz:=true`` and rviz2 is installed; else a note."""
    if LaunchConfiguration('rviz').perform(context).strip().lower() not in ('true', '1'):
        return []
    config = os.path.join(share, 'config', 'upspru.rviz')
    try:
        get_package_share_directory('rviz2')
    except PackageNotFoundError:
        return [LogInfo(msg=f'rviz:=true, but rviz2 is not installed here: not started (open '
                            f'{config} in an rviz2 elsewhere, same ROS_DOMAIN_ID)')]
    notes = []
    if not os.path.isfile(config):
        notes = [LogInfo(msg=f'{config} is not installed: rviz2 starts with its own defaults '
                             '(add robot_markers and sim/robot_markers, fixed frame base)')]
    return notes + [Node(
        package='rviz2', executable='rviz2', name='rviz2',
        namespace=LaunchConfiguration('namespace'),
        arguments=['-d', config] if not notes else [], output='screen',
        parameters=[sim_time])]


def generate_launch_description():
    """Describe the three nodes of the closed loop (and rviz2 with rviz:=true)."""
    share = get_package_share_directory(PACKAGE)
    namespace = LaunchConfiguration('namespace')
    shared, ros_arguments, sim_time = SHARED['log_and_clock']()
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
        DeclareLaunchArgument('rviz', default_value='false',
                              description='true: start rviz2 with config/upspru.rviz'),
        *shared,
        Node(package=PACKAGE, executable='plant_node', name='plant_node',
             namespace=namespace, output='screen', emulate_tty=True,
             ros_arguments=ros_arguments,
             parameters=[LaunchConfiguration('plant_params_file'), sim_time,
                         {'use_feedforward': LaunchConfiguration('use_feedforward'),
                          'model_file': LaunchConfiguration('plant_model_file')}]),
        Node(package=PACKAGE, executable='dynamics_node', name='dynamics_node',
             namespace=namespace, output='screen', emulate_tty=True,
             ros_arguments=ros_arguments,
             parameters=[LaunchConfiguration('params_file'), sim_time,
                         {'qos.depth': DEPTH, 'max_setpoint_age': LOOP_MAX_SETPOINT_AGE}]),
        Node(package=PACKAGE, executable='demo_setpoints', name='demo_setpoints',
             namespace=namespace, output='screen', ros_arguments=ros_arguments,
             parameters=[sim_time, {'qos.depth': DEPTH, **LOOP_DEMO_PARAMETERS}]),
        OpaqueFunction(function=rviz, args=[share, sim_time]),
    ])
