"""
dynamics_node at topic level: ``setpoint/point`` and ``actuator/effort_command``.

One node process (default parameters, ``publish_effort_command`` true) in its
own namespace and domain. Every command is compared with the core's
own solve of the point's state.
"""

import math

from devkit import expected, harness
from devkit.expected import owed        # the command the node owes a raw row
from devkit.integration_topics import node_peer, point_msg
import numpy as np
import pytest
from upspru_dynamics.core.state import Column

DOMAIN = 'node_point'
NS = '/test_node_point'
ROWS = expected.reference_rows()
next_stamp = expected.stamp_counter().__next__      # increasing stamps [ns], 1 ms apart
BURST = 20_000                                      # points back to back


@pytest.fixture(scope='module')
def peer():
    with node_peer(DOMAIN, NS, '-p', 'publish_effort_command:=true') as client:
        yield client


def send_point(peer, row, **options):
    """Publish ``row`` on setpoint/point; its stamp (header.stamp + time_from_start) [ns]."""
    stamp = next_stamp()
    offset = options.pop('time_from_start_ns', 0)
    peer.integration.point_pub.publish(point_msg(row, stamp - offset,
                                                 time_from_start_ns=offset, **options))
    return stamp


def assert_point_served(peer, row, **options):
    mark = peer.integration.count('effort')
    stamp = send_point(peer, row, **options)
    cmd = peer.wait_command(stamp)
    assert cmd is not None, f'no command for point {stamp}:\n{peer.explain(peer.proc)}'
    data = np.array(row, dtype=float)
    if not options.get('velocities', True):
        data[Column.TWIST] = 0.0
    if not options.get('accelerations', True):
        data[Column.ACCEL] = 0.0
    sol = owed(data)
    assert list(cmd.name) == ['act0', 'act1', 'act2', 'act3']
    expected.assert_command(cmd, sol, f'point {stamp}')
    efforts = peer.integration.wait('effort', mark)
    assert efforts is not None, 'no actuator/effort_command'
    np.testing.assert_array_equal(efforts[-1].data, cmd.effort)
    return cmd


def assert_point_rejected(peer, msg_or_row, reason, **options):
    """Check a bad point: ERROR naming ``reason``, no command from it, the next one served."""
    mark = peer.status_mark()
    if isinstance(msg_or_row, np.ndarray):
        stamp = send_point(peer, msg_or_row, **options)
    else:
        stamp = next_stamp()
        msg_or_row.header.stamp.sec, msg_or_row.header.stamp.nanosec = divmod(stamp, 10 ** 9)
        peer.integration.point_pub.publish(msg_or_row)
    status = peer.wait_status(lambda s: harness.level(s) == 2, start=mark)
    assert status is not None, f'no ERROR status:\n{peer.explain(peer.proc)}'
    assert reason in status.message, status.message
    assert_point_served(peer, ROWS[20])
    assert stamp not in peer.commands
    assert peer.proc.alive()
    return status


def test_streamed_points_match_solve(peer):
    for row in ROWS[::2]:
        assert_point_served(peer, row)


def test_point_time_is_stamp_plus_time_from_start(peer):
    cmd = assert_point_served(peer, ROWS[5], time_from_start_ns=1_250_000_000)
    assert cmd is not None


def test_empty_velocities_and_accelerations_count_as_zero(peer):
    assert_point_served(peer, ROWS[11], velocities=False)
    assert_point_served(peer, ROWS[12], accelerations=False)
    assert_point_served(peer, ROWS[13], velocities=False, accelerations=False)


def test_points_and_sets_are_counted_alike(peer):
    def counters():
        status = peer.wait_status(lambda s: True, start=peer.status_mark(), timeout=10.0)
        assert status is not None, f'no status for 10 s:\n{peer.explain(peer.proc)}'
        keys = harness.key_values(status)
        return int(keys['setpoints_received']), int(keys['commands_published'])

    assert_point_served(peer, ROWS[3])
    received, published = counters()
    assert_point_served(peer, ROWS[4])
    stamp = next_stamp()
    peer.send(ROWS[5], stamp)
    assert peer.wait_command(stamp) is not None
    expected.assert_command(peer.commands[stamp], owed(ROWS[5]))
    assert counters() == (received + 2, published + 2)


@pytest.mark.parametrize('column', [Column.X, Column.Y, Column.VX, Column.VY, Column.AX,
                                    Column.AY])
def test_planar_motion_is_rejected(peer, column):
    row = ROWS[8].copy()
    row[column] = 2e-4
    assert_point_rejected(peer, row, 'off zero')


@pytest.mark.parametrize('column', list(range(Column.ACCEL.stop)))
def test_non_finite_anywhere_is_rejected(peer, column):
    for value in (math.nan, math.inf, -math.inf):
        row = ROWS[14].copy()
        row[column] = value
        assert_point_rejected(peer, row, 'non-finite')


def test_wrong_frame_is_rejected(peer):
    assert_point_rejected(peer, ROWS[9], "frame 'world' is not base_frame 'base'",
                          frame='world')


def test_quaternion_singular_and_joint_limit_are_rejected(peer):
    row = ROWS[12].copy()
    row[Column.ORIENTATION] *= 2.0
    assert_point_rejected(peer, row, 'quaternion')
    assert_point_rejected(peer, expected.pose_row(0.45, 0.0), 'singular')
    assert_point_rejected(peer, expected.pose_row(0.60, 10.0), 'joint 0')


def test_wrong_point_and_list_counts_are_rejected(peer):
    two = point_msg(ROWS[3], 0)
    two.points = [two.points[0], two.points[0]]
    assert_point_rejected(peer, two, 'has 2 points; exactly 1 allowed')
    none = point_msg(ROWS[3], 0)
    none.points = []
    assert_point_rejected(peer, none, 'has 0 points')
    no_transform = point_msg(ROWS[3], 0)
    no_transform.points[0].transforms = []
    assert_point_rejected(peer, no_transform, '0 transforms')
    two_twists = point_msg(ROWS[3], 0)
    two_twists.points[0].velocities = two_twists.points[0].velocities * 2
    assert_point_rejected(peer, two_twists, '2 velocities')


def test_effort_command_follows_effort_mode(peer):
    client = harness.ParameterClient(peer, NS)
    client.set_ok('effort_mode', 'joint_force')
    try:
        mark = peer.integration.count('effort')
        stamp = send_point(peer, ROWS[6])
        cmd = peer.wait_command(stamp)
        np.testing.assert_allclose(cmd.effort, owed(ROWS[6]).force, rtol=0, atol=1e-7)
        efforts = peer.integration.wait('effort', mark)
        np.testing.assert_array_equal(efforts[-1].data, cmd.effort)
        assert [d.label for d in efforts[-1].layout.dim] == ['actuator']
    finally:
        client.set_ok('effort_mode', 'motor_torque')


def test_effort_command_off(peer):
    client = harness.ParameterClient(peer, NS)
    client.set_ok('publish_effort_command', False)
    try:
        mark = peer.integration.count('effort')
        stamp = send_point(peer, ROWS[7])
        assert peer.wait_command(stamp) is not None
        assert peer.integration.none_after('effort', mark, quiet=0.3)
    finally:
        client.set_ok('publish_effort_command', True)
    assert_point_served(peer, ROWS[7])


def test_zero_effort_answers_a_bad_point_like_a_bad_set(peer):
    client = harness.ParameterClient(peer, NS)
    last = assert_point_served(peer, ROWS[15])
    client.set_ok('on_error', 'zero_effort')
    try:
        mark = peer.integration.count('effort')
        row = ROWS[16].copy()
        row[Column.X] = 0.01                                  # x motion: ERROR
        stamp = send_point(peer, row)
        cmd = peer.wait_command(stamp)
        assert cmd is not None, 'zero_effort sent nothing'
        np.testing.assert_array_equal(cmd.position, last.position)
        assert list(cmd.velocity) == [0.0] * 4 and list(cmd.effort) == [0.0] * 4
        efforts = peer.integration.wait('effort', mark)
        assert list(efforts[-1].data) == [0.0] * 4
    finally:
        client.set_ok('on_error', 'hold')


def point_counters(peer):
    """(setpoints_received, setpoints_lost) once two statuses in a row agree."""
    return harness.settled(peer, lambda status: tuple(
        int(harness.key_values(status)[key]) for key in ('setpoints_received', 'setpoints_lost')))


def test_points_lost_on_the_way_are_counted(peer):
    # a burst far above what the node serves through its KEEP_LAST queue: every point is
    # served or counted lost (from the publication sequence numbers), once a later point
    # shows the last gap
    assert_point_served(peer, ROWS[3])
    received, lost = point_counters(peer)
    rows = [ROWS[k % len(ROWS)] for k in range(BURST)]
    msgs = [point_msg(row, next_stamp()) for row in rows]
    for msg in msgs:
        peer.integration.point_pub.publish(msg)
    point_counters(peer)
    assert_point_served(peer, ROWS[4])
    after_received, after_lost = point_counters(peer)
    served, counted = after_received - received - 1, after_lost - lost
    assert peer.proc.alive()
    assert served + counted == BURST, (served, counted)
    print(f'{BURST} points back to back: {served} served, {counted} counted lost')


def test_never_a_non_finite_command(peer):
    assert peer.command_log and peer.proc.alive()
    for cmd in peer.command_log:
        assert np.isfinite(np.concatenate([cmd.position, cmd.velocity, cmd.effort])).all()
    for msg in peer.integration.received['effort']:
        assert np.isfinite(msg.data).all()
