"""
The integration topics' adapters (msg_adapters.cdr, msg_adapters.trajectory), no DDS.

The CDR codec is checked against rclpy's own serializer both ways, over
points of every shape, header strings of every length mod 4 and truncated or
corrupted bytes (which must raise ``CdrError``, nothing else).
"""

import math

from geometry_msgs.msg import Transform, Twist
from msg_adapters import cdr, setpoint_into
from msg_adapters import trajectory as adapt
import numpy as np
import pytest
from rclpy.serialization import deserialize_message, serialize_message
from sensor_msgs.msg import JointState
from trajectory_msgs.msg import JointTrajectory, MultiDOFJointTrajectory, \
    MultiDOFJointTrajectoryPoint
from upspru_dynamics.core.state import Column, WIDTH

RNG = np.random.default_rng(11)
JOINTS = ['act0', 'act1', 'act2', 'act3']


def multi_dof(shapes, frame='base', names=('platform',), values=None):
    """Make a MultiDOFJointTrajectory; point k has shapes[k] = (transforms, twists, accels)."""
    msg = MultiDOFJointTrajectory()
    msg.header.frame_id = frame
    msg.header.stamp.sec, msg.header.stamp.nanosec = 17, 999_999_999
    msg.joint_names = list(names)
    values = RNG.normal(size=(len(shapes), Column.ACCEL.stop)) if values is None else values
    for k, (nt, nv, na) in enumerate(shapes):
        point = MultiDOFJointTrajectoryPoint()
        v = values[k].tolist()
        for j in range(nt):
            t = Transform()
            t.translation.x, t.translation.y, t.translation.z = (x + j for x in
                                                                 v[Column.POSITION])
            t.rotation.x, t.rotation.y, t.rotation.z, t.rotation.w = (x + j for x in
                                                                      v[Column.ORIENTATION])
            point.transforms.append(t)
        for attr, lo, count in (('velocities', Column.TWIST.start, nv),
                                ('accelerations', Column.ACCEL.start, na)):
            for j in range(count):
                w = Twist()
                w.linear.x, w.linear.y, w.linear.z = (x + j for x in v[lo:lo + 3])
                w.angular.x, w.angular.y, w.angular.z = (x + j for x in v[lo + 3:lo + 6])
                getattr(point, attr).append(w)
        point.time_from_start.sec = k - 2
        point.time_from_start.nanosec = (k * 7919) % 1_000_000_000
        msg.points.append(point)
    return msg


def expected_values(msg):
    out = np.zeros((len(msg.points), Column.ACCEL.stop))
    for k, p in enumerate(msg.points):
        if p.transforms:
            t = p.transforms[0]
            out[k, Column.POSE] = [t.translation.x, t.translation.y, t.translation.z,
                                   t.rotation.x, t.rotation.y, t.rotation.z, t.rotation.w]
        for lo, items in ((Column.TWIST.start, p.velocities),
                          (Column.ACCEL.start, p.accelerations)):
            if items:
                w = items[0]
                out[k, lo:lo + 6] = [w.linear.x, w.linear.y, w.linear.z, w.angular.x,
                                     w.angular.y, w.angular.z]
    return out


SHAPES = [
    [(1, 1, 1)] * 6, [(1, 0, 0)] * 5, [(1, 1, 0), (1, 0, 1)] * 3, [(2, 1, 1)] + [(1, 1, 1)] * 4,
    [(0, 0, 0)] * 3, [(1, 2, 3), (1, 1, 1), (1, 1, 1), (3, 0, 0), (1, 1, 1)], [(1, 1, 1)], [],
]


@pytest.mark.parametrize('shapes', SHAPES)
@pytest.mark.parametrize('frame', ['', 'b', 'ba', 'bas', 'base'])
def test_read_matches_rclpy(shapes, frame):
    msg = multi_dof(shapes, frame=frame, names=['p' * len(frame)] if frame else [])
    points = cdr.read_multi_dof_trajectory(serialize_message(msg))
    assert points.stamp == (17, 999_999_999) and points.frame_id == frame
    assert points.joint_names == list(msg.joint_names)
    assert len(points) == len(shapes)
    np.testing.assert_array_equal(points.counts, np.array(shapes, dtype=int).reshape(-1, 3))
    np.testing.assert_array_equal(points.values, expected_values(msg))
    np.testing.assert_array_equal(points.time_from_start, [
        (p.time_from_start.sec, p.time_from_start.nanosec) for p in msg.points] or
        np.zeros((0, 2)))


@pytest.mark.parametrize('n', [0, 1, 2, 9])
@pytest.mark.parametrize('frame, names', [('', JOINTS), ('x', ['a', 'bb', 'ccc', 'dddd']),
                                          ('xyz', ['joint_number_0', 'j1', 'j2', 'j3'])])
def test_write_matches_rclpy(n, frame, names):
    columns = [RNG.normal(size=(n, 4)) for _ in range(4)]
    tfs = np.stack([np.arange(n) - 1, (np.arange(n) * 104729) % 1_000_000_000], axis=1)
    msg = deserialize_message(cdr.write_joint_trajectory((-3, 4_000_000_000), frame, names,
                                                         columns, tfs), JointTrajectory)
    assert (msg.header.stamp.sec, msg.header.stamp.nanosec) == (-3, 4_000_000_000)
    assert msg.header.frame_id == frame and list(msg.joint_names) == names
    assert len(msg.points) == n
    for k, point in enumerate(msg.points):
        for field, column in zip(('positions', 'velocities', 'accelerations', 'effort'), columns):
            np.testing.assert_array_equal(getattr(point, field), column[k])
        assert (point.time_from_start.sec, point.time_from_start.nanosec) == tuple(tfs[k])


def test_corrupt_bytes_raise_cdr_error_only():
    data = serialize_message(multi_dof([(1, 1, 1), (1, 0, 1), (1, 1, 1), (1, 1, 1)]))
    for cut in range(len(data)):
        try:
            cdr.read_multi_dof_trajectory(data[:cut])
        except cdr.CdrError:
            pass
    for _ in range(300):
        noisy = bytearray(data)
        for i in RNG.integers(4, len(data), size=3):
            noisy[i] = int(RNG.integers(256))
        try:
            cdr.read_multi_dof_trajectory(bytes(noisy))
        except cdr.CdrError:
            pass
    with pytest.raises(cdr.CdrError, match='little-endian'):
        cdr.read_multi_dof_trajectory(b'\x00\x00\x00\x00' + data[4:])
    # A point count far beyond the bytes is refused before anything is allocated for it.
    empty = serialize_message(multi_dof([]))
    huge = empty[:-4] + (10 ** 9).to_bytes(4, 'little')
    with pytest.raises(cdr.CdrError, match='more elements than bytes'):
        cdr.read_multi_dof_trajectory(huge)


def test_trajectory_rows_and_structure_reasons():
    msg = multi_dof([(1, 1, 1), (1, 0, 0)])
    traj = adapt.trajectory_rows(serialize_message(msg))
    assert traj.rows.shape == (2, WIDTH) and not traj.rows[:, Column.JERK.start:].any()
    np.testing.assert_array_equal(traj.rows[:, :Column.ACCEL.stop], expected_values(msg))
    assert traj.times_ns.tolist() == [-2_000_000_000, -1_000_000_000 + 7919]
    for shapes, reason in (([(1, 1, 1), (0, 1, 1)], 'point 1 has 0 transforms'),
                           ([(2, 1, 1)], 'point 0 has 2 transforms'),
                           ([(1, 1, 1), (1, 1, 1), (1, 2, 1)], 'point 2 has 2 velocities'),
                           ([(1, 1, 4)], 'point 0 has 4 accelerations')):
        with pytest.raises(ValueError, match=reason):
            adapt.trajectory_rows(serialize_message(multi_dof(shapes)))


def test_point_setpoint_views():
    msg = multi_dof([(1, 1, 1)], frame='bas')
    msg.header.stamp.sec, msg.header.stamp.nanosec = 10, 600_000_000
    msg.points[0].time_from_start.sec, msg.points[0].time_from_start.nanosec = 1, 500_000_000
    pose, twist, accel = adapt.point_setpoint(serialize_message(msg))
    assert (pose.header.stamp.sec, pose.header.stamp.nanosec) == (12, 100_000_000)
    assert pose.header.frame_id == twist.header.frame_id == accel.header.frame_id == 'bas'
    row = np.zeros(WIDTH)
    setpoint_into(pose, twist, accel, row)
    np.testing.assert_array_equal(row[:Column.ACCEL.stop], expected_values(msg)[0])
    pose, twist, accel = adapt.point_setpoint(serialize_message(multi_dof([(1, 0, 0)])))
    assert twist is None and accel is None
    for names in ([], ['a'], ['ab', 'abcde', 'abc']):          # every string phase
        msg = multi_dof([(1, 1, 0)], names=names)
        pose, twist, accel = adapt.point_setpoint(serialize_message(msg))
        setpoint_into(pose, twist, accel, row)
        np.testing.assert_array_equal(row[:Column.ACCEL.stop], expected_values(msg)[0])
    for shapes, reason in (([], 'has 0 points'), ([(1, 1, 1)] * 2, 'has 2 points'),
                           ([(0, 1, 1)], '0 transforms'), ([(1, 2, 0)], '2 velocities'),
                           ([(2, 0, 0)], '2 transforms'), ([(1, 0, 3)], '3 accelerations')):
        with pytest.raises(adapt.PointError, match=reason) as err:
            adapt.point_setpoint(serialize_message(multi_dof(shapes)))
        assert (err.value.stamp.sec, err.value.stamp.nanosec) == \
            ((15 if shapes else 17), 999_999_999)
    early = multi_dof([(1, 1, 1)])
    early.header.stamp.sec = 0
    early.points[0].time_from_start.sec = -1
    with pytest.raises(adapt.PointError, match='before 0'):
        adapt.point_setpoint(serialize_message(early))
    data = serialize_message(multi_dof([(1, 1, 1)]))
    for cut in range(len(data) - 1):
        with pytest.raises(adapt.PointError):
            adapt.point_setpoint(data[:cut])


def joint_state(names, position, velocity=()):
    return JointState(name=names, position=[float(v) for v in position],
                      velocity=[float(v) for v in velocity])


def test_joint_positions_by_name():
    msg = joint_state(['x', 'act3', 'act1', 'act0', 'act2'], [9, 3, 1, 0, 2],
                      [-9, -3, -1, -0.5, -2])
    q, qd = adapt.joint_positions(msg, JOINTS)
    assert q.tolist() == [0, 1, 2, 3] and qd.tolist() == [-0.5, -1, -2, -3]
    q, qd = adapt.joint_positions(joint_state(JOINTS, [0, 1, 2, 3]), JOINTS)
    assert qd is None
    q, _ = adapt.joint_positions(joint_state(JOINTS + ['x'], [0, 1, 2, 3, math.nan]), JOINTS)
    assert q.tolist() == [0, 1, 2, 3]                  # another joint's NaN is ignored
    for msg, reason in (
            (joint_state(['act0', 'act1', 'act2'], [0, 1, 2]), "lacks joint 'act3'"),
            (joint_state(JOINTS + ['act0'], [0, 1, 2, 3, 4]), "repeats joint 'act0'"),
            (joint_state(JOINTS, [0, 1, 2]), '4 names but 3 positions'),
            (joint_state(JOINTS, [0, 1, 2, 3], [0]), '4 names but 1 velocities'),
            (joint_state(JOINTS, [0, math.inf, 2, 3]), "position of 'act1' is inf"),
            (joint_state(JOINTS, [0, 1, 2, 3], [0, 0, math.nan, 0]),
             "velocity of 'act2' is nan")):
        with pytest.raises(ValueError, match=reason):
            adapt.joint_positions(msg, JOINTS)


def test_effort_command_message():
    msg = adapt.new_effort_command()
    adapt.fill_effort_command(msg, [0.5, -0.25, 0.125, 1.0])
    assert msg.data.tolist() == [0.5, -0.25, 0.125, 1.0]
    assert [(d.label, d.size, d.stride) for d in msg.layout.dim] == [('actuator', 4, 4)]


@pytest.mark.parametrize('wire, name', [(b'base\x00junk', b'pla\x00tfrm'),
                                        (b'\xff\xfebase', b'plat\xc3form'),
                                        (b'basement!', b'platform!')])
def test_strings_read_as_rclpy_reads_them(wire, name):
    """A frame_id or joint name cut at its first NUL, invalid UTF-8 replaced, as rclpy does."""
    msg = multi_dof([(1, 1, 1)], frame='x' * len(wire), names=['y' * len(name)])
    data = serialize_message(msg).replace(b'x' * len(wire), wire).replace(b'y' * len(name),
                                                                          name)
    theirs = deserialize_message(data, MultiDOFJointTrajectory)
    pose, _, _ = adapt.point_setpoint(data)
    assert pose.header.frame_id == theirs.header.frame_id
    assert adapt.trajectory_rows(data).frame_id == theirs.header.frame_id
