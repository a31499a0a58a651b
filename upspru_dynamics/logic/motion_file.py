"""
Motions to play as setpoints (demo_setpoints), without ROS: the reference example or a CSV file.

A motion is ``(t, rows)``: ``t`` (N,) [s] strictly increasing from 0, and
``rows`` (N, 19) the first 19 columns of ``PlatformState.data`` (position,
quaternion, twist, accel: what ``msg_adapters.fill_setpoint`` writes).

- ``reference_motion(rate)``: the reference example (doc/model.md §8)
  sampled at ``rate`` [Hz].
- ``read_csv_motion(path)``: a setpoint CSV (doc/interface.md, CSV
  columns): a header naming the columns (``t`` and ``z, qx, qy, qz, qw``
  required; ``vz``, ``wx..wz``, ``az``, ``dwx..dwz`` and the other
  setpoint columns optional, 0 when absent), one row per setpoint,
  ``t`` strictly increasing. Problems raise ``ValueError`` naming the file
  and line.
- ``first_not_increasing(t)``: the index of the first time not greater
  than the one before (None: ``t`` is strictly increasing), for every
  reader of a time axis to name the offending row.
- ``back_and_forth(t, rows)``: the loop forth and back (on the way back
  velocities change sign, accelerations do not), with its times: the
  return leg takes the intervals of the way out in reverse; a cycle lasts
  twice the motion.
"""

from pathlib import Path

import numpy as np

from ..core.csv_table import read_table, read_values
from ..core.state import Column
from ..core.trajectory import reference_example

WIDTH = Column.ANGULAR_ACCELERATION.stop        # 19 columns: pose, twist, accel
REQUIRED = ('t', 'z', 'qx', 'qy', 'qz', 'qw')
#: Column names a setpoint CSV may carry (the lower-case ``Column`` names); those past the
#: accelerations (jerk, wrench) are read and not played.
KNOWN = ('t', 'z', 'qx', 'qy', 'qz', 'qw', 'vz', 'wx', 'wy', 'wz', 'az', 'dwx', 'dwy', 'dwz',
         'jz', 'ddwx', 'ddwy', 'ddwz', 'fx', 'fy', 'fz', 'mx', 'my', 'mz')


def reference_motion(rate):
    """Return (t, rows) of the reference example sampled at ``rate`` [Hz]."""
    times, states = reference_example().sample(rate)
    return np.asarray(times, dtype=float) - float(times[0]), states.data[:, :WIDTH].copy()


def read_csv_motion(path):
    """Return (t (N,) from 0 [s], rows (N, 19)) of a setpoint CSV; ValueError naming the line."""
    path = Path(path)
    header, header_line, rows, lines = read_table(path)
    if header is None:
        values = np.empty((0, 0))
    else:
        _check_header(path, header, header_line)
        values = read_values(path, header, rows, lines)      # ValueError (TableError)
    if not values.shape[0]:
        raise ValueError(f'{path}: no setpoints (a header row and at least one data row are '
                         'required)')
    col = {name: k for k, name in enumerate(header)}
    t = values[:, col['t']]
    k = first_not_increasing(t)
    if k is not None:
        raise ValueError(f'{path}: line {lines[k]}: t = {float(t[k])!r} is not greater than '
                         f'the previous t = {float(t[k - 1])!r}: the time axis must be strictly '
                         'increasing')
    rows = np.zeros((len(t), WIDTH))
    for name, k in col.items():
        column = getattr(Column, name.upper(), None) if name != 't' else None
        if column is not None and column < WIDTH:
            rows[:, column] = values[:, k]
    return t - t[0], rows


def first_not_increasing(t):
    """Return the index of the first time not greater than the one before, None if none."""
    step = np.diff(t)
    if np.any(step <= 0):
        return int(np.argmax(step <= 0)) + 1
    return None


def _check_header(path, header, line):
    seen = set()
    for name in header:
        if name in seen or name not in KNOWN:
            problem = 'duplicated column' if name in seen else (
                'unknown column (known: ' + ', '.join(KNOWN) + ')')
            raise ValueError(f'{path}: line {line}, column {name!r}: {problem}')
        seen.add(name)
    for name in REQUIRED:
        if name not in seen:
            raise ValueError(f'{path}: line {line}: missing required column {name!r}')


def back_and_forth(t, rows):
    """Return (times (M,) [s], rows (M, 19)) of one cycle forth and back; the next starts at 2T."""
    t = np.asarray(t, dtype=float)
    rows = np.asarray(rows, dtype=float)
    if len(t) < 3:
        return t.copy(), rows.copy()
    back = rows[::-1].copy()
    # time reversal: velocities change sign
    back[:, Column.LINEAR_VELOCITY.start:Column.ANGULAR_VELOCITY.stop] *= -1.0
    end = t[-1]
    return (np.concatenate([t, 2.0 * end - t[::-1][1:-1]]),
            np.concatenate([rows, back[1:-1]]))


def cycle_duration(t):
    """Return the duration [s] of one cycle of ``back_and_forth`` over times ``t``."""
    t = np.asarray(t, dtype=float)
    if len(t) < 3:
        return float(t[-1] - t[0]) + (float(t[1] - t[0]) if len(t) > 1 else 1.0)
    return 2.0 * float(t[-1] - t[0])


__all__ = ['back_and_forth', 'cycle_duration', 'first_not_increasing', 'read_csv_motion',
           'reference_motion', 'REQUIRED', 'WIDTH']
