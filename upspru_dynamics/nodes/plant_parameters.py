"""
The parameters of plant_node, declared once: name, default, description, allowed values.

``PARAMETERS`` is the table (INTERFACE.md, "Node ``plant_node``"), in the
style of ``node_parameters`` (its ``Param`` and ``descriptor``);
``check_value`` / ``check_all`` return a message naming the parameter and
its allowed range, or None. ``model_file`` and ``initial_pose`` are read at
start-up only.
"""

from array import array
import math
import sys

from upspru_dynamics.nodes.node_parameters import descriptor, Param
from upspru_dynamics.simulation import KD, KP, TORQUE_LIMIT
from upspru_dynamics.trajectory import euler_to_quaternion, REFERENCE_START

_MAX = sys.float_info.max
#: The reference example's start (MODEL.md 8): z [m], then the quaternion (x, y, z, w).
INITIAL_POSE = [REFERENCE_START[0]] + [float(v) for v in euler_to_quaternion(*REFERENCE_START[1:])]


def _positive(v):
    return math.isfinite(v) and v > 0


def _non_negative(v):
    return math.isfinite(v) and v >= 0


def _joint_names(v):
    return len(v) == 4 and all(isinstance(n, str) and n for n in v) and len(set(v)) == 4


def _pose(v):
    return (len(v) == 5 and all(isinstance(x, float) and math.isfinite(x) for x in v)
            and abs(math.sqrt(sum(x * x for x in v[1:])) - 1.0) <= 1e-3)


PARAMETERS = (
    Param('model_file', '', "the plant's robot YAML (MODEL.md 2), may differ from the "
          "controller's; '' = the packaged config/robot.yaml (start-up only)",
          'a readable robot YAML file', lambda v: isinstance(v, str), read_only=True),
    Param('initial_pose', INITIAL_POSE,
          '[z, qx, qy, qz, qw] [m, -] pose of the plant at rest before the first command '
          "(default the reference example's start; start-up only)",
          '5 finite numbers, |quaternion| within 1e-3 of 1', _pose,
          read_only=True),
    Param('drive.kp', KP, '[N m/rad] drive position gain on the motor angle', '>= 0',
          _non_negative, float_range=(0.0, _MAX)),
    Param('drive.kd', KD, '[N m s/rad] drive velocity gain on the motor angle', '>= 0',
          _non_negative, float_range=(0.0, _MAX)),
    Param('drive.torque_limit', TORQUE_LIMIT, '[N m] drive torque saturation (+-)', '> 0',
          _positive, float_range=(0.0, _MAX)),
    Param('use_feedforward', True, 'add the command effort (motor torque) to the drive law',
          'true or false', lambda v: isinstance(v, bool)),
    Param('max_gap', 0.5, '[s] a command stamped later than this after the last restarts '
          'the clock without integrating the gap', '> 0', _positive, float_range=(0.0, _MAX)),
    Param('joint_names', ['act0', 'act1', 'act2', 'act3'],
          'JointState names of actuators 0..3 on actuator/command and joint_states',
          '4 distinct non-empty strings', _joint_names),
    Param('base_frame', 'base', 'frame_id of sim/platform_pose', 'a non-empty string',
          lambda v: isinstance(v, str) and bool(v)),
    Param('diagnostics_rate', 10.0, '[Hz] rate of the plant status on /diagnostics', '> 0',
          _positive, float_range=(0.0, _MAX)),
)
BY_NAME = {p.name: p for p in PARAMETERS}
DEFAULTS = {p.name: p.default for p in PARAMETERS}


def as_python(param, value):
    """Return a declared value in the table's Python type (arrays as lists)."""
    if isinstance(param.default, list):
        return list(value) if isinstance(value, (list, tuple, array)) else value
    return value


def check_value(name, value):
    """None if ``value`` is allowed for ``name``, else a message naming it and the range."""
    param = BY_NAME.get(name)
    if param is None:
        return f"unknown parameter '{name}'"
    kind = type(param.default)
    if kind is list:
        ok_type = isinstance(value, (list, tuple, array))
    elif kind is float:
        ok_type = isinstance(value, float)
    else:
        ok_type = isinstance(value, kind) and not (kind is not bool and isinstance(value, bool))
    try:
        ok = ok_type and bool(param.check(value))
    except (TypeError, ValueError):
        ok = False
    if ok:
        return None
    return f"parameter '{name}' = {value!r} is invalid; allowed: {param.allowed}"


def check_all(values):
    """Validate a complete name -> value mapping; the first problem as a message, or None."""
    for param in PARAMETERS:
        problem = check_value(param.name, values[param.name])
        if problem:
            return problem
    return None


__all__ = ['BY_NAME', 'DEFAULTS', 'INITIAL_POSE', 'PARAMETERS', 'check_all', 'check_value',
           'descriptor']
