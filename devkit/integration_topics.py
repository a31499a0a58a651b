"""
The integration topics for topic-level tests, beside a ``harness.Peer``.

``Integration(peer)`` adds to the peer's node publishers of ``setpoint/point``,
``trajectory/platform`` and ``joint_states`` and recorders of
``trajectory/actuators``, ``actuator/effort_command``, ``platform/pose`` and
``platform/twist``; ``node_peer`` starts dynamics_node and yields such a peer.
``point_msg``, ``trajectory_msg`` and ``joint_state_msg`` build the messages
from state rows (31,) and actuator positions; ``joint_state`` builds any
JointState (any stamp pair, frame, values bit for bit) for the codec tests.
"""

from array import array
from contextlib import contextmanager
import threading
import time

from upspru_dynamics.core.state import Column
from upspru_dynamics.core.units import NS_PER_S

from . import harness


@contextmanager
def node_peer(domain_id, namespace, *ros_args):
    """Start dynamics_node in ``namespace`` (more ``ros_args``); yield its matched peer."""
    prefix = harness.install_prefix()
    proc = harness.NodeProcess([harness.executable(prefix, 'dynamics_node'), '--ros-args',
                                '-r', f'__ns:={namespace}', *ros_args],
                               env=harness.ros_env(domain_id, prefix))
    with harness.peer_of(proc, domain_id, namespace) as peer:
        peer.integration = Integration(peer)
        assert peer.integration.matched(), proc.output()
        yield peer


def _stamp(msg_stamp, stamp_ns):
    msg_stamp.sec, msg_stamp.nanosec = divmod(int(stamp_ns), NS_PER_S)


def _fill_point(point, row, velocities=True, accelerations=True):
    from geometry_msgs.msg import Transform, Twist
    r = [float(v) for v in row[:Column.ACCEL.stop]]
    t = Transform()
    t.translation.x, t.translation.y, t.translation.z = r[Column.POSITION]
    t.rotation.x, t.rotation.y, t.rotation.z, t.rotation.w = r[Column.ORIENTATION]
    point.transforms = [t]
    for attr, lo, wanted in (('velocities', Column.TWIST.start, velocities),
                             ('accelerations', Column.ACCEL.start, accelerations)):
        if wanted:
            w = Twist()
            w.linear.x, w.linear.y, w.linear.z = r[lo:lo + 3]
            w.angular.x, w.angular.y, w.angular.z = r[lo + 3:lo + 6]
            setattr(point, attr, [w])


def point_msg(row, stamp_ns, frame='base', time_from_start_ns=0, velocities=True,
              accelerations=True):
    """Make a one-point MultiDOFJointTrajectory of a state row: header.stamp + time_from_start."""
    from trajectory_msgs.msg import MultiDOFJointTrajectory, MultiDOFJointTrajectoryPoint
    msg = MultiDOFJointTrajectory()
    msg.header.frame_id = frame
    _stamp(msg.header.stamp, stamp_ns)
    msg.joint_names = ['platform']
    point = MultiDOFJointTrajectoryPoint()
    _fill_point(point, row, velocities, accelerations)
    point.time_from_start.sec, point.time_from_start.nanosec = divmod(int(time_from_start_ns),
                                                                      NS_PER_S)
    msg.points = [point]
    return msg


def trajectory_msg(rows, times_ns, stamp_ns=0, frame='base'):
    """Make a MultiDOFJointTrajectory of state rows (N, 31) at ``times_ns`` from start."""
    from trajectory_msgs.msg import MultiDOFJointTrajectory, MultiDOFJointTrajectoryPoint
    msg = MultiDOFJointTrajectory()
    msg.header.frame_id = frame
    _stamp(msg.header.stamp, stamp_ns)
    msg.joint_names = ['platform']
    points = []
    for row, t in zip(rows, times_ns):
        point = MultiDOFJointTrajectoryPoint()
        _fill_point(point, row)
        point.time_from_start.sec, point.time_from_start.nanosec = divmod(int(t), NS_PER_S)
        points.append(point)
    msg.points = points
    return msg


def joint_state(names, position, velocity=(), effort=(), frame='', stamp=(0, 0)):
    """Make a JointState: ``stamp`` (sec, nanosec) as given, the values bit for bit."""
    from sensor_msgs.msg import JointState
    msg = JointState()
    msg.header.stamp.sec, msg.header.stamp.nanosec = stamp
    msg.header.frame_id = frame
    msg.name = list(names)
    msg.position = array('d', position)
    msg.velocity = array('d', velocity)
    msg.effort = array('d', effort)
    return msg


def joint_state_msg(names, position, velocity=(), stamp_ns=0):
    """Make a JointState stamped ``stamp_ns`` [ns]."""
    return joint_state(names, position, velocity, stamp=divmod(int(stamp_ns), NS_PER_S))


class Integration:
    """Publishers and recorders of the integration topics on ``peer``'s node."""

    def __init__(self, peer, depth=100):
        from geometry_msgs.msg import PoseStamped, TwistStamped
        from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
        from sensor_msgs.msg import JointState
        from std_msgs.msg import Float64MultiArray
        from trajectory_msgs.msg import JointTrajectory, MultiDOFJointTrajectory
        self.peer = peer
        node = peer.node
        qos = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=depth,
                         reliability=ReliabilityPolicy.RELIABLE)
        self.lock = threading.Condition()
        self.received = {'trajectory': [], 'effort': [], 'pose': [], 'twist': []}
        self.point_pub = node.create_publisher(MultiDOFJointTrajectory, 'setpoint/point', qos)
        self.trajectory_pub = node.create_publisher(MultiDOFJointTrajectory,
                                                    'trajectory/platform', qos)
        self.joint_pub = node.create_publisher(JointState, 'joint_states', qos)
        self.subs = [node.create_subscription(kind, topic, self._recorder(key), qos)
                     for kind, topic, key in (
                         (JointTrajectory, 'trajectory/actuators', 'trajectory'),
                         (Float64MultiArray, 'actuator/effort_command', 'effort'),
                         (PoseStamped, 'platform/pose', 'pose'),
                         (TwistStamped, 'platform/twist', 'twist'))]

    def _recorder(self, key):
        def record(msg):
            with self.lock:
                self.received[key].append(msg)
                self.lock.notify_all()
        return record

    def matched(self, timeout=15.0):
        """Wait until every publisher and recorder here has matched the node, on both sides."""
        end = time.monotonic() + timeout
        pubs = (self.point_pub, self.trajectory_pub, self.joint_pub)
        while time.monotonic() < end:
            if all(p.get_subscription_count() > 0 for p in pubs) and \
                    all(s.get_publisher_count() > 0 for s in self.subs):
                break
            time.sleep(0.05)
        else:
            return False
        keys = ('point_publishers', 'platform_publishers', 'joint_states_publishers',
                'trajectory_actuators_subscribers', 'actuator_effort_command_subscribers',
                'platform_pose_subscribers', 'platform_twist_subscribers')
        return self.peer.wait_status(lambda status: harness.counts_all(status, keys),
                                     timeout=max(end - time.monotonic(), 2.0)) is not None

    def count(self, key):
        """Return how many messages of ``key`` have arrived so far."""
        with self.lock:
            return len(self.received[key])

    def wait(self, key, start, timeout=5.0, count=1):
        """Return the messages of ``key`` from index ``start`` once ``count`` arrived, or None."""
        end = time.monotonic() + timeout
        with self.lock:
            while len(self.received[key]) < start + count:
                left = end - time.monotonic()
                if left <= 0:
                    return None
                self.lock.wait(left)
            return list(self.received[key][start:])

    def none_after(self, key, start, quiet=0.5):
        """Wait ``quiet`` s; True if nothing of ``key`` arrived from index ``start``."""
        time.sleep(quiet)
        return self.count(key) == start
