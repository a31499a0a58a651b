"""
upspru_dynamics: feedforward dynamics of the 3UPS-PRU parallel robot.

The layers are folders, and imports only run down them: ``core`` (the
physics, numpy only), ``logic`` (what the nodes decide, without ROS),
``msg_adapters`` (a package of its own), ``analysis`` (the command-line
tools, no rclpy), ``nodes`` (rclpy, thin), then ``testing`` (the public kit
for integrators' tests). The public names of
the core are importable from here. Conventions: base frame {B}, z up, SI
units, quaternions (x, y, z, w).
"""

from .core.dynamics import BODIES, CAUSES
from .core.model import RobotModel
from .core.parameters import load_parameters, packaged_robot_yaml, RobotParameters
from .core.solution import Solution
from .core.state import PlatformState

__all__ = ['BODIES', 'CAUSES', 'PlatformState', 'RobotModel', 'RobotParameters', 'Solution',
           'load_parameters', 'packaged_robot_yaml']
