"""
dynamics_node's lateness bound at topic level: ``max_latency`` and ``setpoints_late``.

Two nodes in one domain (own namespaces): ``max_latency`` 1 s, and the
default (0, off). Stale sets are stamped a minute in the past (late by any
measure), fresh ones with the wall clock just before publishing (the node
clock is the system clock): with a bound of 1 s a busy host does not make
a fresh set late. Stamps increase within each node (the exact sync drops a
set not newer than the last one served).
"""

import itertools
import time

from devkit import expected, harness
from devkit.integration_topics import point_msg
import numpy as np
import pytest
from upspru_dynamics import RobotModel
from upspru_dynamics.core.trajectory import reference_example
from upspru_dynamics.testing import reliable

DOMAIN = 'node_latency'
MODEL = RobotModel.default()
ROWS = reference_example()(np.linspace(0.5, 3.5, 13)).data
MS = 1_000_000
#: Stale stamps: a minute old, 1 ms apart (increasing).
_stale = itertools.count(time.time_ns() // MS * MS - 60_000 * MS, MS)


def serving(tmp_path_factory, name, parameters):
    """Start a node with ``parameters``; a context yielding its Peer (and a point publisher)."""
    return harness.serving(tmp_path_factory.mktemp(name), DOMAIN, f'/test_node_latency_{name}',
                           parameters)


def with_point_publisher(peer):
    """Give ``peer`` a setpoint/point publisher, matched with the node."""
    from trajectory_msgs.msg import MultiDOFJointTrajectory
    peer.point_pub = peer.node.create_publisher(MultiDOFJointTrajectory, 'setpoint/point',
                                                reliable(100))
    assert harness.wait_for(lambda: peer.point_pub.get_subscription_count() > 0, 15.0)
    return peer


@pytest.fixture(scope='module')
def bounded(tmp_path_factory):
    with serving(tmp_path_factory, 'bounded', {'max_latency': 1.0}) as peer:
        yield with_point_publisher(peer)


@pytest.fixture(scope='module')
def default(tmp_path_factory):
    with serving(tmp_path_factory, 'default', None) as peer:
        yield with_point_publisher(peer)


def late_count(status):
    return int(harness.key_values(status)['setpoints_late'])


def current_late(peer):
    """setpoints_late of the node's next status."""
    status = peer.wait_status(lambda s: 'setpoints_late' in harness.key_values(s),
                              start=peer.status_mark())
    assert status is not None, peer.explain(peer.proc)
    return late_count(status)


def send_fresh(peer, row):
    stamp = time.time_ns()
    peer.send(row, stamp)
    return stamp


def test_stale_sets_are_counted_late_and_not_served_fresh_ones_are(bounded):
    before = current_late(bounded)
    mark = bounded.status_mark()
    stale = [next(_stale) for _ in range(5)]
    for k, stamp in enumerate(stale):
        bounded.send(ROWS[k], stamp)
    status = bounded.wait_status(lambda s: late_count(s) >= before + 5, start=mark)
    assert status is not None, bounded.explain(bounded.proc)
    assert late_count(status) == before + 5
    warned = bounded.wait_status(lambda s: harness.level(s) == 1 and 'max_latency' in s.message,
                                 start=mark)
    assert warned is not None, bounded.explain(bounded.proc)
    # Fresh sets after them are served (the node takes in order: the stale ones were first).
    for row in ROWS[5:9]:
        stamp = send_fresh(bounded, row)
        expected.assert_command(bounded.wait_command(stamp), expected.solve_row(MODEL, row))
    assert not set(stale) & set(bounded.commands)
    # The first served set carries the late note (WARN), a later one is OK again.
    ok = bounded.wait_status(lambda s: harness.level(s) == 0, start=mark, timeout=5.0)
    assert ok is not None, bounded.explain(bounded.proc)
    assert late_count(ok) == before + 5
    assert int(harness.key_values(ok)['setpoints_received']) >= 2   # WARN (note), then OK


def test_a_stale_point_is_late_too(bounded):
    before = current_late(bounded)
    stamp = time.time_ns() - 60_000 * MS
    bounded.point_pub.publish(point_msg(ROWS[3], stamp))
    fresh = time.time_ns()
    bounded.point_pub.publish(point_msg(ROWS[4], fresh))
    expected.assert_command(bounded.wait_command(fresh), expected.solve_row(MODEL, ROWS[4]))
    assert stamp not in bounded.commands
    assert harness.wait_for(lambda: current_late(bounded) == before + 1, 5.0)


def test_default_zero_serves_everything(default):
    assert current_late(default) == 0
    for k in range(5):
        stamp = next(_stale)
        default.send(ROWS[k], stamp)
        expected.assert_command(default.wait_command(stamp), expected.solve_row(MODEL, ROWS[k]))
    point = next(_stale)
    default.point_pub.publish(point_msg(ROWS[6], point))
    expected.assert_command(default.wait_command(point), expected.solve_row(MODEL, ROWS[6]))
    assert current_late(default) == 0
