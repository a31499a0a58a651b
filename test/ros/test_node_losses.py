"""
Setpoints lost between publisher and node: counted, warned, attributed.

A burst far above what the node serves, through KEEP_LAST queues of depth
10, makes the publisher's queue overwrite samples; the node sees the gaps
in the publication sequence numbers. Checked: the node stays alive;
``setpoints_received + setpoints_lost`` accounts for every set sent,
once a later message shows the last gap (``latest``: exactly; ``exact``:
a set whose twist or accel alone was lost is a dropped partial set
instead); a WARN names the loss; a steady rate afterwards is served
again (what is not, is reported); with two publishers on a topic the status says the gaps
cannot be attributed.
"""

import time

from devkit import harness
import numpy as np
import pytest
from upspru_dynamics.core.trajectory import reference_example
from upspru_dynamics.testing import key_values, TopicPeer

DOMAINS = {'exact': 'node_losses_exact', 'latest': 'node_losses_latest'}
ROWS = reference_example()(np.linspace(0.5, 3.5, 50)).data
BURST = 20_000         # complete sets, back to back
_stamp = [time.time_ns() // 1_000_000 * 1_000_000]


def next_stamp():
    _stamp[0] += 1_000_000
    return _stamp[0]


def _node(policy):
    """Make a module fixture: a node with ``sync_policy: policy`` on its domain, its Peer."""
    @pytest.fixture(scope='module')
    def node(tmp_path_factory):
        with harness.serving(tmp_path_factory.mktemp(policy), DOMAINS[policy],
                             f'/test_node_losses_{policy}', {'sync_policy': policy},
                             depth=10) as peer:
            yield peer
    return node


exact = _node('exact')
latest = _node('latest')


def counters(status):
    kv = key_values(status)
    return {k: int(kv[k]) for k in ('setpoints_received', 'setpoints_lost',
                                    'setpoints_dropped', 'commands_published')}


def settled(peer):
    """Return the counters once two statuses in a row agree (nothing left in flight)."""
    return harness.settled(peer, counters)


def burst(peer):
    """
    Send BURST complete sets back to back; return the counters before and after.

    A set served first starts the count (the first message of a publisher
    cannot show what went before); one more follows once the burst has
    settled: sets lost at the very end show as a gap only when a later
    message arrives.
    """
    first = next_stamp()
    peer.send(ROWS[0], first)
    assert peer.wait_command(first, 5.0) is not None, peer.explain(peer.proc)
    before = settled(peer)
    mark = peer.status_mark()
    for k in range(BURST):
        peer.send(ROWS[k % len(ROWS)], next_stamp())
    settled(peer)
    closing = next_stamp()
    peer.send(ROWS[0], closing)
    assert peer.wait_command(closing, 5.0) is not None, peer.explain(peer.proc)
    after = settled(peer)
    after['setpoints_received'] -= 1
    warned = peer.wait_status(lambda s: 'lost between publisher and node' in s.message,
                              start=mark, timeout=0.1)
    return before, after, warned


def paced(peer, count=100, rate=200.0):
    """
    Send ``count`` sets at ``rate`` [Hz]; return the stamps not served and the counters' change.

    200 Hz, not 1 kHz: on a CI machine shared with other jobs the node cannot
    be promised a core (``bench/overload_node.py`` measures 1 kHz after overload).
    """
    before = settled(peer)
    stamps = []
    start = time.monotonic()
    for k in range(count):
        stamps.append(next_stamp())
        peer.send(ROWS[k % len(ROWS)], stamps[-1])
        delay = start + (k + 1) / rate - time.monotonic()
        if delay > 0:
            time.sleep(delay)
    assert peer.wait_command(stamps[-1], 5.0) is not None, peer.explain(peer.proc)
    after = settled(peer)
    missing = [s for s in stamps if s not in peer.commands]
    return missing, {k: after[k] - before[k] for k in after}


def assert_recovered(peer, sent=100, attempts=3):
    """
    After the burst a steady rate is served again, and what is not is reported lost.

    No loss at all cannot be promised on a CI machine whose cores other jobs
    take (a stall of 50 ms overflows a queue of 10 at 200 Hz; seen in CI: 16
    of 100 lost at the start of the paced run); the overload bench measures
    that on a quiet one. So up to ``attempts`` paced runs: one must lose at
    most a tenth, and in every one each set the node did not publish a
    command for is counted lost or dropped. (A command published but missing
    here was lost on the way back: this test's own process starved, seen in
    a loaded run as 11 of 96.) A node that did not recover fails them all.
    """
    runs = []
    for _ in range(attempts):
        missing, change = paced(peer, count=sent)
        unserved = sent - change['commands_published']
        assert unserved <= change['setpoints_lost'] + change['setpoints_dropped'], change
        if len(missing) <= sent // 10:
            return
        runs.append((len(missing), missing[:5], change))
    raise AssertionError(f'more than {sent // 10} of {sent} lost in each paced run: {runs}')


def test_latest_accounts_for_every_pose_of_a_burst(latest):
    before, after, warned = burst(latest)
    received = after['setpoints_received'] - before['setpoints_received']
    lost = after['setpoints_lost'] - before['setpoints_lost']
    assert latest.proc.alive()
    assert received + lost == BURST, (received, lost)
    if lost:
        assert warned is not None, latest.explain()
    assert_recovered(latest)


def test_exact_accounts_for_a_burst_within_its_partial_sets(exact):
    before, after, warned = burst(exact)
    change = {k: after[k] - before[k] for k in after}
    received, lost, dropped = (change['setpoints_received'], change['setpoints_lost'],
                               change['setpoints_dropped'])
    assert exact.proc.alive()
    assert received + lost <= BURST <= received + lost + dropped, change
    assert lost > 0, f'the burst lost nothing: {change} (raise BURST?)'
    assert warned is not None, exact.explain()
    status = exact.statuses[-1]
    assert key_values(status)['loss_attribution'].startswith('sequence gaps'), status
    assert int(key_values(status)['messages_lost']) >= after['setpoints_lost']
    assert_recovered(exact)


def test_two_publishers_on_a_topic_cannot_be_attributed(exact):
    with TopicPeer(exact.node.get_namespace(), harness.domain(DOMAINS['exact'])) as second:
        status = exact.wait_status(
            lambda s: 'cannot attribute' in key_values(s).get('loss_attribution', ''),
            start=exact.status_mark(), timeout=10.0)
        assert status is not None, exact.explain()
        assert 'setpoint/pose' in key_values(status)['loss_attribution']
        second.send(ROWS[0], next_stamp())       # its own numbering: no gap is counted
        before = settled(exact)
        stamp = next_stamp()
        exact.send(ROWS[1], stamp)
        assert exact.wait_command(stamp) is not None
        assert settled(exact)['setpoints_lost'] == before['setpoints_lost']
