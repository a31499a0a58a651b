"""
Helpers for topic-level tests of dynamics_node: a mock setpoint publisher, a command recorder.

For integrators' own tests over real DDS (and ours): nothing here needs a
checkout of this repository, only the installed package and rclpy.

- ``SetpointPublisher(node)``: publishers of ``setpoint/pose``, ``twist``,
  ``accel`` and ``wrench`` on ``node``; ``send(row, stamp_ns)`` publishes
  one setpoint set from a ``PlatformState.data`` row (31,).
- ``CommandRecorder(node)``: records ``actuator/command`` (by stamp [ns]),
  ``actuator/effort_breakdown`` and the statuses on ``/diagnostics``;
  ``wait_command(stamp_ns)``, ``wait_status(predicate)``.
- ``TopicPeer(namespace, domain_id)``: both on a node of its own (its own
  rclpy context, spun in a thread); a context manager;
  ``wait_matched()`` waits until the node under test hears it.
- ``key_values(status)``, ``level(status)``, ``counts_all(status, keys)``:
  a DiagnosticStatus read;
  ``spin_in_thread(executor, context)``: spin until the context shuts down.

This module imports rclpy (the dynamics core does not).
"""

import threading
import time

from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import AccelStamped, PoseStamped, TwistStamped, WrenchStamped
from msg_adapters import fill_setpoint, stamp_ns
import rclpy
from rclpy.executors import SingleThreadedExecutor
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray
from upspru_dynamics.core.units import NS_PER_S

SETPOINT_TOPICS = ('pose', 'twist', 'accel', 'wrench')
# The node's status keys for the outputs a CommandRecorder records.
OUTPUT_KEYS = ('actuator_command_subscribers', 'actuator_effort_breakdown_subscribers')


def reliable(depth):
    """Return the QoS of the node's topics: reliable, keep last ``depth``."""
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=depth,
                      reliability=ReliabilityPolicy.RELIABLE)


def set_stamp(msg, stamp):
    """Set ``msg.header.stamp`` to ``stamp`` [ns]."""
    msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(int(stamp), NS_PER_S)


def key_values(status):
    """Return a DiagnosticStatus's values as a dict."""
    return {kv.key: kv.value for kv in status.values}


def counts_all(status, keys):
    """Say whether ``status`` reports a count above 0 for each of ``keys`` (a wiring check)."""
    values = key_values(status)
    return all(int(values.get(key, 0)) > 0 for key in keys)


def level(status):
    """Return a DiagnosticStatus's level as an int (0 OK, 1 WARN, 2 ERROR)."""
    return status.level[0] if isinstance(status.level, bytes) else int(status.level)


def spin_in_thread(executor, context):
    """Spin ``executor`` in a daemon thread until ``context`` shuts down; return the thread."""
    def spin():
        try:
            while context.ok():
                executor.spin_once(timeout_sec=0.05)
        except Exception:       # ExternalShutdownException, or a context shut down mid-way
            pass
    thread = threading.Thread(target=spin, daemon=True)
    thread.start()
    return thread


class SetpointPublisher:
    """Publishes setpoints on ``node``: ``pubs`` are pose, twist, accel, wrench publishers."""

    def __init__(self, node, depth=100):
        qos = reliable(depth)
        self.pubs = [node.create_publisher(kind, f'setpoint/{name}', qos) for kind, name in
                     zip((PoseStamped, TwistStamped, AccelStamped, WrenchStamped),
                         SETPOINT_TOPICS)]

    @staticmethod
    def messages(row, stamp_ns, frame='base'):
        """Make pose, twist and accel messages of a state data row (31,) at ``stamp_ns``."""
        msgs = PoseStamped(), TwistStamped(), AccelStamped()
        for msg in msgs:
            msg.header.frame_id = frame
            set_stamp(msg, stamp_ns)
        fill_setpoint(row, *msgs)
        return msgs

    def send(self, row, stamp_ns, frames=('base', 'base', 'base'), stamps=None, skip=()):
        """
        Publish the setpoint ``row`` (31,) at ``stamp_ns`` as a pose, a twist and an accel.

        ``frames`` / ``stamps``: per message; ``skip``: names ('pose', 'twist',
        'accel') not to publish (a partial set).
        """
        for k, msg in enumerate(self.messages(row, stamp_ns)):
            msg.header.frame_id = frames[k]
            if stamps is not None:
                set_stamp(msg, stamps[k])
            if SETPOINT_TOPICS[k] not in skip:
                self.pubs[k].publish(msg)

    def send_wrench(self, force, moment, frame='base', settle=0.05):
        """Publish a wrench [N, N m] at the platform COM; give the node ``settle`` s."""
        msg = WrenchStamped()
        msg.header.frame_id = frame
        f, m = msg.wrench.force, msg.wrench.torque
        f.x, f.y, f.z = (float(v) for v in force)
        m.x, m.y, m.z = (float(v) for v in moment)
        self.pubs[3].publish(msg)
        time.sleep(settle)


class CommandRecorder:
    """
    Records what the node publishes, under ``lock`` (a Condition notified on each message).

    ``commands``: stamp [ns] -> the last JointState with it; ``command_log``:
    every command in arrival order; ``breakdowns``; ``statuses``: every
    DiagnosticStatus on /diagnostics, or with ``namespace`` only those of
    nodes in it (their ``node`` key: several nodes share /diagnostics).
    """

    def __init__(self, node, command_topic='actuator/command', depth=100, namespace=None):
        qos = reliable(depth)
        self.namespace = namespace
        self.lock = threading.Condition()
        self.commands = {}
        self.command_log = []
        self.breakdowns = []
        self.statuses = []
        self.command_sub = node.create_subscription(JointState, command_topic,
                                                    self._on_command, qos)
        node.create_subscription(Float64MultiArray, 'actuator/effort_breakdown',
                                 self._on_breakdown, qos)
        self.diagnostics_sub = node.create_subscription(DiagnosticArray, '/diagnostics',
                                                        self._on_diagnostics, 100)

    def _on_command(self, msg):
        with self.lock:
            self.commands[stamp_ns(msg.header.stamp)] = msg
            self.command_log.append(msg)
            self.lock.notify_all()

    def _on_breakdown(self, msg):
        with self.lock:
            self.breakdowns.append(msg)
            self.lock.notify_all()

    def _on_diagnostics(self, msg):
        statuses = msg.status if self.namespace is None else [
            s for s in msg.status
            if key_values(s).get('node', '').rpartition('/')[0] == self.namespace]
        with self.lock:
            self.statuses.extend(statuses)
            self.lock.notify_all()

    def wait_command(self, stamp_ns, timeout=5.0):
        """Return the command with ``stamp_ns``, or None after ``timeout`` s."""
        end = time.monotonic() + timeout
        with self.lock:
            while stamp_ns not in self.commands:
                left = end - time.monotonic()
                if left <= 0:
                    return None
                self.lock.wait(left)
            return self.commands[stamp_ns]

    def wait_status(self, predicate, timeout=5.0, start=0):
        """Return the first status from index ``start`` on satisfying ``predicate``, or None."""
        end = time.monotonic() + timeout
        with self.lock:
            index = start
            while True:
                while index < len(self.statuses):
                    if predicate(self.statuses[index]):
                        return self.statuses[index]
                    index += 1
                left = end - time.monotonic()
                if left <= 0:
                    return None
                self.lock.wait(left)

    def status_mark(self):
        """Return the index of the next status to arrive (for ``wait_status(start=...)``)."""
        with self.lock:
            return len(self.statuses)

    def explain(self, proc=None):
        """Return the last statuses (and ``proc.output()``'s tail) for an assertion message."""
        with self.lock:
            lines = [f'{level(s)} {s.message}' for s in self.statuses[-6:]]
        if proc is not None:
            lines.append(proc.output()[-2000:])
        return '\n'.join(lines)


class TopicPeer(SetpointPublisher, CommandRecorder):
    """
    A SetpointPublisher and a CommandRecorder on a node of their own, spun in a thread.

    ``namespace``: the node under test's (only statuses of nodes in it are
    recorded); ``domain_id``: its ROS_DOMAIN_ID (None: the environment's).
    Use as a context manager, or ``close()``.
    """

    def __init__(self, namespace='', domain_id=None, command_topic='actuator/command',
                 depth=100):
        self.context = rclpy.Context()
        rclpy.init(context=self.context, domain_id=domain_id)
        self.node = rclpy.create_node('test_peer', namespace=namespace.rstrip('/'),
                                      context=self.context)
        SetpointPublisher.__init__(self, self.node, depth)
        ns = self.node.get_namespace()
        CommandRecorder.__init__(self, self.node, command_topic, depth,
                                 namespace='' if ns == '/' else ns)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self._thread = spin_in_thread(self.executor, self.context)

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    def close(self):
        """Shut the peer down."""
        rclpy.try_shutdown(context=self.context)
        self._thread.join(2.0)
        self.executor.shutdown(0.5)
        self.node.destroy_node()

    def wait_matched(self, timeout=15.0, wrench=True):
        """
        Wait until this peer and the node have discovered each other, both ways; True if so.

        Our side: our publishers see the node's subscriptions, our subscriptions
        its publishers. The node's side: its status counts a publisher on each
        setpoint topic (``<topic>_publishers``) and a subscription on each output
        we record (``actuator_command_subscribers``, ...); a message sent before
        that could be lost (DDS matches each side on its own, and a volatile
        reader skips what it has not matched). ``wrench``: the wrench topic too.
        """
        end = time.monotonic() + timeout
        topics = SETPOINT_TOPICS if wrench else SETPOINT_TOPICS[:3]
        pubs = self.pubs[:len(topics)]
        while time.monotonic() < end:
            if all(p.get_subscription_count() > 0 for p in pubs) and \
                    self.command_sub.get_publisher_count() > 0 and \
                    self.diagnostics_sub.get_publisher_count() > 0:
                break
            time.sleep(0.05)
        else:
            return False
        time.sleep(0.2)          # the only wait where several nodes share /diagnostics

        keys = [f'{t}_publishers' for t in topics] + list(OUTPUT_KEYS)

        return self.wait_status(lambda status: counts_all(status, keys),
                                timeout=max(end - time.monotonic(), 0.5)) is not None


__all__ = ['CommandRecorder', 'counts_all', 'key_values', 'level', 'reliable',
           'SetpointPublisher', 'set_stamp', 'spin_in_thread', 'TopicPeer']
