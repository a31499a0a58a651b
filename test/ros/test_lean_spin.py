"""
``LeanSpinner`` over real DDS: every message served once, promptly, round robin.

The lean loop serves its subscriptions one message each per round, in the
order given; a subscription that had no publisher at the last housekeeping
poll takes part in a round only when the wait found it ready. Checked here
in one process: the spun node in one rclpy context, the publishers on a node
of another context (reliable, deep enough that nothing is dropped by the
history, every message acknowledged before it counts as arrived). The
spinner's ``running()`` is a ``Stepper`` where a test needs the spinner
paused: it blocks between waits until the test grants a turn, so the
spinner stays inside one ``spin_while`` (with the headings of its last poll)
while backlogs are filled. Its own domain (+ offset).
"""

import collections
import itertools
import threading
import time

from devkit import harness
import pytest
import rclpy
from rclpy.duration import Duration
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.serialization import deserialize_message
from std_msgs.msg import UInt32
from upspru_dynamics.nodes.lean_spin import lean_group, LeanSpinner

DOMAIN = 'lean_spin'
NS = '/test_lean_spin'
DEPTH = 500
QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=DEPTH,
                 reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.VOLATILE)
LONG = 30.0                 # [s] a housekeeping period no test reaches
_tags = itertools.count()


class CountingSpinner(LeanSpinner):
    """A LeanSpinner that counts the takes of each subscription and records its polls."""

    def __init__(self, node, subscriptions, names, **options):
        super().__init__(node, subscriptions, **options)
        self.names = {s.handle.pointer: name for s, name in zip(subscriptions, names)}
        self.takes = collections.Counter()
        self.polls = []         # (monotonic time, names with a publisher) of each poll

    def _entries(self):
        wait_set, entries = super()._entries()
        return wait_set, [(handle, self._counted(self.names[handle.pointer], take), *rest)
                          for handle, take, *rest in entries]

    def _counted(self, name, take):
        def counted(msg_type, raw):
            self.takes[name] += 1
            return take(msg_type, raw)
        return counted

    def _sort_heard(self, entries):
        super()._sort_heard(entries)
        self.polls.append((time.monotonic(), {self.names[e[0].pointer] for e in self._heard}))


class Stepper:
    """
    A ``running()`` for ``spin_while`` that lets the spinner take a turn only when granted.

    Between its turns the spinner blocks in here (``idle``): it does not spin,
    and it does not leave ``spin_while`` either.
    """

    def __init__(self):
        self.cond = threading.Condition()
        self.permits = 0
        self.stopped = False
        self.idle = False

    def __call__(self):
        with self.cond:
            self.idle = True
            self.cond.notify_all()
            while not self.permits and not self.stopped:
                self.cond.wait()
            self.idle = False
            if self.stopped:
                return False
            self.permits -= 1
            return True

    def wait_idle(self, timeout=10.0):
        """Wait until the spinner is blocked in here; True if so."""
        end = time.monotonic() + timeout
        with self.cond:
            while not (self.idle and not self.permits):
                left = end - time.monotonic()
                if left <= 0:
                    return False
                self.cond.wait(left)
            return True

    def step(self, timeout=10.0):
        """Grant one turn (one wait and what it serves); wait until it is over."""
        assert self.wait_idle(timeout), 'the spinner is not waiting for a turn'
        with self.cond:
            self.permits = 1
            self.idle = False
            self.cond.notify_all()
        assert self.wait_idle(timeout), 'the turn did not end'

    def stop(self):
        """Make ``running()`` false from now on."""
        with self.cond:
            self.stopped = True
            self.cond.notify_all()


class Rig:
    """A node with lean subscriptions (one context), publishers on another; a spinner thread."""

    def __init__(self, names, raw=()):
        tag = f'r{next(_tags)}_{time.monotonic_ns() % 10 ** 6}'
        self.contexts = []
        self.node = self._node(f'lean_{tag}')
        self.peer = self._node(f'peer_{tag}')
        self.names = list(names)
        self.topics = {name: f'{tag}/{name}' for name in names}
        self.lock = threading.Condition()
        self.log = []           # (name, data) in callback order
        self.raw = set(raw)
        self.subs = {name: self.node.create_subscription(
            UInt32, self.topics[name], self._recorder(name), QOS, callback_group=lean_group(),
            raw=name in self.raw) for name in names}
        self.pubs = {}
        self.thread = self.error = self.spinner = self.running = None
        self.closing = False

    def _node(self, name):
        context = rclpy.Context()
        rclpy.init(context=context, domain_id=harness.domain(DOMAIN))
        self.contexts.append(context)
        return rclpy.create_node(name, namespace=NS, context=context)

    def _recorder(self, name):
        raw = name in self.raw

        def record(msg):
            if raw:
                assert type(msg) is bytes, type(msg)
                msg = deserialize_message(msg, UInt32)
            with self.lock:
                self.log.append((name, msg.data))
                self.lock.notify_all()
        return record

    def publisher(self, name, timeout=15.0):
        """Make the publisher of ``name``; wait until both ends have matched."""
        pub = self.pubs[name] = self.peer.create_publisher(UInt32, self.topics[name], QOS)
        sub = self.subs[name]
        assert harness.wait_for(
            lambda: pub.get_subscription_count() > 0 and sub.get_publisher_count() > 0,
            timeout), f'{name}: publisher and subscription never matched'
        return pub

    def publish(self, name, values, acked=True):
        """Publish ``values`` on ``name``; with ``acked``, wait until the reader has them."""
        pub = self.pubs[name]
        for value in values:
            pub.publish(UInt32(data=value))
        if acked:
            assert pub.wait_for_all_acked(Duration(seconds=10.0)), f'{name}: not acknowledged'

    def spin(self, running, period=LONG, subscriptions=None):
        """Spin a CountingSpinner over the subscriptions (in ``names`` order) in a thread."""
        names = subscriptions or self.names
        self.spinner = CountingSpinner(self.node, [self.subs[n] for n in names], names,
                                       housekeeping_period=period)

        self.running = running

        def run():
            try:
                self.spinner.spin_while(lambda: not self.closing and running())
            except BaseException as exc:        # shown by the test, not lost in the thread
                self.error = exc
        self.thread = threading.Thread(target=run, daemon=True)
        self.thread.start()
        return self.spinner

    def received(self, name=None):
        """Return what was served (the data of ``name``, or all as pairs), in callback order."""
        with self.lock:
            return [d for n, d in self.log if n == name] if name else list(self.log)

    def wait_count(self, count, timeout=10.0):
        """Wait until ``count`` messages have been served in all; True if so."""
        end = time.monotonic() + timeout
        with self.lock:
            while len(self.log) < count:
                left = end - time.monotonic()
                if left <= 0:
                    return False
                self.lock.wait(left)
            return True

    def leftover(self):
        """Return the names whose subscription still has a message to take (taken here)."""
        return [name for name, sub in self.subs.items()
                if sub.handle.take_message(UInt32, sub.raw) is not None]

    def close(self):
        """Stop the spinner (the context's shutdown wakes it), destroy everything."""
        self.closing = True
        if isinstance(self.running, Stepper):
            self.running.stop()
        for context in self.contexts:
            rclpy.try_shutdown(context=context)
        if self.thread is not None:
            self.thread.join(5.0)
            assert not self.thread.is_alive(), 'the spinner did not stop'
        if self.spinner is not None:
            self.spinner.shutdown()
        self.node.destroy_node()
        self.peer.destroy_node()


@pytest.fixture
def rig():
    rigs = []

    def make(names, **options):
        rigs.append(Rig(names, **options))
        return rigs[-1]
    yield make
    for made in rigs:
        made.close()


def round_robin(order, counts, offsets=None):
    """Return the (name, data) a backlog of ``counts`` is served in: one each per round."""
    offsets = offsets or {}
    out = []
    for k in range(max(counts.values())):
        out += [(name, offsets.get(name, 0) + k) for name in order if k < counts.get(name, 0)]
    return out


def test_a_publisher_after_the_last_poll_is_served_at_once_in_order(rig):
    r = rig(['steady', 'late'])
    r.publisher('steady')
    stop = threading.Event()
    spinner = r.spin(lambda: not stop.is_set(), period=LONG)
    assert harness.wait_for(lambda: len(spinner.polls) == 1, 10.0), 'no first poll'
    assert spinner.polls[0][1] == {'steady'}
    # Before 'late' has a publisher: it is never ready, and never taken.
    r.publish('steady', range(5))
    assert r.wait_count(5), r.received()
    assert spinner.takes['late'] == 0, spinner.takes
    r.publisher('late')
    n, sent, arrived = 60, {}, {}
    pub = r.pubs['late']
    with r.lock:
        start = len(r.log)
    for k in range(n):                          # a burst, then paced messages
        sent[k] = time.monotonic()
        pub.publish(UInt32(data=k))
        if k >= 40:
            with r.lock:
                assert r.lock.wait_for(lambda: len(r.log) > start + k, 5.0), \
                    f'message {k} of the late publisher not served within 5 s'
                arrived[k] = time.monotonic()
    assert r.wait_count(start + n, 10.0), r.received('late')
    done = time.monotonic()
    assert r.error is None, r.error
    assert r.received('late') == list(range(n))
    assert r.received('steady') == list(range(5))
    # No poll since the one before the publisher: it was served as one without a publisher.
    assert len(spinner.polls) == 1, spinner.polls
    assert done - sent[0] < LONG / 6, f'the burst took {done - sent[0]:.2f} s'
    latency = max(arrived[k] - sent[k] for k in arrived)
    assert latency < 2.0, f'a paced message waited {latency:.2f} s (housekeeping: {LONG} s)'
    stop.set()


def test_a_backlog_is_served_round_robin_in_the_given_order(rig):
    order = ['a', 'b', 'late', 'c', 'never']
    r = rig(order, raw=['late'])
    for name in ('a', 'b', 'c'):
        r.publisher(name)
    stepper = Stepper()
    spinner = r.spin(stepper, period=LONG)
    r.publish('a', [1000])                      # the first turn polls and serves this
    stepper.step()
    assert r.received() == [('a', 1000)]
    assert [heard for _, heard in spinner.polls] == [{'a', 'b', 'c'}]
    r.publisher('late')                          # after the poll: 'late' counts as unheard
    counts = {'a': 6, 'b': 6, 'late': 6, 'c': 4}
    for name, count in counts.items():
        r.publish(name, range(count))
    spinner.takes.clear()
    stepper.step()                               # one wait: the whole backlog
    assert r.error is None, r.error
    served = r.received()[1:]
    assert served == round_robin(order, counts), served
    assert len(spinner.polls) == 1, 'a poll happened: the case was not the one meant'
    rounds = max(counts.values()) + 1            # the last round takes nothing
    assert spinner.takes == {name: rounds for name in counts}, spinner.takes
    assert r.leftover() == []
    stepper.stop()
    r.thread.join(5.0)
    assert not r.thread.is_alive(), 'spin_while did not return when running() was false'


def test_a_subscription_whose_publisher_is_gone_still_has_its_messages_served(rig):
    order = ['a', 'gone', 'b']
    r = rig(order)
    for name in order:
        r.publisher(name)
    r.publish('gone', range(3))
    r.peer.destroy_publisher(r.pubs.pop('gone'))
    sub = r.subs['gone']
    assert harness.wait_for(lambda: sub.get_publisher_count() == 0, 10.0)
    r.publish('a', range(3))
    r.publish('b', range(10, 13))
    stepper = Stepper()
    spinner = r.spin(stepper, period=LONG)
    stepper.step()                               # polls ('gone': no publisher), then serves
    assert r.error is None, r.error
    assert [heard for _, heard in spinner.polls] == [{'a', 'b'}]
    counts = {'a': 3, 'gone': 3, 'b': 3}
    assert r.received() == round_robin(order, counts, {'b': 10}), r.received()
    assert r.leftover() == []
    stepper.stop()


def test_nothing_is_taken_twice_nor_left_when_running_turns_false(rig):
    order = ['a', 'b', 'c', 'late']
    r = rig(order)
    for name in ('a', 'b', 'c'):
        r.publisher(name)
    stop = threading.Event()
    spinner = r.spin(lambda: not stop.is_set(), period=0.003)   # polls cut rounds short
    assert harness.wait_for(lambda: spinner.polls, 10.0)
    n = 300
    counts = dict.fromkeys(order, n)

    def publish_all(names, start, stop_at):
        for k in range(start, stop_at, 20):
            for name in names:
                r.publish(name, range(k, min(k + 20, stop_at)), acked=False)

    publish_all(('a', 'b', 'c'), 0, n // 2)
    r.publisher('late')
    publish_all(['late'], 0, n // 2)
    publish_all(order, n // 2, n)
    for pub in r.pubs.values():
        assert pub.wait_for_all_acked(Duration(seconds=10.0))
    assert r.wait_count(sum(counts.values()), 20.0), collections.Counter(
        name for name, _ in r.received())
    stop.set()
    r.thread.join(5.0)
    assert not r.thread.is_alive(), 'spin_while did not return when running() was false'
    assert r.error is None, r.error
    for name in order:
        assert r.received(name) == list(range(n)), name
    assert len(r.received()) == sum(counts.values())
    assert r.leftover() == []
