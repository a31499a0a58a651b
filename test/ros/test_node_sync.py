"""dynamics_node's synchronisation at topic level: exact and latest (two nodes, one domain)."""

import itertools
import time

from devkit import expected, harness
import numpy as np
import pytest
from upspru_dynamics import RobotModel
from upspru_dynamics.core.state import Column
from upspru_dynamics.core.trajectory import reference_example

DOMAIN = 'node_sync'
MODEL = RobotModel.default()
ROWS = reference_example()(np.linspace(0.5, 3.5, 13)).data
MS = 1_000_000
_stamps = itertools.count(time.time_ns() // MS * MS, 10 * MS)


def serving(tmp_path_factory, policy):
    """Start a node with ``sync_policy: policy``; a context yielding its Peer."""
    return harness.serving(tmp_path_factory.mktemp(policy), DOMAIN, f'/test_node_sync_{policy}',
                           {'sync_policy': policy})


@pytest.fixture(scope='module')
def exact(tmp_path_factory):
    with serving(tmp_path_factory, 'exact') as client:
        yield client


@pytest.fixture(scope='module')
def latest(tmp_path_factory):
    with serving(tmp_path_factory, 'latest') as client:
        yield client


def solve(row, twist=True, accel=True):
    return expected.solve_row(MODEL, row, twist, accel)


assert_command = expected.assert_command


# ---------------------------------------------------------------------------- exact
def test_exact_serves_complete_sets(exact):
    for row in ROWS[::3]:
        stamp = next(_stamps)
        exact.send(row, stamp)
        assert_command(exact.wait_command(stamp), solve(row))


def test_exact_interleaved_sets_are_both_served(exact):
    s1, s2 = next(_stamps), next(_stamps)
    m1, m2 = exact.messages(ROWS[1], s1), exact.messages(ROWS[2], s2)
    for k in range(3):
        exact.pubs[k].publish(m1[k])
        exact.pubs[k].publish(m2[k])
    assert_command(exact.wait_command(s1), solve(ROWS[1]))
    assert_command(exact.wait_command(s2), solve(ROWS[2]))


def test_exact_mismatched_stamp_is_dropped_and_warned(exact):
    mark = exact.status_mark()
    stamp = next(_stamps)
    exact.send(ROWS[4], stamp, stamps=(stamp, stamp + MS // 2, stamp))
    good = next(_stamps)
    exact.send(ROWS[5], good)
    assert_command(exact.wait_command(good), solve(ROWS[5]))
    assert stamp not in exact.commands
    status = exact.wait_status(lambda s: 'dropped' in s.message, start=mark)
    assert status is not None and harness.level(status) == 1
    assert int(harness.key_values(status)['setpoints_dropped']) >= 1


def test_exact_missing_accel_serves_nothing_then_recovers(exact):
    stamp = next(_stamps)
    exact.send(ROWS[6], stamp, skip=('accel',))
    good = next(_stamps)
    exact.send(ROWS[7], good)
    assert_command(exact.wait_command(good), solve(ROWS[7]))
    assert stamp not in exact.commands


def test_exact_set_older_than_the_last_served_is_dropped(exact):
    good = next(_stamps)
    exact.send(ROWS[8], good)
    assert exact.wait_command(good) is not None
    old = good - 5 * MS
    exact.send(ROWS[9], old)
    newer = next(_stamps)
    exact.send(ROWS[10], newer)
    assert exact.wait_command(newer) is not None
    assert old not in exact.commands


# --------------------------------------------------------------------------- latest
def test_latest_missing_twist_and_accel_count_as_zero(latest):
    mark = latest.status_mark()
    stamp = next(_stamps)
    latest.send(ROWS[3], stamp, skip=('twist', 'accel'))
    assert_command(latest.wait_command(stamp), solve(ROWS[3], twist=False, accel=False))
    status = latest.wait_status(lambda s: 'twist missing' in s.message, start=mark)
    assert status is not None and harness.level(status) == 1


def test_latest_uses_the_newest_twist_and_accel(latest):
    stamp = next(_stamps)
    pose, twist, accel = latest.messages(ROWS[4], stamp)
    latest.pubs[1].publish(twist)
    latest.pubs[2].publish(accel)
    time.sleep(0.1)
    mark = latest.status_mark()
    latest.pubs[0].publish(pose)
    assert_command(latest.wait_command(stamp), solve(ROWS[4]))
    # the first status about this setpoint (a periodic one sent before it may report stale)
    status = latest.wait_status(lambda s: not s.message.startswith('stale'), start=mark)
    assert status is not None and harness.level(status) == 0, status
    stamp2 = stamp + 20 * MS                       # within max_setpoint_age: reused
    latest.send(ROWS[5], stamp2, skip=('twist', 'accel'))
    row = ROWS[5].copy()
    twist_accel = slice(Column.TWIST.start, Column.ACCEL.stop)
    row[twist_accel] = ROWS[4][twist_accel]
    assert_command(latest.wait_command(stamp2), solve(row))


def test_latest_twist_older_than_max_age_counts_as_zero(latest):
    stamp = next(_stamps) + 500 * MS
    pose, twist, accel = latest.messages(ROWS[6], stamp)
    twist.header.stamp.sec, twist.header.stamp.nanosec = divmod(stamp - 200 * MS, 10 ** 9)
    latest.pubs[1].publish(twist)
    latest.pubs[2].publish(accel)
    time.sleep(0.1)
    mark = latest.status_mark()
    latest.pubs[0].publish(pose)
    assert_command(latest.wait_command(stamp), solve(ROWS[6], twist=False))
    status = latest.wait_status(lambda s: 'twist missing or older' in s.message, start=mark)
    assert status is not None and harness.level(status) == 1
    for _ in range(60):
        next(_stamps)


def test_latest_wrong_frame_on_the_twist_is_rejected(latest):
    stamp = next(_stamps)
    pose, twist, accel = latest.messages(ROWS[7], stamp)
    twist.header.frame_id = 'odom'
    latest.pubs[1].publish(twist)
    latest.pubs[2].publish(accel)
    time.sleep(0.1)
    mark = latest.status_mark()
    latest.pubs[0].publish(pose)
    status = latest.wait_status(lambda s: harness.level(s) == 2, start=mark)
    assert 'twist frame' in status.message
    assert latest.wait_command(stamp, 0.2) is None
    good = next(_stamps)
    latest.send(ROWS[8], good, skip=('pose',))
    time.sleep(0.1)
    latest.send(ROWS[8], good, skip=('twist', 'accel'))
    assert_command(latest.wait_command(good), solve(ROWS[8]))


def test_latest_a_set_published_together_is_computed_together(latest):
    """Twist, accel and pose published back to back: the pose is computed with that twist."""
    together = 0
    for k in range(40):
        row = ROWS[k % len(ROWS)]
        stamp = next(_stamps)
        pose, twist, accel = latest.messages(row, stamp)
        latest.pubs[1].publish(twist)
        latest.pubs[2].publish(accel)
        latest.pubs[0].publish(pose)
        cmd = latest.wait_command(stamp)
        assert cmd is not None
        together += bool(np.allclose(cmd.effort, solve(row).tau, rtol=0, atol=1e-9))
    # Topics are not ordered with each other over DDS: a rare pose may overtake its twist.
    assert together >= 30, f'{together} of 40 computed with their own twist and accel'
