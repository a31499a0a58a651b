"""
The integration topics' messages <-> the core's arrays (doc/interface.md, "Integration topics").

- ``point_setpoint``: a serialized one-point MultiDOFJointTrajectory
  (``setpoint/point``) as the pose, twist and accel of a setpoint (objects
  with the attribute paths of PoseStamped, TwistStamped, AccelStamped), so it
  is served as a set is; read with struct (rclpy's deserialization of it costs
  about as much as the node's solve).
- ``trajectory_rows``: the points of a serialized platform trajectory
  (``cdr.read_multi_dof_trajectory``) as state rows (N, 31) and times [ns].
- ``joint_trajectory_bytes``: the actuators' trajectory, serialized.
- ``joint_positions``: a sensor_msgs/JointState matched by name to our joints
  (``joint_values``: the same of its fields, read serialized).
- ``fill_pose``, ``fill_twist``: a (measured) pose and twist into PoseStamped /
  TwistStamped; ``new_effort_command`` / ``fill_effort_command``: the efforts
  of a command as std_msgs/Float64MultiArray.

Structural problems (a wrong count, a missing name) raise ``ValueError``
saying what is wrong; values are judged by the node's watchdog, not here.
"""

from array import array
import math

import numpy as np
from std_msgs.msg import Float64MultiArray, MultiArrayDimension
from upspru_dynamics.core.state import Column

from . import cdr
from .setpoint import NS_PER_S, set_stamp

_POSE, _TWIST, _ACCEL = Column.POSE, Column.TWIST, Column.ACCEL    # a point's 19 values

ACTUATORS = 4


# ------------------------------------------------------------------ setpoint/point
class _Stamp:
    __slots__ = ('sec', 'nanosec')

    def __init__(self, sec, nanosec):
        self.sec, self.nanosec = sec, nanosec


class _Header:
    __slots__ = ('frame_id', 'stamp')

    def __init__(self, frame_id, stamp):
        self.frame_id, self.stamp = frame_id, stamp


class _Vector:
    """x, y, z (and w): what setpoint_into reads of a Vector3, Point or Quaternion."""

    __slots__ = ('x', 'y', 'z', 'w')

    def __init__(self, x, y, z, w=0.0):
        self.x, self.y, self.z, self.w = x, y, z, w


class _Pair:
    __slots__ = ('position', 'orientation', 'linear', 'angular')


class _Stamped:
    """A view with ``header`` and one payload attribute (``pose``, ``twist`` or ``accel``)."""

    __slots__ = ('header', 'pose', 'twist', 'accel')

    def __init__(self, header, **payload):
        self.header = header
        for name, value in payload.items():
            setattr(self, name, value)


def _pose(v):
    pair = _Pair()
    pair.position, pair.orientation = _Vector(v[0], v[1], v[2]), _Vector(v[3], v[4], v[5], v[6])
    return pair


def _twist(v, lo):
    pair = _Pair()
    pair.linear = _Vector(v[lo], v[lo + 1], v[lo + 2])
    pair.angular = _Vector(v[lo + 3], v[lo + 4], v[lo + 5])
    return pair


def point_time_ns(stamp, time_from_start):
    """Return a point's time [ns]: header.stamp + time_from_start, each (sec, nanosec)."""
    return (stamp[0] + time_from_start[0]) * NS_PER_S + stamp[1] + time_from_start[1]


class PointError(ValueError):
    """A setpoint/point that is not one; ``stamp``: its time as far as it could be read."""

    def __init__(self, reason, stamp):
        super().__init__(reason)
        self.stamp = stamp


def point_parts(buffer):
    """
    (pose, twist, accel) of a serialized single-point MultiDOFJointTrajectory, as parts.

    Each part as ``cdr_setpoint.read_pose_stamped`` gives it: ``(stamp_ns,
    (sec, nanosec), frame_id, values)``, all three with the trajectory's
    frame_id and the time header.stamp + the point's time_from_start; values
    7 floats (Column.POSE order) or 6 (Column.TWIST / ACCEL); twist / accel
    None for an empty list (zero). ``PointError`` if the message does not
    hold exactly one point with one transform and at most one velocity and
    acceleration, if that time is before 0, or if the bytes are no such message.
    """
    try:
        stamp, frame_id, points, counts, values, tfs = cdr.read_single_point(buffer)
    except cdr.CdrError as exc:
        raise PointError(f'setpoint/point: {exc}', _Stamp(0, 0)) from None
    time_ns = point_time_ns(stamp, tfs)
    when = divmod(max(time_ns, 0), NS_PER_S)
    try:
        if points != 1:
            raise ValueError(f'setpoint/point has {points} points; exactly 1 allowed')
        _check_point_lists(*counts, 'setpoint/point')
        if time_ns < 0:
            raise ValueError(f'setpoint/point time {time_ns / NS_PER_S:.9g} s '
                             '(header.stamp + time_from_start) is before 0')
    except ValueError as exc:
        raise PointError(str(exc), _Stamp(*when)) from None
    values = tuple(values)
    return ((time_ns, when, frame_id, values[_POSE]),
            (time_ns, when, frame_id, values[_TWIST]) if counts[1] else None,
            (time_ns, when, frame_id, values[_ACCEL]) if counts[2] else None)


def point_setpoint(buffer):
    """
    (pose, twist, accel) of a serialized single-point MultiDOFJointTrajectory.

    Objects with the attribute paths of PoseStamped, TwistStamped and
    AccelStamped (twist / accel None: an empty list, zero), sharing one header:
    ``frame_id`` the trajectory's, ``stamp`` its header.stamp + the point's
    time_from_start. ``PointError`` as ``point_parts``.
    """
    pose, twist, accel = point_parts(buffer)
    _, when, frame_id, values = pose
    header = _Header(frame_id, _Stamp(*when))
    return (_Stamped(header, pose=_pose(values)),
            _Stamped(header, twist=_twist(twist[3], 0)) if twist else None,
            _Stamped(header, accel=_twist(accel[3], 0)) if accel else None)


def _check_point_lists(transforms, velocities, accelerations, where):
    if transforms != 1:
        raise ValueError(f'{where} has {transforms} transforms; exactly 1 (the platform) '
                         'allowed')
    if velocities > 1:
        raise ValueError(f'{where} has {velocities} velocities; 0 (zero) or 1 allowed')
    if accelerations > 1:
        raise ValueError(f'{where} has {accelerations} accelerations; 0 (zero) or 1 allowed')


# ------------------------------------------------------------- trajectory/platform
class PlatformTrajectory:
    """
    A platform trajectory as the core's rows.

    ``stamp`` (sec, nanosec) and ``frame_id`` of its header; ``rows`` (N, 31)
    state rows (pose, twist, accel; jerk and wrench 0); ``time_from_start``
    (N, 2) sec, nanosec, as received; ``times_ns`` (N,) int64 of it.
    """

    __slots__ = ('stamp', 'frame_id', 'rows', 'time_from_start', 'times_ns')

    def __len__(self):
        return self.rows.shape[0]


def trajectory_rows(buffer):
    """
    Read a serialized MultiDOFJointTrajectory into a ``PlatformTrajectory``.

    ValueError naming the point for a point that is not one transform with at
    most one velocity and acceleration, or for bytes that are no such message.
    """
    points = cdr.read_multi_dof_trajectory(buffer)
    counts = points.counts
    bad = (counts[:, 0] != 1) | (counts[:, 1] > 1) | (counts[:, 2] > 1)
    if bad.any():
        k = int(np.argmax(bad))
        _check_point_lists(*counts[k].tolist(), f'point {k}')
    out = PlatformTrajectory()
    out.stamp, out.frame_id = points.stamp, points.frame_id
    out.rows = np.zeros((len(points), 31))
    out.rows[:, :19] = points.values
    out.time_from_start = points.time_from_start
    out.times_ns = points.time_from_start[:, 0] * NS_PER_S + points.time_from_start[:, 1]
    return out


def joint_trajectory_bytes(stamp, joint_names, solution, effort, time_from_start):
    """
    Serialize the JointTrajectory of a batch solution: q, qd, qdd and ``effort`` per point.

    ``stamp`` (sec, nanosec) and ``time_from_start`` (N, 2) are copied.
    """
    return cdr.write_joint_trajectory(stamp, '', joint_names,
                                      (solution.q, solution.qd, solution.qdd, effort),
                                      time_from_start)


# ------------------------------------------------------------------- joint_states
def joint_positions(msg, joint_names):
    """
    (q (4,), qd (4,) or None) of our ``joint_names`` in a JointState; other names ignored.

    ValueError saying what is wrong: a name missing or repeated, position (or a
    non-empty velocity) of another length than name, a non-finite value.
    """
    return joint_values(list(msg.name), msg.position, msg.velocity, joint_names)


def joint_values(names, position, velocity, joint_names):
    """
    ``joint_positions`` of a JointState's ``names``, ``position`` and ``velocity``.

    As ``msg_adapters.read_joint_state`` gives them (serialized joint_states).
    """
    if len(position) != len(names):
        raise ValueError(f'joint_states has {len(names)} names but {len(position)} positions')
    if len(velocity) not in (0, len(names)):
        raise ValueError(f'joint_states has {len(names)} names but {len(velocity)} velocities '
                         '(0 or one per name allowed)')
    index = []
    for joint in joint_names:
        count = names.count(joint)
        if count != 1:
            raise ValueError(f"joint_states {'lacks' if count == 0 else 'repeats'} joint "
                             f"'{joint}'" + (f' ({count} times)' if count else ''))
        index.append(names.index(joint))
    q = [position[i] for i in index]
    qd = [velocity[i] for i in index] if len(velocity) else None
    for what, values in (('position', q), ('velocity', qd or ())):
        for joint, value in zip(joint_names, values):
            if not math.isfinite(value):
                raise ValueError(f"joint_states {what} of '{joint}' is {value}")
    return np.array(q), (None if qd is None else np.array(qd))


def fill_pose(msg, stamp, frame_id, position, orientation):
    """
    Write a pose into a PoseStamped: ``position`` (3) [m], ``orientation`` (x, y, z, w).

    ``stamp``: a builtin_interfaces/Time, or (sec, nanosec). The one filler of
    a PoseStamped (the measured pose; the plant's is written as bytes by
    ``cdr_setpoint.PoseStampedWriter``, tested against this).
    """
    set_stamp(msg.header.stamp, stamp)
    msg.header.frame_id = frame_id
    p, o = msg.pose.position, msg.pose.orientation
    p.x, p.y, p.z = (float(v) for v in position)
    o.x, o.y, o.z, o.w = (float(v) for v in orientation)


def fill_twist(msg, stamp, frame_id, linear, angular):
    """Write a measured twist into a TwistStamped (stamp as ``fill_pose``'s)."""
    set_stamp(msg.header.stamp, stamp)
    msg.header.frame_id = frame_id
    v, w = msg.twist.linear, msg.twist.angular
    v.x, v.y, v.z = (float(x) for x in linear)
    w.x, w.y, w.z = (float(x) for x in angular)


# ---------------------------------------------------------- actuator/effort_command
def new_effort_command():
    """Make the Float64MultiArray of ``actuator/effort_command``: 4 efforts, one dimension."""
    msg = Float64MultiArray()
    msg.layout.dim = [MultiArrayDimension(label='actuator', size=ACTUATORS, stride=ACTUATORS)]
    msg.data = array('d', bytes(8 * ACTUATORS))
    return msg


def fill_effort_command(msg, effort):
    """Copy a command's 4 efforts ((4,) array or sequence; a scalar: all 4) into ``msg``."""
    data = msg.data
    if isinstance(effort, (int, float)):
        data[0] = data[1] = data[2] = data[3] = float(effort)
    else:
        data[0], data[1], data[2], data[3] = (
            effort.tolist() if isinstance(effort, np.ndarray) else effort)


__all__ = ['joint_positions', 'joint_values', 'joint_trajectory_bytes', 'fill_effort_command',
           'fill_pose', 'fill_twist', 'new_effort_command', 'PlatformTrajectory', 'point_parts',
           'point_setpoint', 'point_time_ns', 'PointError', 'trajectory_rows']
