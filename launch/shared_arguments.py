"""
The launch arguments every launch file of the package takes: log_level, use_sim_time.

Not a launch file itself: the launch files load it by its path beside them
(``runpy.run_path``), where setup.py installs it with them
(share/upspru_dynamics/launch), since ``ros2 launch`` loads a launch file by
path and puts nothing beside it on ``sys.path``.
"""

from launch.actions import DeclareLaunchArgument
from launch.substitutions import LaunchConfiguration
from launch_ros.parameter_descriptions import ParameterValue


def log_and_clock():
    """
    Return (declarations, ros_arguments, sim_time) of log_level and use_sim_time.

    ``declarations``: the two DeclareLaunchArgument actions; ``ros_arguments``:
    a Node's ros_arguments setting the log level; ``sim_time``: a Node parameter
    dict setting use_sim_time.
    """
    declarations = [
        DeclareLaunchArgument('log_level', default_value='info',
                              description='log level of every node (debug, info, warn, ...)'),
        DeclareLaunchArgument('use_sim_time', default_value='false',
                              description='true: every node takes its clock from /clock'),
    ]
    ros_arguments = ['--log-level', LaunchConfiguration('log_level')]
    sim_time = {'use_sim_time': ParameterValue(LaunchConfiguration('use_sim_time'),
                                               value_type=bool)}
    return declarations, ros_arguments, sim_time
