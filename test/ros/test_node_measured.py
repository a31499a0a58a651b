"""
dynamics_node at topic level: ``joint_states`` -> ``platform/pose``, ``platform/twist``.

One node process (``measured_state.max_rate`` 0: every joint state) in its own
namespace and domain. Joint states are made from known poses by the
core's inverse kinematics (``solve``); the measured pose must give them back.
"""

import itertools
import math
import time

from devkit import expected, harness
from devkit.integration_topics import joint_state_msg, node_peer
import numpy as np
import pytest
from upspru_dynamics import RobotModel
from upspru_dynamics.core.state import Column
from upspru_dynamics.core.trajectory import reference_example

DOMAIN = 'node_measured'
NS = '/test_node_measured'
MODEL = RobotModel.default()
ROWS = reference_example()(np.linspace(0.0, 4.0, 41)).data
JOINTS = ['act0', 'act1', 'act2', 'act3']
_stamps = itertools.count(time.time_ns() // 1_000_000 * 1_000_000, 1_000_000)


@pytest.fixture(scope='module')
def peer():
    with node_peer(DOMAIN, NS, '-p', 'measured_state.max_rate:=0.0') as client:
        yield client


def send_joints(peer, names, position, velocity=()):
    stamp = next(_stamps)
    peer.integration.joint_pub.publish(joint_state_msg(names, position, velocity, stamp))
    return stamp


def assert_pose(pose, row, stamp):
    assert pose.header.frame_id == 'base'
    assert (pose.header.stamp.sec, pose.header.stamp.nanosec) == divmod(stamp, 10 ** 9)
    p, o = pose.pose.position, pose.pose.orientation
    np.testing.assert_allclose([p.x, p.y, p.z], row[Column.POSITION], rtol=0, atol=1e-9)
    quat = np.array([o.x, o.y, o.z, o.w])
    want = row[Column.ORIENTATION] / np.linalg.norm(row[Column.ORIENTATION])
    want = want if want[3] >= 0 else -want
    np.testing.assert_allclose(quat, want, rtol=0, atol=1e-9)


def measure(peer, row, order=None, extra=(), velocities=True):
    """Publish the joint state of ``row``'s pose; return (pose, twist or None, stamp)."""
    sol = expected.owed(row)
    names, q, qd = list(JOINTS), list(sol.q), list(sol.qd)
    for name, value in extra:
        names.append(name)
        q.append(value)
        qd.append(-value)
    order = order if order is not None else list(range(len(names)))
    mark_pose = peer.integration.count('pose')
    mark_twist = peer.integration.count('twist')
    stamp = send_joints(peer, [names[i] for i in order], [q[i] for i in order],
                        [qd[i] for i in order] if velocities else ())
    poses = peer.integration.wait('pose', mark_pose)
    assert poses is not None, f'no platform/pose:\n{peer.explain(peer.proc)}'
    twist = None
    if velocities:
        twists = peer.integration.wait('twist', mark_twist)
        assert twists is not None, 'no platform/twist'
        twist = twists[-1]
    return poses[-1], twist, stamp


def test_measured_poses_follow_a_motion(peer):
    for row in ROWS[::3]:
        pose, twist, stamp = measure(peer, row)
        assert_pose(pose, row, stamp)
        v, w = twist.twist.linear, twist.twist.angular
        np.testing.assert_allclose([v.x, v.y, v.z, w.x, w.y, w.z], row[Column.TWIST], rtol=0,
                                   atol=1e-8)
        assert twist.header.frame_id == 'base'


@pytest.mark.parametrize('order', [[3, 1, 0, 2], [5, 2, 4, 0, 3, 1]])
def test_any_name_order_and_extra_joints(peer, order):
    extra = (('gripper', 0.25), ('wheel', -3.0)) if len(order) == 6 else ()
    row = ROWS[20]
    pose, twist, stamp = measure(peer, row, order=order, extra=extra)
    assert_pose(pose, row, stamp)


def test_without_velocities_no_twist(peer):
    mark = peer.integration.count('twist')
    pose, _, stamp = measure(peer, ROWS[21], velocities=False)
    assert_pose(pose, ROWS[21], stamp)
    assert peer.integration.none_after('twist', mark, quiet=0.3)


def test_measured_inverse_condition_and_tracking_error(peer):
    row = ROWS[22]
    stamp = next(_stamps)
    peer.send(row, stamp)                           # the command of this stamp: sol.q
    cmd = peer.wait_command(stamp)
    assert cmd is not None
    sol = expected.owed(row)
    q = sol.q + np.array([0.0, 0.002, -0.001, 0.0])
    mark = peer.status_mark()
    mark_pose = peer.integration.count('pose')
    peer.integration.joint_pub.publish(joint_state_msg(JOINTS, q, (), stamp + 100_000))
    assert peer.integration.wait('pose', mark_pose) is not None
    status = peer.wait_status(
        lambda s: abs(float(harness.key_values(s)['tracking_error']) - 0.002) < 1e-9,
        start=mark)
    assert status is not None, peer.explain(peer.proc)
    pose = peer.integration.received['pose'][-1].pose
    measured = np.array([pose.orientation.x, pose.orientation.y, pose.orientation.z,
                         pose.orientation.w])
    icond = MODEL.singularity((0, 0, pose.position.z), measured)[1]
    assert float(harness.key_values(status)['measured_inverse_condition']) == \
        pytest.approx(icond, rel=1e-5)


def assert_measured_warns(peer, reason, names, position, velocity=()):
    """Check a bad joint state: WARN naming ``reason``, no pose from it, commands still flow."""
    mark = peer.status_mark()
    mark_pose = peer.integration.count('pose')
    send_joints(peer, names, position, velocity)
    status = peer.wait_status(lambda s: reason in s.message, start=mark)
    assert status is not None, f'no status naming {reason!r}:\n{peer.explain(peer.proc)}'
    assert harness.level(status) == 1
    assert peer.integration.none_after('pose', mark_pose, quiet=0.2)
    stamp = next(_stamps)
    peer.send(ROWS[10], stamp)
    assert peer.wait_command(stamp) is not None, 'commands stopped'
    assert peer.proc.alive()
    # A good joint state clears it.
    pose, _, stamp = measure(peer, ROWS[10])
    assert_pose(pose, ROWS[10], stamp)


def test_bad_joint_states(peer):
    q = list(expected.owed(ROWS[10]).q)
    assert_measured_warns(peer, "lacks joint 'act2'", ['act0', 'act1', 'act3'],
                          [q[0], q[1], q[3]])
    assert_measured_warns(peer, "repeats joint 'act1'", JOINTS + ['act1'], q + [q[1]])
    assert_measured_warns(peer, "position of 'act3' is nan", JOINTS, q[:3] + [math.nan])
    assert_measured_warns(peer, "velocity of 'act0' is inf", JOINTS, q,
                          [math.inf, 0.0, 0.0, 0.0])
    assert_measured_warns(peer, '4 names but 3 positions', JOINTS, q[:3])
    assert_measured_warns(peer, '4 names but 2 velocities', JOINTS, q, [0.0, 0.0])
    far = [q[0], 5.0, q[2], q[3]]
    assert_measured_warns(peer, 'measured state: unreachable lengths: q1 = 5.0 m', JOINTS, far)


def test_a_near_singular_measured_pose_warns_and_is_published(peer):
    row = expected.pose_row(0.45, expected.yaw_for(MODEL, 0.007))
    mark = peer.status_mark()
    pose, _, stamp = measure(peer, row, velocities=False)
    assert_pose(pose, row, stamp)
    status = peer.wait_status(lambda s: 'measured pose near singular' in s.message, start=mark)
    assert status is not None and harness.level(status) == 1
    pose, _, stamp = measure(peer, ROWS[10])
    assert_pose(pose, ROWS[10], stamp)


def test_rate_limit(peer):
    client = harness.ParameterClient(peer, NS)
    refused = client.try_set('measured_state.max_rate', -1.0)
    assert not refused.successful and 'measured_state.max_rate' in refused.reason
    client.set_ok('measured_state.max_rate', 2.0)
    try:
        time.sleep(0.6)
        mark = peer.integration.count('pose')
        sol = expected.owed(ROWS[12])
        for _ in range(10):
            send_joints(peer, JOINTS, sol.q)
            time.sleep(0.01)
        time.sleep(0.3)
        assert peer.integration.count('pose') - mark == 1
    finally:
        client.set_ok('measured_state.max_rate', 0.0)
    status = peer.wait_status(lambda s: True, start=peer.status_mark())
    assert int(harness.key_values(status)['joint_states_received']) >= 10
