"""
The one-point MultiDOFJointTrajectory writer (msg_adapters.cdr.SinglePointWriter), no DDS.

rclpy's deserializer is the oracle: every message written must deserialize
into the message built field by field from the same values (bit for bit,
hostile floats too), for frame ids and joint names of every length mod 8,
be as long as rclpy's own serialization of it, and read back through
``read_single_point`` (what dynamics_node reads on ``setpoint/point``).
"""

import struct

from devkit.hostile_floats import HOSTILE
from geometry_msgs.msg import Transform, Twist
from msg_adapters.cdr import read_single_point, SinglePointWriter
import numpy as np
import pytest
from rclpy.serialization import deserialize_message, serialize_message
from trajectory_msgs.msg import MultiDOFJointTrajectory, MultiDOFJointTrajectoryPoint
from upspru_dynamics.core.state import Column

RNG = np.random.default_rng(31)
NAMES = ['', 'b', 'ba', 'bas', 'base', 'base_', 'base_l', 'base_li', 'base_link', 'é', '基座']
STAMPS = [(0, 0), (17, 999_999_999), (-2 ** 31, 0), (2 ** 31 - 1, 2 ** 32 - 1)]
#: A point's values: the state's pose, twist and accel columns (19).
VALUES = Column.ACCEL.stop


def _bits(values):
    return struct.pack(f'<{len(values)}d', *values)


def _message(stamp, frame, joint, v):
    """Build the message of the same values field by field (rclpy's message classes)."""
    msg = MultiDOFJointTrajectory()
    msg.header.stamp.sec, msg.header.stamp.nanosec = stamp
    msg.header.frame_id, msg.joint_names = frame, [joint]
    pose, twist, accel = Transform(), Twist(), Twist()
    (pose.translation.x, pose.translation.y, pose.translation.z,
     pose.rotation.x, pose.rotation.y, pose.rotation.z, pose.rotation.w) = v[Column.POSE]
    for target, columns in ((twist, Column.TWIST), (accel, Column.ACCEL)):
        (target.linear.x, target.linear.y, target.linear.z,
         target.angular.x, target.angular.y, target.angular.z) = v[columns]
    msg.points = [MultiDOFJointTrajectoryPoint(transforms=[pose], velocities=[twist],
                                               accelerations=[accel])]
    return msg


def _values(msg):
    point = msg.points[0]
    t, tw, ac = point.transforms[0], point.velocities[0], point.accelerations[0]
    return [t.translation.x, t.translation.y, t.translation.z, t.rotation.x, t.rotation.y,
            t.rotation.z, t.rotation.w] + [
        getattr(getattr(m, part), axis) for m in (tw, ac) for part in ('linear', 'angular')
        for axis in 'xyz']


@pytest.mark.parametrize('frame', NAMES)
@pytest.mark.parametrize('joint', ['platform', 'p', 'abc', 'base_li', ''])
def test_written_point_is_what_rclpy_reads_and_serializes(frame, joint):
    writer = SinglePointWriter(frame, joint)
    for stamp in STAMPS:
        v = [float(x) for x in RNG.normal(size=VALUES)]
        data = writer.write(stamp, v[Column.POSE], v[Column.TWIST], v[Column.ACCEL])
        msg = deserialize_message(data, MultiDOFJointTrajectory)
        built = _message(stamp, frame, joint, v)
        assert msg == built
        assert len(data) == writer.size == len(serialize_message(built))
        assert (msg.header.stamp.sec, msg.header.stamp.nanosec) == stamp
        assert msg.points[0].time_from_start.sec == 0 == msg.points[0].time_from_start.nanosec
        got_stamp, got_frame, points, counts, values, tfs = read_single_point(data)
        assert (got_stamp, got_frame, points, counts) == (stamp, frame, 1, (1, 1, 1))
        assert tfs == (0, 0)
        assert _bits(values) == _bits(v)


def test_hostile_floats_pass_bit_for_bit():
    writer = SinglePointWriter('base')
    floats = list(HOSTILE)
    for k in range(0, len(floats), VALUES):
        v = (floats[k:k + VALUES] * VALUES)[:VALUES]
        data = writer.write((1, 2), v[Column.POSE], v[Column.TWIST], v[Column.ACCEL])
        assert _bits(_values(deserialize_message(data, MultiDOFJointTrajectory))) == _bits(v)
        assert _bits(read_single_point(data)[4]) == _bits(v)


def test_a_value_that_does_not_fit_is_refused_by_name():
    writer = SinglePointWriter('base')
    with pytest.raises(ValueError, match='MultiDOFJointTrajectory'):
        writer.write((2 ** 31, 0), [0.0] * 7, [0.0] * 6, [0.0] * 6)
    with pytest.raises(ValueError, match='MultiDOFJointTrajectory'):
        writer.write((0, 0), [0.0] * 6, [0.0] * 6, [0.0] * 6)
