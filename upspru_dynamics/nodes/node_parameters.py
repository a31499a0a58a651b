"""
The parameters of dynamics_node, declared once: name, default, description, allowed values.

``PARAMETERS`` is the table (INTERFACE.md, node section); ``check_value`` /
``check_all`` validate one value / a complete set (with the cross-parameter
rules) and return a message naming the parameter and its allowed range, or
None. ``descriptor`` builds the rcl_interfaces ParameterDescriptor (with a
FloatingPointRange / IntegerRange where the range is an interval).
"""

from dataclasses import dataclass
import math
import sys

from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor

_MAX = sys.float_info.max


@dataclass(frozen=True)
class Param:
    """One parameter: ``check(value) -> bool`` decides, ``allowed`` says it in words."""

    name: str
    default: object
    description: str
    allowed: str
    check: object
    float_range: tuple = None   # closed interval for the descriptor (check() may be stricter)
    int_range: tuple = None
    read_only: bool = False


def _positive(v):
    return math.isfinite(v) and v > 0


def _non_negative(v):
    return math.isfinite(v) and v >= 0


def _one_of(*choices):
    return lambda v: v in choices


def _joint_names(v):
    return len(v) == 4 and all(isinstance(n, str) and n for n in v) and len(set(v)) == 4


PARAMETERS = (
    Param('model_file', '', "robot YAML (MODEL.md 2); '' = the packaged config/robot.yaml",
          'a readable robot YAML file', lambda v: isinstance(v, str)),
    Param('joint_names', ['act0', 'act1', 'act2', 'act3'],
          'JointState names of actuators 0..3 on actuator/command',
          '4 distinct non-empty strings', _joint_names),
    Param('base_frame', 'base', 'frame_id every setpoint header must carry',
          'a non-empty string', lambda v: bool(v)),
    Param('sync_policy', 'exact',
          'exact: pose, twist and accel with the same stamp; latest: each pose with the '
          'newest twist and accel', "'exact' or 'latest'", _one_of('exact', 'latest')),
    Param('max_setpoint_age', 0.1,
          '[s] stamp difference beyond which a partial set (exact) is dropped or a twist/accel '
          '(latest) counts as zero', '> 0', _positive, float_range=(0.0, _MAX)),
    Param('stale_timeout', 0.5, '[s] no setpoint for this long while commands flowed: WARN',
          '> 0', _positive, float_range=(0.0, _MAX)),
    Param('effort_mode', 'motor_torque',
          'effort on actuator/command: motor_torque [N m] or joint_force (axial) [N]',
          "'motor_torque' or 'joint_force'", _one_of('motor_torque', 'joint_force')),
    Param('effort_limit', 1.0, '[N m] |motor torque| above it: ERROR (in either effort_mode)',
          '> 0', _positive, float_range=(0.0, _MAX)),
    Param('publish_breakdown', False,
          'publish actuator/effort_breakdown (8 x 4: by body, by cause)', 'true or false',
          lambda v: isinstance(v, bool)),
    Param('on_error', 'hold',
          'on ERROR: hold (publish nothing) or zero_effort (last valid positions, zero '
          'velocity and effort)', "'hold' or 'zero_effort'", _one_of('hold', 'zero_effort')),
    Param('position_tolerance', 1e-4,
          'x/y of A0, its velocity and acceleration may be off zero by this (own unit)',
          '>= 0', _non_negative, float_range=(0.0, _MAX)),
    Param('quaternion_tolerance', 1e-3,
          'allowed | |q| - 1 | of the orientation (then normalised)', '[0, 0.5)',
          lambda v: 0.0 <= v < 0.5, float_range=(0.0, 0.5)),
    Param('watchdog.warn_threshold', 0.01, 'inverse condition below it: WARN',
          '(0, 1] and above watchdog.error_threshold', lambda v: 0.0 < v <= 1.0,
          float_range=(0.0, 1.0)),
    Param('watchdog.error_threshold', 0.004,
          'inverse condition below it: ERROR, no command', '(0, 1) and below '
          'watchdog.warn_threshold', lambda v: 0.0 < v < 1.0, float_range=(0.0, 1.0)),
    Param('watchdog.hysteresis', 0.2,
          'singularity ERROR clears above error_threshold * (1 + hysteresis)', '>= 0',
          _non_negative, float_range=(0.0, _MAX)),
    Param('watchdog.joint_margin', 0.005, '[m] a joint this close to a limit: WARN', '>= 0',
          _non_negative, float_range=(0.0, _MAX)),
    Param('diagnostics_rate', 10.0, '[Hz] rate of the watchdog status on /diagnostics', '> 0',
          _positive, float_range=(0.0, _MAX)),
    Param('qos.depth', 10, 'history depth of every setpoint and command topic (start-up only)',
          '>= 1', lambda v: v >= 1, int_range=(1, 2 ** 31 - 1), read_only=True),
    Param('qos.reliability', 'reliable', 'reliability of the setpoint and command topics '
          '(start-up only)', "'reliable' or 'best_effort'", _one_of('reliable', 'best_effort'),
          read_only=True),
    Param('publish_effort_command', False,
          "publish actuator/effort_command (each command's 4 efforts, for "
          'JointGroupEffortController)', 'true or false', lambda v: isinstance(v, bool)),
    Param('max_trajectory_points', 100000,
          'most points a trajectory/platform message may have (more: rejected)', '>= 1',
          lambda v: v >= 1, int_range=(1, 2 ** 31 - 1)),
    Param('measured_state.max_rate', 100.0,
          '[Hz] most joint_states per second turned into platform/pose (0: every one)',
          '>= 0', _non_negative, float_range=(0.0, _MAX)),
)
BY_NAME = {p.name: p for p in PARAMETERS}
DEFAULTS = {p.name: p.default for p in PARAMETERS}


def descriptor(param):
    """Build the ParameterDescriptor of a table entry (description, allowed values, range)."""
    desc = ParameterDescriptor(name=param.name, description=param.description,
                               additional_constraints='allowed: ' + param.allowed,
                               read_only=param.read_only)
    if param.float_range is not None:
        desc.floating_point_range = [FloatingPointRange(from_value=param.float_range[0],
                                                        to_value=param.float_range[1])]
    if param.int_range is not None:
        desc.integer_range = [IntegerRange(from_value=param.int_range[0],
                                           to_value=param.int_range[1], step=1)]
    return desc


def check_value(name, value):
    """None if ``value`` is allowed for ``name``, else a message naming it and the range."""
    param = BY_NAME.get(name)
    if param is None:
        return f"unknown parameter '{name}'"
    kind = type(param.default)
    ok_type = (isinstance(value, kind) and not (kind is not bool and isinstance(value, bool))
               if kind is not list else isinstance(value, (list, tuple)))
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
    warn, error = values['watchdog.warn_threshold'], values['watchdog.error_threshold']
    if not warn > error:
        return (f"parameter 'watchdog.error_threshold' = {error!r} must be below "
                f"'watchdog.warn_threshold' = {warn!r}; allowed: (0, 1) and below "
                'watchdog.warn_threshold')
    return None


__all__ = ['BY_NAME', 'DEFAULTS', 'PARAMETERS', 'Param', 'check_all', 'check_value',
           'descriptor']
