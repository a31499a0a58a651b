"""
PlatformState: the platform's pose and its rates, one state or a batch.

All vectors are in the base frame {B}, SI units; the orientation is a unit
quaternion (x, y, z, w) as in ROS. The fields are views into one contiguous
array ``data`` of shape (31,) or (N, 31), so a state can be refilled in place
without allocating (the real-time path does this).
"""

import numpy as np

#: Field name -> (first column, width) in ``PlatformState.data``.
FIELDS = {
    'position': (0, 3),              # A0 [m]; x = y = 0 on this mechanism
    'orientation': (3, 4),           # quaternion (x, y, z, w)
    'linear_velocity': (7, 3),       # of A0 [m/s]
    'angular_velocity': (10, 3),     # [rad/s]
    'linear_acceleration': (13, 3),  # [m/s^2]
    'angular_acceleration': (16, 3),  # [rad/s^2]
    'linear_jerk': (19, 3),          # [m/s^3]
    'angular_jerk': (22, 3),         # [rad/s^3]
    'external_force': (25, 3),       # on the platform at its COM [N]
    'external_moment': (28, 3),      # [N m]
}
WIDTH = 31


class Column:
    """
    Named columns of ``PlatformState.data`` (the one place they are numbered).

    Scalars: ``X, Y, Z`` (position), ``QX, QY, QZ, QW`` (orientation), then
    per field a prefix and the axis: ``V`` linear velocity, ``W`` angular
    velocity, ``A`` linear acceleration, ``DW`` angular acceleration, ``J``
    linear jerk, ``DDW`` angular jerk, ``F`` external force, ``M`` external
    moment (``VZ``, ``WX``, ``DDWY``, ...). Slices: one per field, named as
    the field in capitals (``ORIENTATION``, ``ANGULAR_VELOCITY``, ...), and
    the contiguous pairs a message carries: ``POSE`` (position, orientation),
    ``TWIST``, ``ACCEL``, ``JERK`` (linear, angular) and ``WRENCH`` (force,
    moment).
    """


def _name_columns():
    prefixes = {'position': '', 'linear_velocity': 'V', 'angular_velocity': 'W',
                'linear_acceleration': 'A', 'angular_acceleration': 'DW',
                'linear_jerk': 'J', 'angular_jerk': 'DDW', 'external_force': 'F',
                'external_moment': 'M'}
    for name, (start, width) in FIELDS.items():
        setattr(Column, name.upper(), slice(start, start + width))
        if name == 'orientation':
            for k, axis in enumerate('XYZW'):
                setattr(Column, 'Q' + axis, start + k)
        else:
            for k, axis in enumerate('XYZ'):
                setattr(Column, prefixes[name] + axis, start + k)
    for pair, (first, last) in {'POSE': ('POSITION', 'ORIENTATION'),
                                'TWIST': ('LINEAR_VELOCITY', 'ANGULAR_VELOCITY'),
                                'ACCEL': ('LINEAR_ACCELERATION', 'ANGULAR_ACCELERATION'),
                                'JERK': ('LINEAR_JERK', 'ANGULAR_JERK'),
                                'WRENCH': ('EXTERNAL_FORCE', 'EXTERNAL_MOMENT')}.items():
        first, last = getattr(Column, first), getattr(Column, last)
        assert first.stop == last.start              # the two fields are adjacent
        setattr(Column, pair, slice(first.start, last.stop))


_name_columns()
#: Columns that must be zero: x and y of position, velocity, acceleration and jerk.
PLANAR_COLUMNS = np.array([Column.X, Column.Y, Column.VX, Column.VY, Column.AX, Column.AY,
                           Column.JX, Column.JY])
#: Task-space columns (z part, angular part) of velocity, acceleration and jerk.
TASK_COLUMNS = {
    'velocity': np.array([Column.VZ, Column.WX, Column.WY, Column.WZ]),
    'acceleration': np.array([Column.AZ, Column.DWX, Column.DWY, Column.DWZ]),
    'jerk': np.array([Column.JZ, Column.DDWX, Column.DDWY, Column.DDWZ]),
}


def field_of_column(column):
    """Name of the field that holds ``column`` of ``data`` (for error messages)."""
    for name, (start, width) in FIELDS.items():
        if start <= column < start + width:
            return f'{name}[{"xyzw"[column - start] if width == 4 else "xyz"[column - start]}]'
    raise IndexError(column)


class PlatformState:
    """
    Platform pose, twist, acceleration, jerk and external wrench.

    ``PlatformState(position=(0, 0, z), orientation=(qx, qy, qz, qw), ...)``:
    every field but ``position`` and ``orientation`` defaults to zero. Give
    arrays with a leading dimension N for a batch (shape (N, 3), orientation
    (N, 4)); a field of shape (3,) is broadcast over the batch.
    """

    __slots__ = ('data',)

    def __init__(self, position, orientation, **fields):
        unknown = set(fields) - set(FIELDS)
        if unknown:
            raise ValueError(f'PlatformState: unknown field(s) {sorted(unknown)}; '
                             f'known: {list(FIELDS)}')
        fields['position'] = position
        fields['orientation'] = orientation
        arrays = {}
        for name, value in fields.items():
            try:
                arrays[name] = np.asarray(value, dtype=float)
            except (TypeError, ValueError):
                raise ValueError(f'PlatformState: {name} is not numeric: {value!r}') from None
        batch = None
        for name, arr in arrays.items():
            width = FIELDS[name][1]
            if arr.ndim not in (1, 2) or arr.shape[-1] != width:
                raise ValueError(f'PlatformState: {name} must have shape ({width},) or '
                                 f'(N, {width}), got {arr.shape}')
            if arr.ndim == 2:
                if batch is not None and arr.shape[0] != batch[1]:
                    raise ValueError(f'PlatformState: {name} has {arr.shape[0]} rows but '
                                     f'{batch[0]} has {batch[1]}')
                batch = (name, arr.shape[0])
        shape = (WIDTH,) if batch is None else (batch[1], WIDTH)
        self.data = np.zeros(shape, order='F')     # a batch's columns are contiguous
        for name, arr in arrays.items():
            start, width = FIELDS[name]
            self.data[..., start:start + width] = arr

    @classmethod
    def from_array(cls, data):
        """Wrap an existing (31,) or (N, 31) float array without copying."""
        data = np.asarray(data, dtype=float)
        if data.shape[-1:] != (WIDTH,) or data.ndim not in (1, 2):
            raise ValueError(f'PlatformState data must have shape ({WIDTH},) or (N, {WIDTH}), '
                             f'got {data.shape}')
        obj = cls.__new__(cls)
        obj.data = data
        return obj

    @classmethod
    def zeros(cls, n=None):
        """Make a state at the origin with identity orientation (one, or a batch of n)."""
        obj = cls.from_array(np.zeros((WIDTH,) if n is None else (n, WIDTH)))
        obj.data[..., Column.QW] = 1.0
        return obj

    @property
    def batch_size(self):
        """N for a batch, None for one state."""
        return None if self.data.ndim == 1 else self.data.shape[0]

    def __len__(self):
        if self.data.ndim == 1:
            raise TypeError('a single PlatformState has no len(); batch_size is None')
        return self.data.shape[0]

    def __getitem__(self, index):
        """Row(s) of a batch, as a PlatformState (a copy)."""
        if self.data.ndim == 1:
            raise TypeError('a single PlatformState cannot be indexed')
        return PlatformState.from_array(self.data[index].copy())

    def copy(self):
        """Independent copy."""
        return PlatformState.from_array(self.data.copy())

    def __repr__(self):
        if self.data.ndim == 2:
            return f'PlatformState(batch of {self.data.shape[0]})'
        parts = ', '.join(f'{name}={np.round(getattr(self, name), 6).tolist()}'
                          for name in FIELDS if name in ('position', 'orientation')
                          or np.any(getattr(self, name)))
        return f'PlatformState({parts})'


def _field_property(name):
    start, width = FIELDS[name]

    def getter(self):
        return self.data[..., start:start + width]

    def setter(self, value):
        self.data[..., start:start + width] = value

    return property(getter, setter, doc=f'{name} (a view into data)')


for _name in FIELDS:
    setattr(PlatformState, _name, _field_property(_name))
