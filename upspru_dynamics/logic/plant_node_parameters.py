"""
The parameters of plant_node, each written once (doc/interface.md, Node ``plant_node``).

``TABLE`` (a ``param_table.Table``) is the one source of every name,
default, description and allowed range: the node declares it
(``nodes.node_parameters``) and a test holds ``config/plant_node.yaml`` to
it. ``model_file`` and ``initial_pose`` are read at start-up only. No ROS here.
"""

import math

from .dynamics_node_parameters import (AUTOSTART_DESCRIPTION, MARKERS_RATE,
                                       MARKERS_RATE_DEFAULT, NON_NEGATIVE, POSITIVE)
from .dynamics_node_parameters import TABLE as DYNAMICS_TABLE
from .param_table import Check, Interval, Parameter, Table
from ..core.simulation import KD, KP, MAX_HOLD, TORQUE_LIMIT
from ..core.trajectory import euler_to_quaternion, REFERENCE_START

#: History depth of every link of the closed loop (closed_loop.launch.py, ``make run``, the
#: tests): 10 s of backlog at 1 kHz. On a loaded machine the loop runs slower than the
#: demo's real-time schedule and a backlog builds up; a KEEP_LAST queue shorter than the
#: backlog overwrites the oldest setpoints and commands (a gap the plant then integrates
#: under a held torque). 10000 is demo_setpoints' largest ``qos.depth``.
LOOP_DEPTH = 10000
#: dynamics_node's max_setpoint_age [s] in the closed loop: one setpoint topic may lag the
#: others (a reliable repair of a lost packet, a backlog) by up to this long without its
#: sets being dropped (the exact sync then keeps 320 partial sets per second of it).
LOOP_MAX_SETPOINT_AGE = 5.0
#: demo_setpoints' parameters in the closed loop (launch file, make run, the loop's tests and
#: bench): each setpoint as one message on setpoint/point (one DDS delivery, not three), and
#: answered by the plant alone (no subscription to actuator/command, the fallback for a loop
#: without a plant). Together ~10 % of the loop's CPU (doc/performance.md). flow_timeout
#: 0.2 s: DDS sometimes matches the plant's joint_states writer to the demo's reader ~2 s
#: after the demo saw the writer; with the default 2 s the demo held back that long at the
#: start and its stamps stayed behind the clock for the whole run. The loop's queues hold
#: LOOP_DEPTH, so going on at the schedule's pace meanwhile loses nothing.
LOOP_FLOW_TIMEOUT = 0.2
LOOP_DEMO_PARAMETERS = {'setpoint_topics': 'point', 'loop_topics': ['joint_states'],
                        'flow_timeout': LOOP_FLOW_TIMEOUT}


def loop_demo_arguments():
    """``LOOP_DEMO_PARAMETERS`` as command-line arguments: ['-p', 'name:=value', ...]."""
    return [arg for name, value in LOOP_DEMO_PARAMETERS.items()
            for arg in ('-p', f'{name}:=' + (f'[{", ".join(value)}]' if isinstance(value, list)
                                             else str(value)))]


#: The reference example's start: z [m], then the quaternion (x, y, z, w).
INITIAL_POSE = [REFERENCE_START[0]] + [float(v) for v in euler_to_quaternion(*REFERENCE_START[1:])]


def _pose(v):
    return (len(v) == 5 and all(isinstance(x, float) and math.isfinite(x) for x in v)
            and abs(math.sqrt(sum(x * x for x in v[1:])) - 1.0) <= 1e-3)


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
    Parameter('joint_names', DYNAMICS_TABLE['joint_names'].default,
              'JointState names of actuators 0..3 on actuator/command and joint_states',
              DYNAMICS_TABLE['joint_names'].rule),
    Parameter('base_frame', 'base', 'frame_id of sim/platform_pose',
              DYNAMICS_TABLE['base_frame'].rule),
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
))
DEFAULTS = TABLE.defaults

__all__ = ['DEFAULTS', 'INITIAL_POSE', 'LOOP_DEMO_PARAMETERS', 'LOOP_DEPTH',
           'LOOP_FLOW_TIMEOUT', 'LOOP_MAX_SETPOINT_AGE', 'loop_demo_arguments', 'TABLE']
