"""
Setpoint messages into a ``PlatformState.data`` row (31,), in place (columns: state.Column).

All in the base frame, SI units; orientation (x, y, z, w). Nothing is
checked here (the watchdog does that); the jerk columns are never written.
"""

from upspru_dynamics.core.state import Column
from upspru_dynamics.core.units import NS_PER_S

_POSITION, _ORIENTATION = Column.POSITION.start, Column.ORIENTATION.start
_TWIST, _ACCEL, _WRENCH = Column.TWIST, Column.ACCEL, Column.WRENCH
#: Pose, twist and accel are adjacent columns: ``setpoint_into`` writes them as one slice.
_POSE, _SETPOINT = Column.POSE, slice(Column.POSE.start, Column.ACCEL.stop)
if not (Column.POSE.stop == _TWIST.start and _TWIST.stop == _ACCEL.start):
    raise ImportError('setpoint_into needs pose, twist and accel in adjacent columns')


def stamp_ns(stamp):
    """builtin_interfaces/Time as integer nanoseconds."""
    return stamp.sec * NS_PER_S + stamp.nanosec


def set_stamp(stamp, value):
    """Copy ``value`` into ``stamp``: a builtin_interfaces/Time, integer ns or (sec, nanosec)."""
    if isinstance(value, int):
        stamp.sec, stamp.nanosec = divmod(value, NS_PER_S)
    elif type(value) is tuple:
        stamp.sec, stamp.nanosec = value
    else:
        stamp.sec, stamp.nanosec = value.sec, value.nanosec


def pose_into(msg, data):
    """PoseStamped: position of A0 [m] -> Column.POSITION, orientation -> Column.ORIENTATION."""
    p = msg.pose.position
    o = msg.pose.orientation
    k, j = _POSITION, _ORIENTATION
    data[k] = p.x
    data[k + 1] = p.y
    data[k + 2] = p.z
    data[j] = o.x
    data[j + 1] = o.y
    data[j + 2] = o.z
    data[j + 3] = o.w


def _pair_into(u, v, data, k):
    """Two geometry_msgs/Vector3 -> data[k:k + 3], data[k + 3:k + 6]."""
    data[k] = u.x
    data[k + 1] = u.y
    data[k + 2] = u.z
    data[k + 3] = v.x
    data[k + 4] = v.y
    data[k + 5] = v.z


def twist_into(msg, data):
    """TwistStamped: velocity of A0 [m/s], angular [rad/s] -> Column.TWIST."""
    _pair_into(msg.twist.linear, msg.twist.angular, data, _TWIST.start)


def accel_into(msg, data):
    """AccelStamped: acceleration of A0 [m/s^2], angular [rad/s^2] -> Column.ACCEL."""
    _pair_into(msg.accel.linear, msg.accel.angular, data, _ACCEL.start)


def wrench_into(msg, data):
    """WrenchStamped: external force [N], moment [N m] -> Column.WRENCH."""
    _pair_into(msg.wrench.force, msg.wrench.torque, data, _WRENCH.start)


def setpoint_into(pose, twist, accel, data):
    """
    Pose, twist and accel messages into ``data``; a twist or accel of None is zero.

    The same values as ``pose_into``, ``twist_into`` and ``accel_into``, written
    by one slice assignment (one numpy call instead of 19 item writes).
    """
    p = pose.pose
    q, o = p.position, p.orientation
    if twist is None or accel is None:
        data[_POSE] = (q.x, q.y, q.z, o.x, o.y, o.z, o.w)
        if twist is None:
            data[_TWIST] = 0.0
        else:
            twist_into(twist, data)
        if accel is None:
            data[_ACCEL] = 0.0
        else:
            accel_into(accel, data)
        return
    t, a = twist.twist, accel.accel
    v, w, u, e = t.linear, t.angular, a.linear, a.angular
    data[_SETPOINT] = (q.x, q.y, q.z, o.x, o.y, o.z, o.w, v.x, v.y, v.z, w.x, w.y, w.z,
                       u.x, u.y, u.z, e.x, e.y, e.z)


def fill_setpoint(row, pose, twist, accel):
    """
    Write a state row (its pose, twist and accel columns) into the three messages.

    The inverse of ``pose_into``, ``twist_into`` and ``accel_into``, for
    publishers of setpoints; headers are left to the caller.
    """
    p, o = pose.pose.position, pose.pose.orientation
    p.x, p.y, p.z, o.x, o.y, o.z, o.w = map(float, row[Column.POSE])
    v, w = twist.twist.linear, twist.twist.angular
    v.x, v.y, v.z, w.x, w.y, w.z = map(float, row[_TWIST])
    a, e = accel.accel.linear, accel.accel.angular
    a.x, a.y, a.z, e.x, e.y, e.z = map(float, row[_ACCEL])


def zero_twist(data):
    """Velocity and angular velocity to zero."""
    data[_TWIST] = 0.0


def zero_accel(data):
    """Acceleration and angular acceleration to zero."""
    data[_ACCEL] = 0.0
