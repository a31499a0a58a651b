"""
upspru_dynamics: feedforward dynamics of the 3UPS-PRU parallel robot.

The core (this package's top-level modules) is pure numpy: inverse
kinematics to jerk, Jacobian and singularity measures, inverse rigid-body
dynamics by virtual work split by body and by cause, power and work;
forward kinematics and dynamics, and a closed-loop simulation
(``forward``, ``simulation``).
Conventions: base frame {B}, z up, SI units, quaternions (x, y, z, w).
"""

from .core.dynamics import BODIES, CAUSES
from .core.model import RobotModel
from .core.parameters import load_parameters, packaged_robot_yaml, RobotParameters
from .core.solution import Solution
from .core.state import PlatformState

__all__ = ['BODIES', 'CAUSES', 'PlatformState', 'RobotModel', 'RobotParameters', 'Solution',
           'load_parameters', 'packaged_robot_yaml']
