"""
dynamics_node at topic level: ``trajectory/platform`` -> ``trajectory/actuators``.

One node process (default parameters) in its own namespace and domain.
Every field of every converted point is compared with the core's own solve of
that point (one ``solve`` per point, not the batch path the node uses); every
bad trajectory must give an ERROR naming the point, nothing on
``trajectory/actuators``, and leave streaming commands and the node alive.
"""

import itertools
import math
import time

from devkit import expected, harness
from devkit.integration_topics import node_peer, trajectory_msg
import numpy as np
import pytest
from upspru_dynamics.core.state import Column
from upspru_dynamics.core.trajectory import reference_example

DOMAIN = 'node_trajectory'
NS = '/test_node_trajectory'
MODEL = expected.default_model()
CURVE = reference_example()
_stamps = itertools.count(time.time_ns() // 1_000_000 * 1_000_000, 1_000_000)


@pytest.fixture(scope='module')
def peer():
    with node_peer(DOMAIN, NS) as client:
        yield client


def rows_and_times(n, duration=4.0):
    times = np.linspace(0.0, duration, n)
    return CURVE(times).data.copy(), np.round(times * 1e9).astype(np.int64)


def counters(peer):
    status = peer.wait_status(lambda s: True, start=peer.status_mark(), timeout=10.0)
    assert status is not None, f'no status for 10 s:\n{peer.explain(peer.proc)}'
    keys = harness.key_values(status)
    return int(keys['trajectories_converted']), int(keys['trajectories_rejected'])


def convert(peer, rows, times, stamp_ns=123_000_000_456):
    """Send a trajectory; return the JointTrajectory that came back (asserted)."""
    mark = peer.integration.count('trajectory')
    peer.integration.trajectory_pub.publish(trajectory_msg(rows, times, stamp_ns))
    got = peer.integration.wait('trajectory', mark, timeout=10.0)
    assert got is not None, f'no trajectory/actuators:\n{peer.explain(peer.proc)}'
    return got[0]


def assert_matches_solve(out, rows, times, stamp_ns, effort='tau'):
    assert (out.header.stamp.sec, out.header.stamp.nanosec) == divmod(stamp_ns, 10 ** 9)
    assert list(out.joint_names) == ['act0', 'act1', 'act2', 'act3']
    assert len(out.points) == len(rows)
    for k, (point, row, t) in enumerate(zip(out.points, rows, times)):
        sol = expected.solve_row(MODEL, row)
        for name, want in (('positions', sol.q), ('velocities', sol.qd),
                           ('accelerations', sol.qdd), ('effort', getattr(sol, effort))):
            np.testing.assert_allclose(getattr(point, name), want, rtol=1e-12, atol=1e-9,
                                       err_msg=f'point {k} {name}')
        tfs = point.time_from_start
        assert (tfs.sec, tfs.nanosec) == divmod(int(t), 10 ** 9)


def assert_rejected(peer, msg, reason):
    """Check a bad trajectory: ERROR naming ``reason``, nothing published, streaming unaffected."""
    mark = peer.status_mark()
    converted, rejected = counters(peer)
    out_mark = peer.integration.count('trajectory')
    peer.integration.trajectory_pub.publish(msg)
    status = peer.wait_status(lambda s: harness.level(s) == 2 and 'trajectory' in s.message,
                              start=mark, timeout=10.0)
    assert status is not None, f'no ERROR status:\n{peer.explain(peer.proc)}'
    assert reason in status.message, status.message
    assert counters(peer) == (converted, rejected + 1)
    stamp = next(_stamps)
    row = CURVE(np.array([1.0])).data[0]
    peer.send(row, stamp)
    assert peer.wait_command(stamp) is not None, 'streaming stopped'
    assert peer.integration.none_after('trajectory', out_mark, quiet=0.2)
    assert peer.proc.alive()
    return status


# --------------------------------------------------------------------- conversion
@pytest.mark.parametrize('n', [1, 2, 57])
def test_every_field_of_every_point_matches_solve(peer, n):
    rows, times = rows_and_times(n)
    converted, rejected = counters(peer)
    out = convert(peer, rows, times)
    assert_matches_solve(out, rows, times, 123_000_000_456)
    assert counters(peer) == (converted + 1, rejected)


def test_a_long_trajectory(peer):
    rows, times = rows_and_times(3000)
    out = convert(peer, rows, times, stamp_ns=0)
    assert_matches_solve(out, rows, times, 0)


def test_the_latest_wrench_holds_for_every_point(peer):
    force, moment = (0.5, -1.0, -20.0), (0.05, 0.0, -0.1)
    peer.send_wrench(force, moment)
    try:
        rows, times = rows_and_times(7)
        out = convert(peer, rows, times)
        loaded = rows.copy()
        loaded[:, Column.EXTERNAL_FORCE], loaded[:, Column.EXTERNAL_MOMENT] = force, moment
        assert_matches_solve(out, loaded, times, 123_000_000_456)
        peer.send_wrench(force, moment, frame='world')   # refuses sets and trajectories
        mark, out_mark = peer.status_mark(), peer.integration.count('trajectory')
        peer.integration.trajectory_pub.publish(trajectory_msg(rows, times))
        status = peer.wait_status(lambda s: 'trajectory rejected' in s.message, start=mark)
        assert status is not None and harness.level(status) == 2
        assert "wrench frame 'world' is not base_frame 'base'" in status.message
        assert peer.integration.none_after('trajectory', out_mark, quiet=0.2)
    finally:
        peer.send_wrench((0, 0, 0), (0, 0, 0))
    out = convert(peer, rows, times)
    assert_matches_solve(out, rows, times, 123_000_000_456)


def test_joint_force_effort_mode(peer):
    client = harness.ParameterClient(peer, NS)
    client.set_ok('effort_mode', 'joint_force')
    try:
        rows, times = rows_and_times(9)
        out = convert(peer, rows, times)
        assert_matches_solve(out, rows, times, 123_000_000_456, effort='force')
    finally:
        client.set_ok('effort_mode', 'motor_torque')


def test_a_near_singular_point_converts_with_a_warning(peer):
    rows, times = rows_and_times(5)
    rows[3] = expected.pose_row(0.45, expected.yaw_for(MODEL, 0.007))
    mark = peer.status_mark()
    out = convert(peer, rows, times)
    assert_matches_solve(out, rows, times, 123_000_000_456)
    status = peer.wait_status(lambda s: 'trajectory converted' in s.message, start=mark)
    assert status is not None and harness.level(status) == 1
    assert 'point 3: near singular' in status.message


# --------------------------------------------------------------------- bad input
def bad(rows, times, k, column, value):
    rows = rows.copy()
    rows[k, column] = value
    return trajectory_msg(rows, times)


@pytest.mark.parametrize('column', list(range(Column.ACCEL.stop)))
def test_non_finite_anywhere_names_the_point(peer, column):
    rows, times = rows_and_times(20)
    value = (math.nan, math.inf, -math.inf)[column % 3]
    k = (0, 7, 19)[column % 3]
    assert_rejected(peer, bad(rows, times, k, column, value), f'point {k}: non-finite')


def test_wrong_frame(peer):
    rows, times = rows_and_times(4)
    assert_rejected(peer, trajectory_msg(rows, times, frame='world'),
                    "trajectory frame 'world' is not base_frame 'base'")


@pytest.mark.parametrize('column', [Column.X, Column.Y, Column.VX, Column.VY, Column.AX,
                                    Column.AY])
def test_x_y_motion(peer, column):
    rows, times = rows_and_times(10)
    assert_rejected(peer, bad(rows, times, 6, column, 1e-3),
                    'point 6: ' + ('position' if column in (Column.X, Column.Y) else 'linear_'))


def test_bad_quaternion_joint_limit_singular_and_effort(peer):
    rows, times = rows_and_times(10)
    quat = rows.copy()
    quat[4, Column.ORIENTATION] *= 2.0
    assert_rejected(peer, trajectory_msg(quat, times), 'point 4: orientation quaternion norm')
    limit = rows.copy()
    limit[5] = expected.pose_row(0.60, 10.0)
    assert_rejected(peer, trajectory_msg(limit, times), 'point 5: joint 0')
    singular = rows.copy()
    singular[8] = expected.pose_row(0.45, 0.0)
    assert_rejected(peer, trajectory_msg(singular, times), 'point 8: singular')
    effort = rows.copy()
    effort[2, Column.AZ] = 400.0
    assert_rejected(peer, trajectory_msg(effort, times), 'point 2: motor torque')


def test_the_first_bad_point_is_named(peer):
    rows, times = rows_and_times(10)
    rows[7] = expected.pose_row(0.45, 0.0)              # singular
    rows[3, Column.AZ] = 400.0                         # effort, earlier
    assert_rejected(peer, trajectory_msg(rows, times), 'point 3: motor torque')


def test_non_increasing_times(peer):
    rows, times = rows_and_times(10)
    same = times.copy()
    same[4] = same[3]
    assert_rejected(peer, trajectory_msg(rows, same), 'point 4: time_from_start')
    back = times.copy()
    back[9] = back[2]
    assert_rejected(peer, trajectory_msg(rows, back), 'point 9: time_from_start')


def test_wrong_point_counts(peer):
    assert_rejected(peer, trajectory_msg([], []), 'trajectory has 0 points')
    rows, times = rows_and_times(4)
    msg = trajectory_msg(rows, times)
    msg.points[2].transforms = []
    assert_rejected(peer, msg, 'point 2 has 0 transforms')
    msg = trajectory_msg(rows, times)
    msg.points[1].accelerations = msg.points[1].accelerations * 3
    assert_rejected(peer, msg, 'point 1 has 3 accelerations')


def test_more_than_max_trajectory_points(peer):
    client = harness.ParameterClient(peer, NS)
    client.set_ok('max_trajectory_points', 10)
    try:
        rows, times = rows_and_times(11)
        assert_rejected(peer, trajectory_msg(rows, times),
                        'trajectory has 11 points; 1 to max_trajectory_points = 10 allowed')
        out = convert(peer, rows[:10], times[:10])
        assert_matches_solve(out, rows[:10], times[:10], 123_000_000_456)
    finally:
        client.set_ok('max_trajectory_points', 100000)


def test_invalid_max_trajectory_points_is_refused(peer):
    client = harness.ParameterClient(peer, NS)
    result = client.try_set('max_trajectory_points', 0)
    assert not result.successful and 'max_trajectory_points' in result.reason
