"""
The parameters of plant_node, each written once (doc/interface.md, Node ``plant_node``).

``TABLE`` (a ``param_table.Table``) is the one source of every name,
default, description and allowed range: the node declares it
(``nodes.node_parameters``) and a test holds ``config/plant_node.yaml`` to
it. ``model_file`` and ``initial_pose`` are read at start-up only; what it
shares with dynamics_node's table is ``shared_parameters``'. No ROS here.
"""

import math

from .param_table import Check, Interval, Parameter, Table
from .shared_parameters import (AUTOSTART_DESCRIPTION, FRAME_RULE, JOINT_NAMES,
                                JOINT_NAMES_RULE, MARKERS_RATE, MARKERS_RATE_DEFAULT,
                                NON_NEGATIVE, PAYLOAD_PARAMETERS, POSITIVE, RigidPayload)
from ..core.simulation import KD, KP, MAX_HOLD, TORQUE_LIMIT
from ..core.trajectory import euler_to_quaternion, REFERENCE_START

#: The reference example's start: z [m], then the quaternion (x, y, z, w).
INITIAL_POSE = [REFERENCE_START[0]] + [float(v) for v in euler_to_quaternion(*REFERENCE_START[1:])]


#: Most | |quaternion| - 1 | of ``initial_pose`` (its allowed text says 1e-3).
INITIAL_POSE_TOLERANCE = 1e-3
#: [s] default ``stale_timeout``: commands stopped for this long are a WARN (as dynamics_node's).
STALE_TIMEOUT = 0.5


def _pose(v):
    return (len(v) == 5 and all(isinstance(x, float) and math.isfinite(x) for x in v)
            and abs(math.sqrt(sum(x * x for x in v[1:])) - 1.0) <= INITIAL_POSE_TOLERANCE)


TABLE = Table((
    Parameter('model_file', '', "the plant's robot YAML, may differ from the controller's; "
              "'' = the packaged config/robot.yaml (start-up only)",
              Check(lambda v: True, 'a readable robot YAML file'), read_only=True),
    Parameter('initial_pose', INITIAL_POSE,
              '[z, qx, qy, qz, qw] [m, -] pose of the plant at rest before the first command '
              "(default the reference example's start; start-up only)",
              Check(_pose, '5 finite numbers, |quaternion| within 1e-3 of 1'), read_only=True),
    Parameter('drive.kp', KP, '[N m/rad] drive position gain on the motor angle', NON_NEGATIVE),
    Parameter('drive.kd', KD, '[N m s/rad] drive velocity gain on the motor angle',
              NON_NEGATIVE),
    Parameter('drive.torque_limit', TORQUE_LIMIT, '[N m] drive torque saturation (+-)',
              POSITIVE),
    Parameter('use_feedforward', True, 'add the command effort (motor torque) to the drive law'),
    Parameter('max_gap', 0.5, '[s] a command stamped later than this after the last restarts '
              'the clock without integrating the gap', POSITIVE),
    Parameter('max_hold', MAX_HOLD, '[s] a command interval longer than this (but not than '
              'max_gap) is integrated under the held torque but counted as a gap (commands '
              'missing; the default gains are tuned for 1 kHz)', POSITIVE),
    Parameter('stale_timeout', STALE_TIMEOUT, '[s] no command for this long while commands '
              "came (arrival times, not stamps): WARN 'no commands' until they come back",
              POSITIVE),
    Parameter('joint_names', list(JOINT_NAMES),
              'JointState names of actuators 0..3 on actuator/command and joint_states',
              JOINT_NAMES_RULE),
    Parameter('base_frame', 'base', 'frame_id of sim/platform_pose', FRAME_RULE),
    Parameter('diagnostics_rate', 10.0, '[Hz] rate of the plant status on /diagnostics',
              POSITIVE),
    Parameter('noise.position', 0.0, '[m] standard deviation of the Gaussian noise on the '
              'positions of joint_states (never on the plant itself)', NON_NEGATIVE),
    Parameter('noise.velocity', 0.0, '[m/s] standard deviation of the Gaussian noise on the '
              'velocities of joint_states', NON_NEGATIVE),
    Parameter('noise.effort', 0.0, '[N m] standard deviation of the Gaussian noise on the '
              'efforts of joint_states', NON_NEGATIVE),
    Parameter('noise.seed', 0, 'seed of the noise: the same seed and commands give the same '
              'joint_states', Interval(0, 2 ** 63 - 1)),
    Parameter('markers.rate', MARKERS_RATE_DEFAULT,
              '[Hz] most sim/robot_markers (MarkerArray of the simulated robot) per second '
              '(0: none)', MARKERS_RATE),
    Parameter('autostart', True, AUTOSTART_DESCRIPTION, read_only=True),
    *PAYLOAD_PARAMETERS,
), cross=(RigidPayload(),))
DEFAULTS = TABLE.defaults

__all__ = ['DEFAULTS', 'INITIAL_POSE', 'INITIAL_POSE_TOLERANCE', 'STALE_TIMEOUT', 'TABLE']
