"""
The design space of ``design`` (doc/design.md): variables, the required workspace, objectives.

SPACE.yaml::

    variables:                      # what the optimiser may change, each in [low, high]
      - {key: base_radius, low: 0.15, high: 0.25}
      - {key: actuator.screw_lead, low: 0.005, high: 0.02}
    workspace:                      # the poses every design must reach (optional)
      {z: [0.40, 0.50], roll: [-10, 10], pitch: [-10, 10], yaw: [5, 20], steps: 5}
    objectives: [peak_torque_central, rms_torque_outer, energy]     # two or more

A variable's ``key`` is a scalar of the robot YAML by its dotted path (a
list entry by its index from 0: ``actuator.joint_limits.0.1``), present as
a number in the ``--config`` robot, or a named variable (``NAMED``):

- ``base_radius``, ``platform_radius`` [m]: the outer joints' distance from
  the axis (the mean of the three; setting it scales their x and y by one
  factor, so their angles and z are kept). With ``platform_radius`` the
  platform's disc solid follows: its radius scales by the same factor and
  its mass with the square (thickness and density kept).
- ``stroke_min``, ``stroke_max`` [m]: the lower and the upper joint limit of
  every actuator.

Named variables are applied first, dotted keys after them (so
``platform.mass`` beside ``platform_radius`` sets the mass itself).

The workspace is a grid (``Workspace.poses``): z [m] and roll, pitch, yaw
[deg] (R = Rz(yaw) Ry(pitch) Rx(roll)) each from lo to hi, ends included,
``steps`` points per axis (one number, or four for z, roll, pitch, yaw; an
axis with lo == hi has one point); z outermost, as ``workspace``'s grid.

Every problem raises ``ValueError`` naming the file and the entry.
"""

import copy
from dataclasses import dataclass
import math

import numpy as np

from ..core.yaml12 import read_yaml_file

NAMED = ('base_radius', 'platform_radius', 'stroke_min', 'stroke_max')
#: Objective -> (unit, +1 minimised / -1 maximised, what it is), in ``size``'s units.
OBJECTIVES = {
    'peak_torque_central': ('N m', 1, "actuator 0's peak |motor torque|"),
    'peak_torque_outer': ('N m', 1, 'the largest peak |motor torque| of actuators 1-3'),
    'rms_torque_central': ('N m', 1, "actuator 0's RMS motor torque"),
    'rms_torque_outer': ('N m', 1, 'the largest RMS motor torque of actuators 1-3'),
    'peak_speed': ('rpm', 1, 'the largest peak |motor speed|'),
    'energy': ('J', 1, "the sum of the actuators' required work"),
    'moving_mass': ('kg', 1, 'platform and struts (a payload is not counted)'),
    'worst_inverse_condition': ('', -1, 'the smallest inverse condition over the workspace'),
}
WORKSPACE_AXES = ('z', 'roll', 'pitch', 'yaw')
SPACE_KEYS = ('variables', 'workspace', 'objectives')
VARIABLE_KEYS = ('key', 'low', 'high')
MAX_WORKSPACE_POSES = 1_000_000


@dataclass(frozen=True)
class Variable:
    """One design variable: ``key`` (dotted path or a ``NAMED`` one) over [low, high]."""

    key: str
    low: float
    high: float


@dataclass(frozen=True)
class Workspace:
    """The required workspace: (lo, hi) per axis (z [m], angles [deg]) and points per axis."""

    z: tuple
    roll: tuple
    pitch: tuple
    yaw: tuple
    steps: tuple

    def axes(self):
        """Return the grid points of z, roll, pitch, yaw, each (n,) [m or deg]."""
        return [np.linspace(lo, hi, 1 if lo == hi else n)
                for (lo, hi), n in zip((self.z, self.roll, self.pitch, self.yaw), self.steps)]

    def poses(self):
        """(z, roll, pitch, yaw), each (n,) [m, deg]: the grid, z outermost, yaw innermost."""
        grids = np.meshgrid(*self.axes(), indexing='ij')
        return tuple(g.ravel() for g in grids)

    @property
    def size(self):
        """Return the number of poses."""
        return int(np.prod([a.shape[0] for a in self.axes()]))


@dataclass(frozen=True)
class DesignSpace:
    """A validated SPACE.yaml: ``variables``, ``workspace`` (or None), ``objectives`` (names)."""

    variables: tuple
    workspace: object
    objectives: tuple
    source: str = '<space>'

    @property
    def keys(self):
        """Return the variables' keys, in order."""
        return tuple(v.key for v in self.variables)

    @property
    def low(self):
        """Return the lower bounds (n,)."""
        return np.array([v.low for v in self.variables])

    @property
    def high(self):
        """Return the upper bounds (n,)."""
        return np.array([v.high for v in self.variables])

    @property
    def senses(self):
        """Return +1 (minimised) or -1 (maximised) per objective (k,)."""
        return np.array([OBJECTIVES[name][1] for name in self.objectives], dtype=float)

    def values_of(self, robot):
        """Return the variables' values (n,) in a robot YAML (nested dicts), as ``apply`` sets."""
        return np.array([_read(robot, v.key) for v in self.variables])

    def apply(self, robot, x):
        """Return a copy of the robot YAML (nested dicts) with the variables set to x (n,)."""
        out = copy.deepcopy(robot)
        values = dict(zip(self.keys, (float(v) for v in x)))
        for name in NAMED:
            if name in values:
                _NAMED_SETTERS[name](out, values[name])
        for key, value in values.items():
            if key not in NAMED:
                _write(out, key, value)
        return out


# --------------------------------------------------------------------------- named variables
def _outer_radius(points):
    """Mean distance of the outer points (rows 1..3) from the z axis [m]."""
    return float(np.mean([math.hypot(p[0], p[1]) for p in points[1:]]))


def _scale_outer(points, radius):
    """Scale x and y of rows 1..3 so that their mean distance from the axis is ``radius``."""
    factor = radius / _outer_radius(points)
    for p in points[1:]:
        p[0], p[1] = float(p[0]) * factor, float(p[1]) * factor
    return factor


def _set_base_radius(robot, radius):
    _scale_outer(robot['geometry']['base_points'], radius)


def _set_platform_radius(robot, radius):
    factor = _scale_outer(robot['geometry']['platform_points'], radius)
    platform = robot['platform']
    solid = platform.get('solid')
    if isinstance(solid, dict) and solid.get('shape') == 'disc' and 'inertia' not in platform:
        solid['radius'] = float(solid['radius']) * factor
        platform['mass'] = float(platform['mass']) * factor * factor


def _set_limits(column):
    def setter(robot, value):
        for row in robot['actuator']['joint_limits']:
            row[column] = value
    return setter


_NAMED_SETTERS = {'base_radius': _set_base_radius, 'platform_radius': _set_platform_radius,
                  'stroke_min': _set_limits(0), 'stroke_max': _set_limits(1)}


def _named_value(robot, name):
    if name == 'base_radius':
        return _outer_radius(robot['geometry']['base_points'])
    if name == 'platform_radius':
        return _outer_radius(robot['geometry']['platform_points'])
    column = 0 if name == 'stroke_min' else 1
    values = {float(row[column]) for row in robot['actuator']['joint_limits']}
    if len(values) != 1:
        raise ValueError(f'the actuators have different {"lower" if column == 0 else "upper"} '
                         f'joint limits {sorted(values)}: {name} sets them all to one value')
    return values.pop()


# --------------------------------------------------------------------------- dotted keys
def _walk(robot, key):
    """(container, index) of the dotted ``key`` in the nested data; KeyError if absent."""
    node, parts = robot, key.split('.')
    for part in parts[:-1]:
        node = node[int(part)] if isinstance(node, list) else node[part]
    last = parts[-1]
    if isinstance(node, list):
        last = int(last)
        node[last]                                    # IndexError if absent
    elif not isinstance(node, dict) or last not in node:
        raise KeyError(key)
    return node, last


def _read(robot, key):
    if key in NAMED:
        return _named_value(robot, key)
    node, last = _walk(robot, key)
    return float(node[last])


def _write(robot, key, value):
    node, last = _walk(robot, key)
    node[last] = value


def _scalar_keys(node, prefix=''):
    """Yield the dotted path of every number in the nested data (list entries by index)."""
    items = enumerate(node) if isinstance(node, list) else node.items()
    for k, value in items:
        path = f'{prefix}{k}'
        if isinstance(value, (dict, list)):
            yield from _scalar_keys(value, f'{path}.')
        elif isinstance(value, (int, float)) and not isinstance(value, bool):
            yield path


# --------------------------------------------------------------------------- reading
class _Space:
    """Reads SPACE.yaml, raising errors that name the file and the entry."""

    def __init__(self, source, robot):
        self.source, self.robot = source, robot

    def fail(self, where, problem):
        raise ValueError(f'{self.source}: {where}: {problem}')

    def number(self, where, value):
        if isinstance(value, bool) or not isinstance(value, (int, float)) \
                or not math.isfinite(value):
            self.fail(where, f'expected a finite number, got {value!r}')
        return float(value)

    def mapping(self, where, value, keys, required):
        if not isinstance(value, dict):
            self.fail(where, f'expected a mapping with keys {", ".join(keys)}, got {value!r}')
        for key in value:
            if key not in keys:
                self.fail(f'{where}.{key}' if where else str(key),
                          f'unknown key (known: {", ".join(keys)})')
        for key in required:
            if key not in value:
                self.fail(f'{where}.{key}' if where else key, 'missing')
        return value

    def variable(self, index, entry, seen):
        where = f'variables[{index}]'
        self.mapping(where, entry, VARIABLE_KEYS, VARIABLE_KEYS)
        key = entry['key']
        if not isinstance(key, str) or not key:
            self.fail(f'{where}.key', f'expected a dotted robot YAML key or one of '
                      f'{", ".join(NAMED)}, got {key!r}')
        where = f'{where} ({key})'
        if key in seen:
            self.fail(where, f'the key is already variables[{seen[key]}]')
        seen[key] = index
        if key not in NAMED and key not in set(_scalar_keys(self.robot)):
            known = ', '.join(list(NAMED) + list(_scalar_keys(self.robot)))
            self.fail(where, f'unknown key: not a number of the --config robot YAML '
                      f'(known: {known})')
        if key in NAMED:
            try:
                _named_value(self.robot, key)
            except (KeyError, IndexError, TypeError) as exc:
                self.fail(where, f'the --config robot has no {exc} for it')
            except ValueError as exc:
                self.fail(where, str(exc))
        low = self.number(f'{where}.low', entry['low'])
        high = self.number(f'{where}.high', entry['high'])
        if not low < high:
            self.fail(where, f'low {low:g} must be below high {high:g}')
        return Variable(key, low, high)

    def workspace(self, data):
        self.mapping('workspace', data, WORKSPACE_AXES + ('steps',), WORKSPACE_AXES)
        ranges = []
        for axis in WORKSPACE_AXES:
            value = data[axis]
            if not isinstance(value, list) or len(value) != 2:
                self.fail(f'workspace.{axis}', f'expected [lo, hi], got {value!r}')
            lo, hi = (self.number(f'workspace.{axis}', v) for v in value)
            if lo > hi:
                self.fail(f'workspace.{axis}', f'lo {lo:g} is above hi {hi:g}')
            if axis != 'z' and max(abs(lo), abs(hi)) > 180.0:
                self.fail(f'workspace.{axis}', f'angles are in degrees, within +-180, got '
                          f'{value!r}')
            ranges.append((lo, hi))
        steps = data.get('steps', 5)
        steps = steps if isinstance(steps, list) else [steps] * 4
        if len(steps) != 4 or any(isinstance(s, bool) or not isinstance(s, int) or s < 2
                                  for s in steps):
            self.fail('workspace.steps', 'expected an integer >= 2, or four of them (z, roll, '
                      f'pitch, yaw), got {data.get("steps")!r}')
        workspace = Workspace(*ranges, steps=tuple(steps))
        if workspace.size > MAX_WORKSPACE_POSES:
            self.fail('workspace.steps', f'{workspace.size:,} poses exceed '
                      f'{MAX_WORKSPACE_POSES:,}')
        return workspace

    def objectives(self, value):
        if not isinstance(value, list):
            self.fail('objectives', f'expected a list of names, got {value!r}')
        for name in value:
            if name not in OBJECTIVES:
                self.fail('objectives', f'unknown objective {name!r} (known: '
                          f'{", ".join(OBJECTIVES)})')
        duplicated = sorted({name for name in value if value.count(name) > 1})
        if duplicated:
            self.fail('objectives', f'{duplicated[0]!r} appears twice')
        if len(value) < 2:
            self.fail('objectives', f'a design study needs at least two objectives (a Pareto '
                      f'front), got {len(value)} (known: {", ".join(OBJECTIVES)})')
        return tuple(value)


def space_from_dict(data, robot, source='<space>'):
    """
    Validate a design space given as nested data against the ``--config`` robot's YAML data.

    Returns a ``DesignSpace``; ``ValueError`` naming the entry: an unknown or
    duplicated key, low >= high, fewer than two objectives, a bad workspace.
    """
    reader = _Space(source, robot)
    reader.mapping('', data, SPACE_KEYS, ('variables', 'objectives'))
    entries = data['variables']
    if not isinstance(entries, list) or not entries:
        reader.fail('variables', f'expected a non-empty list of {{key, low, high}}, got '
                    f'{entries!r}')
    seen = {}
    variables = tuple(reader.variable(k, entry, seen) for k, entry in enumerate(entries))
    objectives = reader.objectives(data['objectives'])
    workspace = reader.workspace(data['workspace']) if data.get('workspace') is not None \
        else None
    if workspace is None and 'worst_inverse_condition' in objectives:
        reader.fail('objectives', 'worst_inverse_condition needs a workspace')
    return DesignSpace(variables, workspace, objectives, source)


def load_space(path, robot):
    """Read and validate SPACE.yaml (``space_from_dict``) against the robot's YAML data."""
    data = read_yaml_file(path, 'design space')
    return space_from_dict(data, robot, source=str(path))
