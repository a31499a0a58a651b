"""
Parameter tables of the nodes, without ROS: each parameter written once.

A ``Parameter`` has a name, a default, a description and a rule; the rule
gives both the check and the allowed-range text, so the two cannot
disagree. Rules: ``Interval`` (numbers, open or closed ends; also the
closed range a ROS descriptor carries), ``OneOf`` (choices), ``Check`` (a
predicate with its text). A bool default needs no rule. A ``Table`` holds
a node's parameters with its cross-parameter rules (``Below``) and gives
``defaults``, ``check_value`` and ``check_all`` (a message naming the
parameter and its allowed values, or None). ``upspru_dynamics.nodes.
node_parameters`` declares a table on an rclpy Node.
"""

from dataclasses import dataclass
import difflib
import math
import sys

FLOAT_MAX = sys.float_info.max
INT_MAX = 2 ** 63 - 1


def _number(value):
    return f'{value:g}' if isinstance(value, float) else str(value)


@dataclass(frozen=True)
class Interval:
    """Numbers from ``low`` to ``high`` (None: unbounded), each end open or closed."""

    low: float = None
    high: float = None
    low_open: bool = False
    high_open: bool = False

    @property
    def text(self):
        """Return the allowed range in words: '> 0', '>= 1', '(0, 1]', '[0, 0.5)'."""
        if self.high is None:
            return f'{">" if self.low_open else ">="} {_number(self.low)}'
        if self.low is None:
            return f'{"<" if self.high_open else "<="} {_number(self.high)}'
        return (f'{"(" if self.low_open else "["}{_number(self.low)}, '
                f'{_number(self.high)}{")" if self.high_open else "]"}')

    def check(self, value):
        """Tell whether ``value`` (finite) lies inside."""
        if not math.isfinite(value):
            return False
        if self.low is not None and not (value > self.low if self.low_open
                                         else value >= self.low):
            return False
        return self.high is None or (value < self.high if self.high_open
                                     else value <= self.high)

    def closed(self, integer):
        """(from, to) of the closed range a ROS descriptor holds (the check may be stricter)."""
        top = INT_MAX if integer else FLOAT_MAX
        return (-top if self.low is None else self.low, top if self.high is None else self.high)


@dataclass(frozen=True)
class OneOf:
    """One of ``choices`` (strings)."""

    choices: tuple

    def __init__(self, *choices):
        object.__setattr__(self, 'choices', tuple(choices))

    @property
    def text(self):
        """Return the choices in words: "'a' or 'b'"."""
        quoted = [repr(c) for c in self.choices]
        return ', '.join(quoted[:-1]) + ' or ' + quoted[-1] if len(quoted) > 1 else quoted[0]

    def check(self, value):
        """Tell whether ``value`` is one of the choices."""
        return value in self.choices


@dataclass(frozen=True)
class Check:
    """Any other rule: ``predicate(value) -> bool`` and its ``text``."""

    predicate: object
    text: str

    def check(self, value):
        """Tell whether ``predicate`` holds."""
        return bool(self.predicate(value))


_BOOL = Check(lambda v: True, 'true or false')      # the type check decides


@dataclass(frozen=True)
class Parameter:
    """
    One parameter: its default (whose type is the parameter's), description and rule.

    ``also``: a cross-parameter condition in words (checked by the table's
    ``Below``); ``read_only``: set at start-up only.
    """

    name: str
    default: object
    description: str
    rule: object = None
    also: str = ''
    read_only: bool = False

    def __post_init__(self):
        if self.rule is None and not isinstance(self.default, bool):
            raise ValueError(f'parameter {self.name!r}: only a bool needs no rule')
        problem = self.check(self.default)
        if problem:
            raise ValueError(f'the default of {problem}')

    @property
    def allowed(self):
        """Return the allowed values in words."""
        text = (self.rule or _BOOL).text
        return f'{text} and {self.also}' if self.also else text

    def check(self, value):
        """None if ``value`` is allowed, else a message naming the parameter and its range."""
        kind = type(self.default)
        if kind is list:
            ok = isinstance(value, (list, tuple))
        elif kind is float:
            ok = isinstance(value, float)
        else:
            ok = isinstance(value, kind) and (kind is bool or not isinstance(value, bool))
        try:
            ok = ok and (self.rule or _BOOL).check(value)
        except (TypeError, ValueError):
            ok = False
        if ok:
            return None
        return f"parameter '{self.name}' = {value!r} is invalid; allowed: {self.allowed}"


@dataclass(frozen=True)
class Below:
    """Cross-parameter rule: ``lower``'s value must be below ``upper``'s."""

    lower: str
    upper: str

    def check(self, values, table):
        """None, or the message naming ``lower`` with its allowed values."""
        low, high = values[self.lower], values[self.upper]
        if low < high:
            return None
        return (f"parameter '{self.lower}' = {low!r} must be below '{self.upper}' = "
                f'{high!r}; allowed: {table.by_name[self.lower].allowed}')


class Table:
    """The parameters of one node, with its cross-parameter rules."""

    def __init__(self, parameters, cross=()):
        self.parameters = tuple(parameters)
        self.by_name = {p.name: p for p in self.parameters}
        if len(self.by_name) != len(self.parameters):
            raise ValueError('a parameter is listed twice')
        self.cross = tuple(cross)
        self.defaults = {p.name: p.default for p in self.parameters}
        problem = self.check_all(self.defaults)
        if problem:
            raise ValueError(f'the defaults disagree: {problem}')

    def __iter__(self):
        return iter(self.parameters)

    def __getitem__(self, name):
        return self.by_name[name]

    def check_value(self, name, value):
        """None if ``value`` is allowed for ``name``, else a message naming it and the range."""
        param = self.by_name.get(name)
        if param is None:
            return f"unknown parameter '{name}'"
        return param.check(value)

    def unknown(self, names):
        """
        None if every name of ``names`` is the table's, else the message naming the others.

        Each with ``did you mean '...'?`` when one of the table's is close
        (difflib, as the robot YAML's keys).
        """
        strangers = sorted(set(names) - set(self.by_name))
        if not strangers:
            return None
        parts = []
        for name in strangers:
            close = difflib.get_close_matches(name, list(self.by_name), n=1)
            parts.append(f"'{name}'" + (f" (did you mean '{close[0]}'?)" if close else ''))
        return (f"unknown parameter{'s' if len(parts) > 1 else ''} {', '.join(parts)}: not "
                'started (a misspelt name would leave its parameter at the default)')

    def check_all(self, values):
        """Validate a complete name -> value mapping; the first problem as a message, or None."""
        for param in self.parameters:
            problem = param.check(values[param.name])
            if problem:
                return problem
        for rule in self.cross:
            problem = rule.check(values, self)
            if problem:
                return problem
        return None


def dotted(tree, prefix=''):
    """Nested mappings -> {dotted name: leaf value}, as rclpy reads a ``--params-file``."""
    out = {}
    for key, value in tree.items():
        if isinstance(value, dict):
            out.update(dotted(value, f'{prefix}{key}.'))
        else:
            out[prefix + key] = value
    return out


__all__ = ['Below', 'Check', 'FLOAT_MAX', 'Interval', 'OneOf', 'Parameter', 'Table', 'dotted']
