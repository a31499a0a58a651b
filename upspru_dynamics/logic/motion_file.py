"""
Motions to play as setpoints (demo_setpoints), without ROS: the reference example or a CSV file.

A motion is ``(t, rows)``: ``t`` (N,) [s] strictly increasing from 0, and
``rows`` (N, 19) the first 19 columns of ``PlatformState.data`` (position,
quaternion, twist, accel: what ``msg_adapters.fill_setpoint`` writes).

- ``reference_motion(rate)``: the reference example (doc/model.md §8)
  sampled at ``rate`` [Hz].
- ``read_csv_motion(path)``: a setpoint CSV read by the tools' one reader
  (``core.csv_table.read_setpoints``) with only ``t`` and ``z, qx, qy,
  qz, qw`` required (the rates optional, 0 when absent), one row per
  setpoint, ``t`` strictly increasing. Problems raise ``ValueError``
  naming the file and line; jerk and wrench columns are read, not played.
- ``back_and_forth(t, rows)``: the loop forth and back (on the way back
  velocities change sign, accelerations do not), with its times: the
  return leg takes the intervals of the way out in reverse; a cycle lasts
  twice the motion.
"""

import numpy as np

from ..core.csv_table import POSE_REQUIRED, read_setpoints
from ..core.state import Column
from ..core.trajectory import reference_example

WIDTH = Column.ANGULAR_ACCELERATION.stop        # 19 columns: pose, twist, accel


def reference_motion(rate):
    """Return (t, rows) of the reference example sampled at ``rate`` [Hz]."""
    times, states = reference_example().sample(rate)
    return np.asarray(times, dtype=float) - float(times[0]), states.data[:, :WIDTH].copy()


def read_csv_motion(path):
    """Return (t (N,) from 0 [s], rows (N, 19)) of a setpoint CSV; ValueError naming the line."""
    t, data, _ = read_setpoints(path, required=POSE_REQUIRED)
    return t - t[0], data[:, :WIDTH].copy()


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


__all__ = ['back_and_forth', 'cycle_duration', 'read_csv_motion', 'reference_motion',
           'WIDTH']
