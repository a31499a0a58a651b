"""
A lean spin loop for the real-time subscriptions, beside a standard executor.

rclpy's executors rebuild a wait set of every entity of the node (the six
parameter services, timers, guard conditions) and wrap each callback in a
task for every message. ``LeanSpinner`` instead waits on one reused wait
set holding only the real-time subscriptions, drains the ready ones round
robin (one message of each in turn, in the order given; a subscription that
had no publisher at the last poll only when the wait found it ready) and
calls their callbacks directly; the rest of the node (parameter services, QoS events, the
diagnostics timer) is served by a SingleThreadedExecutor polled every
``housekeeping_period`` s, and when one of the node's timers is due, also
in the middle of a backlog. A poll costs ~0.5 ms (rclpy rebuilds the wait
set of every service, timer and event handler): polled every 10 ms, it was
about 50 us of CPU per setpoint at 1 kHz. All in one thread, so callbacks
never run concurrently.

Subscriptions served here must be created with ``callback_group=lean_group()``
(a group the standard executor never takes). They are given as a
``Realtime``: the subscriptions in serving order, each with an optional
info callback that receives each message's info (a dict with
``publication_sequence_number``, ...) just before its callback. A managed
node keeps one (``nodes.managed.ManagedNode.realtime``), fills it when it
creates its topics and clears it when it destroys them; every change bumps
its ``generation``, and the spinner takes the subscriptions afresh at its
next turn. A plain list of subscriptions is a ``Realtime`` that never
changes. A subscription created with ``raw=True`` gets the serialized
message (bytes), as from an executor. ``instrument`` (optional, for the
profile benches) replaces the take, callback and info callback of each
subscription served: ``instrument(subscription, take, callback, info)``
returns the three to use.

``make_spinner(node, kind)`` makes what spins a node: ``LeanSpinner`` (of
the node's ``realtime``) or rclpy's SingleThreadedExecutor, as
``spinner_kind()`` (``UPSPRU_EXECUTOR``, one of ``SPINNERS``) says.
"""

import os
import time

from rclpy.callback_groups import CallbackGroup
from rclpy.event_handler import EventHandler
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
from upspru_dynamics.core.units import NS_PER_S, S_PER_NS
from upspru_dynamics.nodes.node_parameters import ParameterError
from upspru_dynamics.nodes.process import shutting_down


MIN_HOUSEKEEPING = 0.001     # [s]: a due timer the poll did not run is polled for again


class _LeanGroup(CallbackGroup):
    """
    Callback group whose subscriptions the standard executors leave alone.

    Their QoS event handlers (``message_lost``, ...) are the housekeeping
    executor's: rare, and not worth a place in the lean wait set.
    """

    def can_execute(self, entity):
        return isinstance(entity, EventHandler)

    def beginning_execution(self, entity):
        return isinstance(entity, EventHandler)

    def ending_execution(self, entity):
        pass


def lean_group():
    """Make a callback group for subscriptions that ``LeanSpinner`` serves."""
    return _LeanGroup()


class Realtime:
    """
    The subscriptions a ``LeanSpinner`` serves, in serving order, with their info callbacks.

    ``add`` one (its info callback: None for none), ``clear`` them all; each
    change bumps ``generation``.
    """

    __slots__ = ('subscriptions', 'infos', 'generation')

    def __init__(self, subscriptions=()):
        """Hold ``subscriptions`` (none by default), without info callbacks."""
        self.subscriptions, self.infos, self.generation = [], [], 0
        for subscription in subscriptions:
            self.add(subscription)

    def add(self, subscription, info=None):
        """Serve ``subscription`` after those added before (``info``: its info callback)."""
        self.subscriptions.append(subscription)
        self.infos.append(info)
        self.generation += 1
        return subscription

    def clear(self):
        """Serve none (the subscriptions were destroyed)."""
        self.subscriptions, self.infos = [], []
        self.generation += 1


class LeanSpinner:
    """Serves ``realtime``'s subscriptions from a lean loop; the rest of ``node`` as usual."""

    def __init__(self, node, realtime, housekeeping_period=0.05, instrument=None):
        self.node = node
        self.context = node.context
        self.realtime = realtime if isinstance(realtime, Realtime) else Realtime(realtime)
        self.instrument = instrument
        self._generation = None
        self.subscriptions, self.info_callbacks = [], []
        self.period = float(housekeeping_period)
        self._heard, self._unheard, self._heard_of = [], set(), None     # see _sort_heard
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(node)
        with self.context.handle:
            self._wake = _rclpy.GuardCondition(self.context.handle)
        self.context.on_shutdown(self._wake.trigger_guard_condition)

    def spin(self):
        """Run until the context shuts down (ExternalShutdownException) or Ctrl-C."""
        self.spin_while(self.context.ok)
        raise ExternalShutdownException()

    def spin_while(self, running):
        """Serve while ``running()`` is true (checked between waits); return when it is not."""
        context = self.context
        wait_set, entries = self._entries()
        next_housekeeping = 0.0
        realtime = self.realtime
        while running():
            try:
                if realtime.generation != self._generation:
                    wait_set, entries = self._entries()
                next_housekeeping = self._spin_once(wait_set, entries, next_housekeeping)
            except Exception:
                if not shutting_down(context):
                    raise
                break           # SIGINT / SIGTERM shut the context down mid-way (take, publish)

    def _entries(self):
        """
        Return the wait set and the entries of the subscriptions ``realtime`` holds now.

        An entry: (handle, take, raw, msg_type, callback, info callback), ``take``
        the handle's bound ``take_message``; ``instrument`` may replace the take,
        the callback and the info callback.
        """
        realtime = self.realtime
        self._generation = realtime.generation
        self.subscriptions = list(realtime.subscriptions)
        self.info_callbacks = list(realtime.infos)
        instrument = self.instrument
        entries = []
        for s, info in zip(self.subscriptions, self.info_callbacks):
            take, callback = s.handle.take_message, s.callback
            if instrument is not None:
                take, callback, info = instrument(s, take, callback, info)
            entries.append((s.handle, take, s.raw, s.msg_type, callback, info))
        with self.context.handle:
            wait_set = _rclpy.WaitSet(len(entries), 1, 0, 0, 0, 0, self.context.handle)
        return wait_set, entries

    def _spin_once(self, wait_set, entries, next_housekeeping):
        """Housekeeping when due, one wait, then serve what is ready; the next due time."""
        now = time.monotonic()
        if now >= next_housekeeping:
            self.executor.spin_once(timeout_sec=0.0)
            next_housekeeping = now + self._until_housekeeping()
            if self.realtime.generation != self._generation:
                return next_housekeeping        # a transition changed the subscriptions
            self._sort_heard(entries)
        elif self._heard_of is not entries:     # entries rebuilt since (a transition)
            self._sort_heard(entries)
        wait_set.clear_entities()
        for handle, *_ in entries:
            wait_set.add_subscription(handle)
        wait_set.add_guard_condition(self._wake)
        wait_set.wait(max(int((next_housekeeping - time.monotonic()) * NS_PER_S), 0))
        ready = wait_set.get_ready_entities('subscription')
        if not ready:
            return next_housekeeping
        turn = self._heard
        if self._unheard and not self._unheard.isdisjoint(ready):
            turn = [e for e in entries if e[0].pointer not in self._unheard
                    or e[0].pointer in ready]
        context_ok = self.context.ok
        # Round robin, one message per subscription a turn: a backlog of sets (after a
        # stall, or a burst) completes set by set in stamp order instead of piling up one
        # topic's messages as partial sets (bounded, then dropped). Every subscription with
        # a publisher gets its turn in each round (one that had nothing may have received
        # since), until a round takes nothing or the housekeeping is due: a backlog that
        # does not drain (the machine serves slower than the messages come) must not starve
        # the diagnostics timer, the parameter services or the shutdown. A subscription
        # without a publisher at the last poll (most of the integration inputs, usually)
        # takes part only when this wait found it ready: an empty take costs ~1 us, and
        # 7 subscriptions made ~19 of them per set.
        taking = True
        realtime, generation = self.realtime, self._generation
        while taking and context_ok():
            taking = False
            if realtime.generation != generation:
                break           # a transition destroyed or made the subscriptions
            for _, take, raw, msg_type, callback, on_info in turn:
                taken = take(msg_type, raw)
                if taken is not None:
                    if on_info is not None:
                        on_info(taken[1])
                    callback(taken[0])
                    taking = True
            if time.monotonic() >= next_housekeeping:
                break
        return next_housekeeping

    def _sort_heard(self, entries):
        """Split ``entries`` by whether their subscription has a publisher (at each poll)."""
        heard, unheard = [], set()
        for entry in entries:
            if entry[0].get_publisher_count():
                heard.append(entry)
            else:
                unheard.add(entry[0].pointer)
        self._heard, self._unheard, self._heard_of = heard, unheard, entries

    def _until_housekeeping(self):
        """Return the seconds to the next poll: the period, or less when a timer is due."""
        wait = self.period
        for timer in self.node.timers:
            left = None if timer.is_canceled() else timer.time_until_next_call()
            if left is not None and left * S_PER_NS < wait:
                wait = max(left * S_PER_NS, MIN_HOUSEKEEPING)
        return wait

    def shutdown(self, timeout_sec=0.5):
        """Release the executor (as ``Executor.shutdown``)."""
        self.executor.shutdown(timeout_sec)


# rclpy's experimental EventsExecutor is not offered: in rclpy 7.1.6 its spin() never
# fires a timer (measured: a 0.1 s timer 0 times in 1 s), so no status would be published.
SPINNERS = ('lean', 'single')


def spinner_kind():
    """Return ``UPSPRU_EXECUTOR`` (default 'lean'); ParameterError if it is none of SPINNERS."""
    kind = os.environ.get('UPSPRU_EXECUTOR', 'lean')
    if kind not in SPINNERS:
        allowed = ', '.join(SPINNERS)
        raise ParameterError(f'environment variable UPSPRU_EXECUTOR = {kind!r} is not one of '
                             f'{allowed}')
    return kind


def make_spinner(node, kind):
    """
    Make what spins the node: 'lean' (LeanSpinner) or 'single' (SingleThreadedExecutor).

    The lean spinner serves the node's ``realtime`` (a ``Realtime``), as it is
    after each lifecycle transition.
    """
    if kind == 'lean':
        return LeanSpinner(node, node.realtime)
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    return executor


__all__ = ['lean_group', 'LeanSpinner', 'make_spinner', 'MIN_HOUSEKEEPING', 'Realtime',
           'spinner_kind', 'SPINNERS']
