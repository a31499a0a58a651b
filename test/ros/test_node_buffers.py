"""
dynamics_node's buffers stay bounded.

100,000 twists that never match a pose: the exact-sync buffer
(``partial_sets`` in the watchdog's key values) stays within its capacity
and the node's resident memory stays flat; 10,000 rejected setpoints: the
log stays a few lines (warnings are rate-limited); the node still serves.
"""

from pathlib import Path
import time

from devkit import expected, harness
from geometry_msgs.msg import TwistStamped
import numpy as np
import pytest
from upspru_dynamics.core.state import Column
from upspru_dynamics.core.trajectory import reference_example
from upspru_dynamics.core.units import NS_PER_S

DOMAIN = 'node_buffers'
NS = '/test_node_buffers'
CAPACITY = 32                       # ExactSync's bound on partial sets
ROWS = reference_example()(np.linspace(0.0, 4.0, 41)).data
_stamps = iter(range(1_600_000_000 * NS_PER_S, 1_700_000_000 * NS_PER_S, 1_000_000))


def rss_kib(pid):
    for line in Path(f'/proc/{pid}/status').read_text().splitlines():
        if line.startswith('VmRSS:'):
            return int(line.split()[1])
    raise RuntimeError('no VmRSS')


@pytest.fixture(scope='module')
def peer(tmp_path_factory):
    prefix = harness.install_prefix()
    params = tmp_path_factory.mktemp('buffers') / 'params.yaml'
    params.write_text('/**:\n  ros__parameters:\n    qos:\n      depth: 1000\n'
                      '    diagnostics_rate: 50.0\n')
    proc = harness.NodeProcess([harness.executable(prefix, 'dynamics_node'), '--ros-args',
                                '--params-file', params, '-r', f'__ns:={NS}'],
                               env=harness.ros_env(DOMAIN, prefix))
    with harness.peer_of(proc, DOMAIN, NS, wrench=False, depth=1000) as client:
        yield client


def assert_served(peer, row):
    stamp = next(_stamps)
    peer.send(row, stamp)
    cmd = peer.wait_command(stamp, 5.0)
    assert cmd is not None, peer.explain(peer.proc)
    np.testing.assert_allclose(cmd.effort, expected.owed(row).tau, rtol=0, atol=1e-9)


def latest_values(peer, timeout=2.0):
    status = peer.wait_status(lambda s: True, start=peer.status_mark(), timeout=timeout)
    assert status is not None
    return harness.key_values(status)


def send_twists(peer, count, chunk=900):
    """
    Publish ``count`` twists at fresh stamps (no pose, no accel), paced.

    After each chunk, wait until the node has taken it all (dropped +
    buffered grew by the chunk) so the depth-1000 queues never overwrite.
    Returns the ``partial_sets`` values seen.
    """
    msg = TwistStamped()
    msg.header.frame_id = 'base'
    msg.twist.linear.z = 0.01
    pub = peer.pubs[1]
    kv = latest_values(peer)
    base = int(kv['setpoints_dropped']) + int(kv['partial_sets'])
    partial = []
    sent = 0
    while sent < count:
        n = min(chunk, count - sent)
        for _ in range(n):
            msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(next(_stamps), NS_PER_S)
            pub.publish(msg)
        sent += n
        end = time.monotonic() + 10.0
        while time.monotonic() < end:
            kv = latest_values(peer)
            partial.append(int(kv['partial_sets']))
            if int(kv['setpoints_dropped']) + int(kv['partial_sets']) >= base + sent:
                break
    return partial, int(kv['setpoints_dropped']) + int(kv['partial_sets']) - base


def test_unmatched_twists_keep_buffer_and_memory_flat(peer):
    assert_served(peer, ROWS[10])
    assert int(latest_values(peer)['partial_sets']) == 0
    partial, taken = send_twists(peer, 10_000)       # warm-up: the buffer fills to capacity
    rss_warm = rss_kib(peer.proc.proc.pid)
    more, taken_more = send_twists(peer, 90_000)
    partial += more
    kv = latest_values(peer)
    rss_end = rss_kib(peer.proc.proc.pid)
    print(f'partial_sets max {max(partial)}, twists taken {taken + taken_more}, dropped '
          f'{kv["setpoints_dropped"]}, RSS {rss_warm} -> {rss_end} KiB')
    assert max(partial) <= CAPACITY
    assert taken + taken_more == 100_000                 # the node saw every one
    assert rss_end - rss_warm < 1024, f'RSS grew {rss_end - rss_warm} KiB'
    assert int(kv['setpoints_received']) == 1           # none of them was a setpoint
    assert_served(peer, ROWS[11])                        # and the node still serves
    assert latest_values(peer)['partial_sets'] == '0'


def test_rejections_and_drops_keep_the_log_bounded(peer):
    before = len(peer.proc.output())
    row = ROWS[12].copy()
    row[Column.AZ] = float('nan')
    start = time.monotonic()
    for k in range(10_000):
        peer.send(row, next(_stamps))
        if k % 900 == 899:
            assert_served(peer, ROWS[12])                # paced by a barrier
    took = time.monotonic() - start
    assert_served(peer, ROWS[13])
    grown = peer.proc.output()[before:]
    lines = [line for line in grown.splitlines() if line.strip()]
    print(f'{len(lines)} log lines for 10,000 rejections in {took:.1f} s')
    assert len(lines) <= took / 1.0 + 3, grown[-2000:]   # at most one a second
    assert peer.proc.alive()
