"""
The payload's messages: efforts of a JointState by name, the estimate as InertiaStamped.

Conversions only (the estimate's decisions are ``logic.payload_estimate``'s).
"""


def joint_column(names, values, joint_names):
    """
    Return one column of a joint state (efforts, positions) in ``joint_names``' order, or None.

    ``names`` and ``values`` as ``read_joint_state`` gives them; None when
    the message carries no value for some joint (fewer values than names,
    or a joint absent). Non-finite values are returned as they are.
    """
    if len(values) != len(names):
        return None
    try:
        return [float(values[names.index(joint)]) for joint in joint_names]
    except ValueError:
        return None


def fill_inertia(msg, stamp, frame_id, mass, com, inertia):
    """
    Write a payload into a geometry_msgs/InertiaStamped.

    ``mass`` [kg], ``com`` (3,) [m], ``inertia`` (3, 3) about the COM
    [kg m^2], all in ``frame_id``; ``stamp`` a builtin_interfaces Time.
    """
    msg.header.stamp = stamp
    msg.header.frame_id = frame_id
    body = msg.inertia
    body.m = float(mass)
    body.com.x, body.com.y, body.com.z = (float(v) for v in com)
    body.ixx, body.ixy, body.ixz = (float(inertia[0][k]) for k in range(3))
    body.iyy, body.iyz, body.izz = float(inertia[1][1]), float(inertia[1][2]), \
        float(inertia[2][2])
    return msg
