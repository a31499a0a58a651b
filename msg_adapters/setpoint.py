"""
Setpoint messages into a ``PlatformState.data`` row (31,), in place (layout: state.FIELDS).

All in the base frame, SI units; orientation (x, y, z, w). Nothing is
checked here (the watchdog does that); the jerk columns are never written.
"""

NS_PER_S = 1_000_000_000


def stamp_ns(stamp):
    """builtin_interfaces/Time as integer nanoseconds."""
    return stamp.sec * NS_PER_S + stamp.nanosec


def pose_into(msg, data):
    """PoseStamped: position of A0 [m] -> data[0:3], orientation -> data[3:7]."""
    p = msg.pose.position
    o = msg.pose.orientation
    data[0] = p.x
    data[1] = p.y
    data[2] = p.z
    data[3] = o.x
    data[4] = o.y
    data[5] = o.z
    data[6] = o.w


def _pair_into(u, v, data, k):
    """Two geometry_msgs/Vector3 -> data[k:k + 3], data[k + 3:k + 6]."""
    data[k] = u.x
    data[k + 1] = u.y
    data[k + 2] = u.z
    data[k + 3] = v.x
    data[k + 4] = v.y
    data[k + 5] = v.z


def twist_into(msg, data):
    """TwistStamped: velocity of A0 [m/s] -> data[7:10], angular [rad/s] -> data[10:13]."""
    _pair_into(msg.twist.linear, msg.twist.angular, data, 7)


def accel_into(msg, data):
    """AccelStamped: acceleration of A0 [m/s^2] -> data[13:16], angular -> data[16:19]."""
    _pair_into(msg.accel.linear, msg.accel.angular, data, 13)


def wrench_into(msg, data):
    """WrenchStamped: external force [N] -> data[25:28], moment [N m] -> data[28:31]."""
    _pair_into(msg.wrench.force, msg.wrench.torque, data, 25)


def setpoint_into(pose, twist, accel, data):
    """Pose, twist and accel messages into ``data``; a twist or accel of None is zero."""
    pose_into(pose, data)
    if twist is None:
        zero_twist(data)
    else:
        twist_into(twist, data)
    if accel is None:
        zero_accel(data)
    else:
        accel_into(accel, data)


def fill_setpoint(row, pose, twist, accel):
    """
    Write a state row (its pose, twist and accel columns) into the three messages.

    The inverse of ``pose_into``, ``twist_into`` and ``accel_into``, for
    publishers of setpoints; headers are left to the caller.
    """
    r = [float(v) for v in row[:19]]
    p, o = pose.pose.position, pose.pose.orientation
    p.x, p.y, p.z, o.x, o.y, o.z, o.w = r[0:7]
    v, w = twist.twist.linear, twist.twist.angular
    v.x, v.y, v.z, w.x, w.y, w.z = r[7:13]
    a, e = accel.accel.linear, accel.accel.angular
    a.x, a.y, a.z, e.x, e.y, e.z = r[13:19]


def zero_twist(data):
    """Velocity and angular velocity to zero."""
    data[7:13] = 0.0


def zero_accel(data):
    """Acceleration and angular acceleration to zero."""
    data[13:19] = 0.0
