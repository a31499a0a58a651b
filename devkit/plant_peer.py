"""
A test peer of plant_node: commands out, joint states and the plant's pose in.

For the plant's topic tests. ``CommandPeer`` publishes ``actuator/command``
and records ``joint_states`` (by stamp), ``sim/platform_pose`` (by stamp) and
the plant's statuses; ``matched(proc, ...)`` yields one matched with a
started plant_node and checks that the node then exits cleanly.
"""

from contextlib import contextmanager

from msg_adapters import stamp_ns
from upspru_dynamics.logic.shared_parameters import JOINT_NAMES
from upspru_dynamics.testing import reliable, set_stamp

from . import harness

#: plant_node's default joint names (its ``joint_names``).
NAMES = JOINT_NAMES


class CommandPeer:
    """A ``harness.Peer`` recording joint_states, with a publisher of actuator/command."""

    def __init__(self, domain_id, namespace, names=NAMES):
        from geometry_msgs.msg import PoseStamped
        from sensor_msgs.msg import JointState
        self.JointState = JointState
        self.names = list(names)
        self.peer = harness.Peer(domain_id, namespace, command_topic='joint_states')
        qos = reliable(100)
        self.pub = self.peer.node.create_publisher(JointState, 'actuator/command', qos)
        self.poses = {}
        self.peer.node.create_subscription(PoseStamped, 'sim/platform_pose', self._on_pose, qos)

    def _on_pose(self, msg):
        self.poses[stamp_ns(msg.header.stamp)] = msg

    def wait_matched(self, timeout=15.0):
        """Wait until the plant and this peer see each other on all three topics."""
        return harness.wait_for(lambda: self.pub.get_subscription_count() > 0
                                and self.peer.command_sub.get_publisher_count() > 0
                                and harness.plant_sees_peer(self.peer.statuses), timeout)

    def send(self, stamp_ns, q, qd, effort, names=None):
        """Publish one command (``names``: the joint names, default this peer's)."""
        msg = self.JointState()
        set_stamp(msg, stamp_ns)
        msg.name = list(self.names if names is None else names)
        msg.position, msg.velocity, msg.effort = (list(map(float, v)) for v in (q, qd, effort))
        self.pub.publish(msg)

    def step(self, stamp_ns, q, qd, effort):
        """Send one command and wait for its joint state."""
        self.send(stamp_ns, q, qd, effort)
        return self.peer.wait_command(int(stamp_ns), timeout=5.0)

    def status(self, predicate=lambda values: True, timeout=5.0):
        """Wait for a fresh plant status whose key values satisfy ``predicate``."""
        mark = self.peer.status_mark()
        return self.peer.wait_status(
            lambda s: s.name == harness.PLANT_STATUS and predicate(harness.key_values(s)),
            timeout=timeout, start=mark)

    def close(self):
        """Close the peer's node."""
        self.peer.close()


@contextmanager
def matched(proc, domain_id, namespace, **peer_options):
    """
    Yield a ``CommandPeer`` matched with the plant_node process ``proc``.

    ``peer.proc`` is the process. On exit the peer is closed and the process
    stopped; after a body that did not raise, it must have exited with 0 and
    no traceback.
    """
    peer = None
    try:
        peer = CommandPeer(domain_id, namespace, **peer_options)
        assert peer.wait_matched(), proc.output()
        peer.proc = proc
        yield peer
    finally:
        if peer is not None:
            peer.close()
        code = proc.stop()
    assert code == 0 and 'Traceback' not in proc.output(), proc.output()
