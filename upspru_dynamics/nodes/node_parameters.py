"""
A ``param_table.Table`` on an rclpy Node: descriptors, declaration, run-time changes.

``descriptor(param)`` builds the ParameterDescriptor (description, the
allowed values as ``additional_constraints``, a FloatingPointRange /
IntegerRange for an ``Interval``, read-only). ``declare(node, table)``
declares every parameter once and validates the set (``ParameterError``
naming the parameter and its range); ``values(node, table)`` reads the
current set; ``proposed(node, table, changes)`` is the set a run-time
change would give, for the node's on-set-parameters callback to check.
``invalid(param, value, problem)``: the ParameterError of a value that
the table allowed but that cannot be used (naming the parameter, why, and
what is allowed); ``load_model(param, model_file)``: the RobotModel, or
that error; ``period_ns(rate)``: a timer period for a rate [Hz].
"""

from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor
from upspru_dynamics.core.model import RobotModel
from upspru_dynamics.core.units import NS_PER_S
from upspru_dynamics.logic.param_table import Interval

_MAX_PERIOD_NS = 2 ** 62        # ~146 years; an rcl timer's period is an int64 [ns]
#: Parameters rclpy declares on every node itself (besides ``qos_overrides.*``).
RCLPY_PARAMETERS = ('use_sim_time', 'start_type_description_service')


class ParameterError(ValueError):
    """An invalid parameter at start-up; the message names it and its allowed range."""


def descriptor(param):
    """Build the ParameterDescriptor of a table entry (description, allowed values, range)."""
    desc = ParameterDescriptor(name=param.name, description=param.description,
                               additional_constraints='allowed: ' + param.allowed,
                               read_only=param.read_only)
    if isinstance(param.rule, Interval):
        if isinstance(param.default, int):
            low, high = param.rule.closed(integer=True)
            desc.integer_range = [IntegerRange(from_value=low, to_value=high, step=1)]
        else:
            low, high = param.rule.closed(integer=False)
            desc.floating_point_range = [FloatingPointRange(from_value=low, to_value=high)]
    return desc


def _python(param, value):
    return list(value) if isinstance(param.default, list) else value


def declare(node, table):
    """
    Declare every parameter of ``table`` on ``node``; return the checked name -> value dict.

    Raises ParameterError for a value of the wrong type or out of range, and
    for an override of a name the table does not have (``Table.unknown``:
    "did you mean"), but for those rclpy declares itself (``RCLPY_PARAMETERS``,
    ``qos_overrides.*``).
    """
    values = {}
    for param in table:
        try:
            value = node.declare_parameter(param.name, param.default, descriptor(param)).value
        except Exception as exc:  # rclpy's type / range exceptions
            raise ParameterError(f"parameter '{param.name}': {exc}; allowed: "
                                 f'{param.allowed}') from None
        values[param.name] = _python(param, value)
    problem = table.check_all(values)
    if problem:
        raise ParameterError(problem)
    problem = table.unknown(name for name in node._parameter_overrides if not (
        name in RCLPY_PARAMETERS or name.startswith('qos_overrides.')))
    if problem:
        raise ParameterError(problem)
    return values


def values(node, table):
    """Return the node's current values of ``table`` (name -> Python value)."""
    return {p.name: _python(p, node.get_parameter(p.name).value) for p in table}


def proposed(node, table, changes):
    """Return the complete set ``changes`` (rclpy Parameters) would give; others ignored."""
    result = values(node, table)
    for change in changes:
        param = table.by_name.get(change.name)
        if param is not None:
            result[change.name] = _python(param, change.value)
    return result


def invalid(param, value, problem):
    """Return the ParameterError of ``value`` of table entry ``param``: why, what is allowed."""
    return ParameterError(f"parameter '{param.name}' = {value!r} is invalid ({problem}); "
                          f'allowed: {param.allowed}')


def load_model(param, model_file):
    """Load the RobotModel of ``model_file`` ('' = packaged); ParameterError naming ``param``."""
    try:
        return RobotModel.from_yaml(model_file) if model_file else RobotModel.default()
    except (ValueError, OSError) as exc:
        problem = ' '.join(str(exc).split())        # one line (YAML errors span several)
        raise invalid(param, model_file, problem) from None


def period_ns(rate):
    """Timer period [ns] of a rate [Hz] > 0, capped to what an rcl timer takes."""
    return int(min(NS_PER_S / rate, _MAX_PERIOD_NS))


__all__ = ['ParameterError', 'declare', 'descriptor', 'invalid', 'load_model', 'period_ns',
           'proposed', 'values']
