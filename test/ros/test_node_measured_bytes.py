"""
dynamics_node at topic level: ``joint_states`` taken serialized, read only when due.

What test_node_measured.py leaves out: bytes on ``joint_states`` that are no
JointState (another message type's CDR, truncated or foreign-endian CDR)
published raw through a JointState publisher; a burst of joint states with
``measured_state.max_rate`` 0 (every one a pose, with its own stamp, in
order, even when the stamps go back); joint names other than the defaults
(``joint_names``) in any order among extra joints, checked against the
core's ``forward_kinematics`` of measured positions computed here (not
poses made by ``solve``); what the status counts; and that a joint state
the rate limit skips is never read (its bytes cannot warn). One node process
started as ``ros2 run`` would, in its own namespace and domain.
"""

import itertools
import math
import struct
import time

from devkit import harness
from devkit.integration_topics import joint_state_msg, node_peer
from geometry_msgs.msg import PoseStamped
import numpy as np
import pytest
from rclpy.serialization import serialize_message
from std_msgs.msg import String
from upspru_dynamics import PlatformState, RobotModel
from upspru_dynamics.core.trajectory import reference_example

DOMAIN = 'node_measured_bytes'
NS = '/test_node_measured_bytes'
MODEL = RobotModel.default()
ROWS = reference_example()(np.linspace(0.0, 4.0, 41)).data
JOINTS = ['lift_a', 'lift_b', 'lift_c', 'slide']     # the node's joint_names here
DEPTH = 64
_stamps = itertools.count(time.time_ns() // 1_000_000 * 1_000_000, 1_000_000)


@pytest.fixture(scope='module')
def peer():
    # stale_timeout: no 'stale input' WARN between the tests' setpoints (a measured
    # state's problem shows at once only when the level is OK).
    with node_peer(DOMAIN, NS, '-p', 'measured_state.max_rate:=0.0', '-p',
                   f'qos.depth:={DEPTH}', '-p', 'stale_timeout:=1000.0', '-p',
                   'joint_names:=[' + ', '.join(JOINTS) + ']') as client:
        yield client


def q_of(row, bend=(0.0, 0.0, 0.0, 0.0)):
    """Return q, qd of ``row``'s pose by inverse kinematics, q moved by ``bend`` [m]."""
    sol = MODEL.solve(PlatformState.from_array(np.array(row, dtype=float)), parts=False)
    return np.asarray(sol.q) + np.asarray(bend), np.asarray(sol.qd)


def pose_values(pose):
    """Return position (3,) and orientation (4,) of a PoseStamped, w >= 0."""
    p, o = pose.pose.position, pose.pose.orientation
    quat = np.array([o.x, o.y, o.z, o.w])
    return np.array([p.x, p.y, p.z]), quat if quat[3] >= 0 else -quat


def twist_values(twist):
    v, w = twist.twist.linear, twist.twist.angular
    return np.array([v.x, v.y, v.z, w.x, w.y, w.z])


def assert_fk(pose, q, guess, twist=None, qd=None):
    """Check a pose (and twist) against the core's forward kinematics of q (and qd)."""
    want = MODEL.forward_kinematics(np.asarray(q), None if qd is None else np.asarray(qd),
                                    guess=guess)
    position, quat = pose_values(pose)
    np.testing.assert_allclose(position, want.position, rtol=0, atol=1e-9)
    wq = np.asarray(want.orientation)
    np.testing.assert_allclose(quat, wq if wq[3] >= 0 else -wq, rtol=0, atol=1e-9)
    if twist is not None:
        np.testing.assert_allclose(
            twist_values(twist), np.concatenate([want.linear_velocity, want.angular_velocity]),
            rtol=0, atol=1e-8)


def stamp_of(msg):
    return msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec


def send(peer, names, position, velocity=(), stamp=None):
    stamp = next(_stamps) if stamp is None else stamp
    peer.integration.joint_pub.publish(joint_state_msg(names, position, velocity, stamp))
    return stamp


def measure(peer, names, position, velocity=()):
    """Publish one joint state; return (pose, twist or None, stamp)."""
    integration = peer.integration
    mark_pose, mark_twist = integration.count('pose'), integration.count('twist')
    stamp = send(peer, names, position, velocity)
    poses = integration.wait('pose', mark_pose)
    assert poses is not None, f'no platform/pose:\n{peer.explain(peer.proc)}'
    twist = None
    if len(velocity):
        twists = integration.wait('twist', mark_twist)
        assert twists is not None, 'no platform/twist'
        twist = twists[-1]
    assert stamp_of(poses[-1]) == stamp
    return poses[-1], twist, stamp


def last_quat(peer):
    """Return the orientation of the last measured pose (None: none yet), the node's guess."""
    poses = peer.integration.received['pose']
    return pose_values(poses[-1])[1] if poses else None


def received_count(status):
    return int(harness.key_values(status)['joint_states_received'])


def settled_status(peer):
    """
    Return a status made after everything sent so far was taken (a pose arrived first).

    The second status after the pose: the first may have been made before it.
    """
    q, _ = q_of(ROWS[5])
    measure(peer, JOINTS, q)
    mark = peer.status_mark()
    first = peer.wait_status(lambda s: True, start=mark)
    assert first is not None, peer.explain(peer.proc)
    status = peer.wait_status(lambda s: s is not first, start=mark + 1)
    assert status is not None, peer.explain(peer.proc)
    return status


# ------------------------------------------------------------------ bytes no JointState
def joint_state_bytes(stamp=None):
    """Return a JointState of the node's joints, serialized by rclpy."""
    q, qd = q_of(ROWS[10])
    return serialize_message(joint_state_msg(JOINTS, q, qd, next(_stamps)
                                             if stamp is None else stamp))


def pose_bytes():
    msg = PoseStamped()
    msg.header.frame_id = 'base'
    msg.pose.position.z = 0.45
    msg.pose.orientation.w = 1.0
    return serialize_message(msg)


def not_joint_states():
    """
    Return (what, bytes) pairs that no JointState reader may accept.

    Cuts at a multiple of 4 bytes: between processes Fast DDS pads a payload
    with zeros to one (a cut 2 bytes into the effort count arrives as count 0).
    """
    good = joint_state_bytes()
    names_at = 16 + len(b'\x00') + 3          # frame_id '' (length 1): names' count at 20
    q, qd = q_of(ROWS[10])
    positions_at = good.find(struct.pack('<4d', *q))
    velocities_end = good.find(struct.pack('<4d', *qd)) + 32    # the effort count's start
    assert names_at < positions_at < velocities_end
    return [
        ('a PoseStamped', pose_bytes()),
        ('a String', serialize_message(String(data='no joint state at all'))),
        ('12 bytes', good[:12]),
        ('cut in the names', good[:names_at + 10]),
        ('cut in the positions', good[:positions_at + 12]),
        ('no effort count', good[:velocities_end]),
        ('big-endian encapsulation', b'\x00\x00' + good[2:]),
        ('a name count beyond the message', good[:names_at] + struct.pack('<I', 2 ** 32 - 1)
         + good[names_at + 4:]),
    ]


def test_the_bad_payloads_are_what_they_claim():
    """The bytes below are checked to be no JointState by rclpy itself (not by our reader)."""
    from rclpy.serialization import deserialize_message
    from sensor_msgs.msg import JointState
    good = joint_state_bytes(stamp=5)
    assert deserialize_message(good, JointState).name == JOINTS
    for what, data in not_joint_states():
        try:
            msg = deserialize_message(data, JointState)
        except Exception:
            continue
        assert msg.name != JOINTS or len(msg.position) != 4, what


@pytest.mark.parametrize('what', [what for what, _ in not_joint_states()])
def test_bytes_that_are_no_joint_state_warn_and_setpoints_go_on(peer, what):
    data = dict(not_joint_states())[what]
    integration = peer.integration
    mark, mark_pose = peer.status_mark(), integration.count('pose')
    integration.joint_pub.publish(data)
    status = peer.wait_status(lambda s: 'measured state' in s.message, start=mark)
    assert status is not None, f'{what}: no status naming the measured state:\n' \
        f'{peer.explain(peer.proc)}'
    assert harness.level(status) == 1, status.message
    assert harness.key_values(status)['measured_problem'].startswith('measured state'), \
        status.message
    assert integration.none_after('pose', mark_pose, quiet=0.2)
    stamp = next(_stamps)
    peer.send(ROWS[12], stamp)
    assert peer.wait_command(stamp) is not None, f'{what}: commands stopped'
    assert peer.proc.alive(), peer.proc.output()
    # A good joint state afterwards is read, and clears the warning.
    q, qd = q_of(ROWS[12])
    guess = last_quat(peer)
    mark = peer.status_mark()
    pose, twist, _ = measure(peer, JOINTS, q, qd)
    assert_fk(pose, q, guess, twist, qd)
    cleared = peer.wait_status(lambda s: 'measured state' not in s.message, start=mark)
    assert cleared is not None, peer.explain(peer.proc)
    assert harness.key_values(cleared)['measured_problem'] == '', cleared.message


# ------------------------------------------------------------------ names and order
@pytest.mark.parametrize('order, extra', [
    ([3, 1, 0, 2], ()),
    ([4, 2, 6, 0, 5, 3, 1], (('act0', 0.31), ('', -2.0), ('lift_a_2', 7.0))),
    ([0, 5, 1, 4, 2, 3, 6], (('wheel', 1.0), ('wheel', -1.0), ('LIFT_A', 0.0))),
], ids=['shuffled', 'extra joints among them', 'repeated extras'])
def test_joint_names_in_any_order_among_extras_give_the_ordered_pose(peer, order, extra):
    q, qd = q_of(ROWS[24], bend=(0.003, -0.002, 0.001, 0.004))    # not a solved pose
    names, pos, vel = list(JOINTS), list(q), list(qd)
    for name, value in extra:
        names.append(name)
        pos.append(value)
        vel.append(-3.0 * value)
    guess = last_quat(peer)
    ordered, ordered_twist, _ = measure(peer, JOINTS, q, qd)
    assert_fk(ordered, q, guess, ordered_twist, qd)
    pose, twist, _ = measure(peer, [names[i] for i in order], [pos[i] for i in order],
                             [vel[i] for i in order])
    assert_fk(pose, q, pose_values(ordered)[1], twist, qd)
    for a, b in zip(pose_values(pose), pose_values(ordered)):
        np.testing.assert_allclose(a, b, rtol=0, atol=1e-12)
    np.testing.assert_allclose(twist_values(twist), twist_values(ordered_twist), rtol=0,
                               atol=1e-12)


def test_the_default_names_are_not_the_joints_here(peer):
    q, _ = q_of(ROWS[10])
    mark, mark_pose = peer.status_mark(), peer.integration.count('pose')
    send(peer, ['act0', 'act1', 'act2', 'act3'], q)
    status = peer.wait_status(lambda s: "lacks joint 'lift_a'" in s.message, start=mark)
    assert status is not None, peer.explain(peer.proc)
    assert 'measured state' in status.message and harness.level(status) == 1
    assert peer.integration.none_after('pose', mark_pose, quiet=0.2)
    measure(peer, JOINTS, q)


def test_tracking_error_is_by_name_not_by_place(peer):
    stamp = next(_stamps)
    peer.send(ROWS[14], stamp)
    cmd = peer.wait_command(stamp)
    assert cmd is not None, peer.explain(peer.proc)
    assert list(cmd.name) == JOINTS
    commanded = dict(zip(cmd.name, cmd.position))
    names = ['slide', 'spare', 'lift_c', 'lift_a', 'lift_b']
    position = [commanded.get(n, 9.0) for n in names]
    position[names.index('lift_c')] += 0.0015
    mark, mark_pose = peer.status_mark(), peer.integration.count('pose')
    send(peer, names, position, stamp=stamp + 200_000)
    assert peer.integration.wait('pose', mark_pose) is not None
    status = peer.wait_status(
        lambda s: abs(float(harness.key_values(s)['tracking_error']) - 0.0015) < 1e-12,
        start=mark)
    assert status is not None, peer.explain(peer.proc)
    pose = peer.integration.received['pose'][-1]
    position, quat = pose_values(pose)
    icond = MODEL.singularity(position, quat)[1]
    assert float(harness.key_values(status)['measured_inverse_condition']) == \
        pytest.approx(float(icond), rel=1e-5)


# ------------------------------------------------------------------ every one, in order
def test_with_max_rate_0_a_burst_gives_every_pose_with_its_stamp(peer):
    integration = peer.integration
    mark_pose, mark_twist = integration.count('pose'), integration.count('twist')
    base = next(_stamps)
    # Stamps in any order: back in time, repeated, zero.
    offsets = [0, 1, 2, 3, -5, -5, 10, 0, 7, 8, 9, 20, 11, 12, 30, 31, 2, 33, 34, 35]
    stamps = [base + k * 1_000_000 for k in offsets] + [0]
    rows = ROWS[:len(stamps)]
    qs = []
    guess = last_quat(peer)
    for stamp, row in zip(stamps, rows):
        q, qd = q_of(row)
        qs.append((q, qd))
        send(peer, JOINTS, q, qd, stamp=stamp)
    poses = integration.wait('pose', mark_pose, timeout=10.0, count=len(stamps))
    assert poses is not None, f'{integration.count("pose") - mark_pose} of {len(stamps)} ' \
        f'poses:\n{peer.explain(peer.proc)}'
    twists = integration.wait('twist', mark_twist, timeout=5.0, count=len(stamps))
    assert twists is not None
    assert [stamp_of(p) for p in poses] == stamps
    assert [stamp_of(t) for t in twists] == stamps
    for (q, qd), pose, twist in zip(qs, poses, twists):
        assert_fk(pose, q, guess, twist, qd)
        guess = pose_values(pose)[1]
    assert integration.none_after('pose', mark_pose + len(stamps), quiet=0.3)


def test_the_status_counts_every_joint_state_read_or_not(peer):
    before = received_count(settled_status(peer))
    q, _ = q_of(ROWS[6])
    bad = dict(not_joint_states())
    for k in range(3):
        send(peer, JOINTS, q)
        peer.integration.joint_pub.publish(bad['a String'])
    send(peer, JOINTS, q[:3])               # 4 names but 3 positions
    want = before + 7
    status = peer.wait_status(lambda s: received_count(s) >= want,
                              start=peer.status_mark(), timeout=5.0)
    assert status is not None, peer.explain(peer.proc)
    assert received_count(status) == want
    values = harness.key_values(status)
    assert {'measured_inverse_condition', 'tracking_error'} <= set(values)


# ------------------------------------------------------------------ read only when due
def test_a_joint_state_the_rate_limit_skips_is_never_read(peer):
    client = harness.ParameterClient(peer, NS)
    q, _ = q_of(ROWS[8])
    integration = peer.integration
    before = received_count(settled_status(peer))
    client.set_ok('measured_state.max_rate', 0.25)         # one every 4 s
    try:
        # Good joint states until one is taken: the next 4 s take none.
        mark_pose = integration.count('pose')
        sent = 0
        end = time.monotonic() + 8.0
        while integration.count('pose') == mark_pose and time.monotonic() < end:
            send(peer, JOINTS, q)
            sent += 1
            integration.wait('pose', mark_pose, timeout=0.1)
        assert integration.count('pose') == mark_pose + 1, 'no joint state was taken'
        taken_at = time.monotonic()
        mark, mark_pose = peer.status_mark(), integration.count('pose')
        for what, data in not_joint_states():
            integration.joint_pub.publish(data)
        send(peer, JOINTS, q[:3])
        skipped = len(not_joint_states()) + 1
        assert time.monotonic() - taken_at < 1.0, 'too slow to be within the rate limit'
        want = before + sent + skipped
        status = peer.wait_status(lambda s: received_count(s) >= want, start=mark)
        assert status is not None, peer.explain(peer.proc)
        assert received_count(status) == want
        assert integration.none_after('pose', mark_pose, quiet=0.3)
        later = [s for s in peer.statuses[mark:] if 'measured state' in s.message]
        assert later == [], [s.message for s in later]
        assert all(harness.level(s) == 0 for s in peer.statuses[mark:]), \
            [s.message for s in peer.statuses[mark:]]
    finally:
        client.set_ok('measured_state.max_rate', 0.0)
    pose, _, _ = measure(peer, JOINTS, q)
    assert math.isfinite(pose.pose.position.z)
