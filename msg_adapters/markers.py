"""
The robot as visualization_msgs/MarkerArray for RViz (``robot_markers``, ``sim/robot_markers``).

``robot_markers(b, A, orientation, level, text, stamp, frame_id)`` builds
the whole array from the joint centres (``core.geometry.joint_centres``:
``b`` (4, 3) on the base, ``A`` (4, 3) on the platform, rows limb 0..3, in
``frame_id``), the platform's quaternion (x, y, z, w), a level (0 OK,
1 WARN, 2 ERROR) and a text. ``new_robot_markers(frame_id)`` and
``fill_robot_markers(array, ...)`` do the same into one preallocated array
(the nodes); ``robot_marker_array`` is the one-call form. For a bag
written with ``rosbags`` (``analysis.bags``), ``robot_markers(typestore,
model, pose, stamp_ns, frame_id)`` takes the model and a rosbags
PoseStamped of the platform and returns the rosbags MarkerArray (the
rclpy message serialized, then read by the typestore). Marker namespace
``NAMESPACE`` ('upspru'), ids stable from message to message:

| id | type | what |
|---|---|---|
| 0 | CYLINDER | the base: a flat disc through b_1..b_3, axis z |
| 1 | CYLINDER | the platform: a flat disc at A_0, axis the platform's z |
| 2..5 | CYLINDER | limb i from b_i to A_i (midpoint; z turned onto b_i -> A_i; length) |
| 6..9 | SPHERE | base joint centres b_0..b_3 |
| 10..13 | SPHERE | platform joint centres A_0..A_3 |
| 14 | TEXT_VIEW_FACING | ``text`` above A_0 |

Colours by level: OK green, WARN yellow, ERROR red (``LEVEL_COLOURS``);
base and platform half transparent. Conversions only: the geometry is the core's.
"""

import math

from visualization_msgs.msg import Marker, MarkerArray

from .setpoint import set_stamp

NAMESPACE = 'upspru'
BASE_ID, PLATFORM_ID = 0, 1
LIMB_IDS = (2, 3, 4, 5)
BASE_JOINT_IDS = (6, 7, 8, 9)
PLATFORM_JOINT_IDS = (10, 11, 12, 13)
TEXT_ID = 14
#: (r, g, b) of OK, WARN, ERROR.
LEVEL_COLOURS = {0: (0.1, 0.8, 0.1), 1: (1.0, 0.85, 0.0), 2: (1.0, 0.1, 0.1)}
UNKNOWN_COLOUR = (0.6, 0.6, 0.6)
LIMB_DIAMETER = 0.02         # [m]
JOINT_DIAMETER = 0.03        # [m]
DISC_THICKNESS = 0.01        # [m]
TEXT_HEIGHT = 0.03           # [m]
TEXT_OFFSET = 0.12           # [m] above A_0


def z_onto(d):
    """Return the unit quaternion (x, y, z, w) of the shortest rotation of z onto unit ``d``."""
    dx, dy, dz = d
    w = 1.0 + dz
    if w < 1e-12:                           # d = -z: half a turn about x
        return 1.0, 0.0, 0.0, 0.0
    n = math.sqrt(dx * dx + dy * dy + w * w)
    return -dy / n, dx / n, 0.0, w / n


def _marker(frame_id, marker_id, kind):
    m = Marker()
    m.header.frame_id = frame_id
    m.ns = NAMESPACE
    m.id = marker_id
    m.type = kind
    m.action = Marker.ADD
    m.pose.orientation.w = 1.0
    m.color.a = 1.0
    return m


def new_robot_markers(frame_id='base'):
    """Make the MarkerArray (15 markers, ids and types set) to refill in place."""
    markers = [_marker(frame_id, BASE_ID, Marker.CYLINDER),
               _marker(frame_id, PLATFORM_ID, Marker.CYLINDER)]
    markers += [_marker(frame_id, i, Marker.CYLINDER) for i in LIMB_IDS]
    markers += [_marker(frame_id, i, Marker.SPHERE) for i in BASE_JOINT_IDS + PLATFORM_JOINT_IDS]
    markers.append(_marker(frame_id, TEXT_ID, Marker.TEXT_VIEW_FACING))
    for m in markers[2:6]:
        m.scale.x = m.scale.y = LIMB_DIAMETER
    for m in markers[6:14]:
        m.scale.x = m.scale.y = m.scale.z = JOINT_DIAMETER
    markers[TEXT_ID].scale.z = TEXT_HEIGHT
    return MarkerArray(markers=markers)


def _set_point(point, xyz):
    point.x, point.y, point.z = (float(v) for v in xyz)


def _set_quat(quat, xyzw):
    quat.x, quat.y, quat.z, quat.w = (float(v) for v in xyzw)


def fill_robot_markers(array, b, A, orientation, level, text, stamp=None):
    """
    Refill ``array`` (from ``new_robot_markers``) in place; return it.

    ``b``, ``A``: (4, 3) joint centres [m] (sequences or arrays);
    ``orientation``: the platform's quaternion (x, y, z, w); ``level``: 0, 1,
    2 (its colour); ``text``: the TEXT marker's; ``stamp``: every header's
    (builtin_interfaces/Time or int nanoseconds; None: left as it was).
    """
    b = [[float(v) for v in row] for row in b]
    A = [[float(v) for v in row] for row in A]
    markers = array.markers
    r, g, bl = LEVEL_COLOURS.get(level, UNKNOWN_COLOUR)
    for m in markers:
        if stamp is not None:
            set_stamp(m.header.stamp, stamp)
        m.color.r, m.color.g, m.color.b = r, g, bl
        m.color.a = 1.0
    base, platform = markers[BASE_ID], markers[PLATFORM_ID]
    outer = b[1:]
    _set_point(base.pose.position, [sum(p[k] for p in outer) / 3.0 for k in range(3)])
    base_radius = max(math.hypot(p[0], p[1]) for p in outer) + JOINT_DIAMETER
    base.scale.x = base.scale.y = 2.0 * base_radius
    base.scale.z = DISC_THICKNESS
    base.color.a = 0.5
    a0 = A[0]
    _set_point(platform.pose.position, a0)
    _set_quat(platform.pose.orientation, orientation)
    radius = max(math.dist(p, a0) for p in A[1:]) + JOINT_DIAMETER
    platform.scale.x = platform.scale.y = 2.0 * radius
    platform.scale.z = DISC_THICKNESS
    platform.color.a = 0.5
    for i, marker_id in enumerate(LIMB_IDS):
        m = markers[marker_id]
        d = [A[i][k] - b[i][k] for k in range(3)]
        length = math.sqrt(d[0] * d[0] + d[1] * d[1] + d[2] * d[2])
        _set_point(m.pose.position, [0.5 * (A[i][k] + b[i][k]) for k in range(3)])
        _set_quat(m.pose.orientation, z_onto([v / length for v in d]) if length > 0.0
                  else (0.0, 0.0, 0.0, 1.0))
        m.scale.z = length
    for i, marker_id in enumerate(BASE_JOINT_IDS):
        _set_point(markers[marker_id].pose.position, b[i])
    for i, marker_id in enumerate(PLATFORM_JOINT_IDS):
        _set_point(markers[marker_id].pose.position, A[i])
    label = markers[TEXT_ID]
    _set_point(label.pose.position, (a0[0], a0[1], a0[2] + TEXT_OFFSET))
    label.text = str(text)
    return array


def robot_marker_array(b, A, orientation, level, text, stamp=None, frame_id='base'):
    """Build a new MarkerArray of the robot (see ``fill_robot_markers``)."""
    return fill_robot_markers(new_robot_markers(frame_id), b, A, orientation, level, text,
                              stamp)


def robot_markers(typestore, model, pose, stamp_ns, frame_id='base', level=0, text=''):
    """
    Return the rosbags MarkerArray of ``model`` at ``pose`` (a rosbags PoseStamped).

    ``typestore``: the ``rosbags`` type store the bag is written with;
    ``stamp_ns``: every header's stamp [ns]; ``level``, ``text`` as
    ``fill_robot_markers`` (default OK, no text).
    """
    from rclpy.serialization import serialize_message
    from upspru_dynamics.core.geometry import joint_centres
    p, o = pose.pose.position, pose.pose.orientation
    orientation = (o.x, o.y, o.z, o.w)
    b, A = joint_centres(model, (p.x, p.y, p.z), orientation)
    msg = robot_marker_array(b, A, orientation, level, text, int(stamp_ns), frame_id)
    return typestore.deserialize_cdr(serialize_message(msg), 'visualization_msgs/msg/MarkerArray')


__all__ = ['BASE_ID', 'BASE_JOINT_IDS', 'fill_robot_markers', 'LEVEL_COLOURS', 'LIMB_IDS',
           'NAMESPACE', 'new_robot_markers', 'PLATFORM_ID', 'PLATFORM_JOINT_IDS',
           'robot_marker_array', 'robot_markers', 'TEXT_ID', 'z_onto']
