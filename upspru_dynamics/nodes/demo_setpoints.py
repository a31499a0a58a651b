"""
demo_setpoints: the reference example (MODEL.md 8) on the three setpoint topics.

Publishes ``setpoint/pose``, ``setpoint/twist`` and ``setpoint/accel``
(one stamp per set, the node clock's now) at ``rate`` [Hz], paced by sleeping, looping back
and forth over the 4 s motion (on the way back velocities change sign,
accelerations do not). Parameters: ``TABLE`` (``rate``, ``frame_id``,
``qos.depth``), declared as dynamics_node's are.
"""

import sys
import time

from geometry_msgs.msg import AccelStamped, PoseStamped, TwistStamped
import msg_adapters as adapt
import numpy as np
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
from upspru_dynamics.nodes import node_parameters as params
from upspru_dynamics.nodes.process import run_node
from upspru_dynamics.param_table import Check, Interval, Parameter, Table
from upspru_dynamics.trajectory import reference_example

NODE_NAME = 'demo_setpoints'
TABLE = Table((
    Parameter('rate', 1000.0, '[Hz] setpoint rate', Interval(1e-3, 1e5), read_only=True),
    Parameter('frame_id', 'base', 'frame_id of the headers (any, to try wrong ones)',
              Check(lambda v: True, 'any string'), read_only=True),
    Parameter('qos.depth', 10, 'history depth', Interval(1, 10000), read_only=True),
))


def back_and_forth(rate):
    """(M, 19) rows of the loop at ``rate``: z, quaternion, twist (6), accel (6) per tick."""
    traj = reference_example()
    times, states = traj.sample(rate)
    fwd = states.data[:, :19]
    back = fwd[::-1].copy()
    back[:, 7:13] *= -1.0             # time reversal: velocities change sign
    return np.concatenate([fwd, back[1:-1]])


class DemoSetpoints(Node):
    """Publishes the reference example at ``rate``; see the module docstring."""

    def __init__(self, **kwargs):
        super().__init__(NODE_NAME, **kwargs)
        values = params.declare(self, TABLE)
        rate, self._frame, depth = values['rate'], values['frame_id'], values['qos.depth']
        qos = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=depth,
                         reliability=ReliabilityPolicy.RELIABLE)
        self._rows = back_and_forth(rate).tolist()
        self._index = 0
        self._pose = PoseStamped()
        self._twist = TwistStamped()
        self._accel = AccelStamped()
        for msg in (self._pose, self._twist, self._accel):
            msg.header.frame_id = self._frame
        self._pose_pub = self.create_publisher(PoseStamped, 'setpoint/pose', qos)
        self._twist_pub = self.create_publisher(TwistStamped, 'setpoint/twist', qos)
        self._accel_pub = self.create_publisher(AccelStamped, 'setpoint/accel', qos)
        self.period = 1.0 / rate
        self.get_logger().info(f'publishing the reference example at {rate:g} Hz on '
                               f"{self.resolve_topic_name('setpoint/pose')} and siblings")

    def run(self, executor):
        """
        Publish on an absolute schedule until shutdown; ``executor`` serves the rest.

        A sleep-paced loop holds 1 kHz with far less CPU than an rclpy timer; the
        executor (parameter services) is polled every 10 ms. After a stall of more
        than 0.1 s the schedule restarts instead of bursting.
        """
        context = self.context
        period = self.period
        next_tick = time.monotonic()
        next_poll = next_tick
        while context.ok():
            self.tick()
            next_tick += period
            now = time.monotonic()
            if now >= next_poll:
                executor.spin_once(timeout_sec=0.0)
                next_poll = now + 0.01
            delay = next_tick - time.monotonic()
            if delay > 0:
                time.sleep(delay)
            elif delay < -0.1:
                next_tick = time.monotonic()
        raise ExternalShutdownException()

    def tick(self):
        """Publish the next setpoint of the loop, stamped now."""
        r = self._rows[self._index]
        self._index = (self._index + 1) % len(self._rows)
        stamp = self.get_clock().now().to_msg()
        pose, twist, accel = self._pose, self._twist, self._accel
        pose.header.stamp = twist.header.stamp = accel.header.stamp = stamp
        adapt.fill_setpoint(r, pose, twist, accel)
        self._pose_pub.publish(pose)
        self._twist_pub.publish(twist)
        self._accel_pub.publish(accel)


def main(args=None):
    """Run demo_setpoints until Ctrl-C, SIGTERM or external shutdown; 0, or 2 on bad parameters."""
    def spin(node):
        executor = SingleThreadedExecutor()
        executor.add_node(node)
        node.run(executor)
    return run_node(NODE_NAME, DemoSetpoints, spin, args)


if __name__ == '__main__':
    sys.exit(main())
