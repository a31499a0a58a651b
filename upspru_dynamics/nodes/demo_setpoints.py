"""
demo_setpoints: the reference example (doc/model.md §8) on the three setpoint topics.

Publishes ``setpoint/pose``, ``setpoint/twist`` and ``setpoint/accel``
(one stamp per set) at ``rate`` [Hz], paced by sleeping, looping back
and forth over the 4 s motion (on the way back velocities change sign,
accelerations do not). Parameters (``TABLE``, declared as dynamics_node's
are): ``rate`` [Hz], ``frame_id``, ``qos.depth``, ``stamps``: ``clock``
(default: the node clock's now at publication) or ``schedule`` (start +
k / rate for the k-th set: a jitter-free time axis, as a cyclic synchronous
controller has, for plant_node's time in the closed loop; after a stall the
stamps stay on that axis and fall behind the clock), ``start_hold`` [s]
(default 0: the first row, at rest, is repeated this long before the
motion, counted from when all three topics have a subscriber, so a loop
that connects late still starts at rest).
"""

import sys
import time

from geometry_msgs.msg import AccelStamped, PoseStamped, TwistStamped
import msg_adapters as adapt
import numpy as np
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
from upspru_dynamics.core.state import Column
from upspru_dynamics.core.trajectory import reference_example
from upspru_dynamics.logic.param_table import Check, Interval, OneOf, Parameter, Table
from upspru_dynamics.nodes import node_parameters as params
from upspru_dynamics.nodes.process import run_node, shutting_down

NODE_NAME = 'demo_setpoints'
TABLE = Table((
    Parameter('rate', 1000.0, '[Hz] setpoint rate', Interval(1e-3, 1e5), read_only=True),
    Parameter('frame_id', 'base', 'frame_id of the headers (any, to try wrong ones)',
              Check(lambda v: True, 'any string'), read_only=True),
    Parameter('qos.depth', 10, 'history depth', Interval(1, 10000), read_only=True),
    Parameter('stamps', 'clock', "'clock': the node clock's now at publication; 'schedule': "
              'start + k / rate for the k-th set (a jitter-free time axis)',
              OneOf('clock', 'schedule'), read_only=True),
    Parameter('start_hold', 0.0, '[s] repeat the first row (at rest) this long before the '
              'motion, once all three topics have a subscriber', Interval(0.0, 3600.0),
              read_only=True),
))


def back_and_forth(rate):
    """(M, 19) rows of the loop at ``rate``: z, quaternion, twist (6), accel (6) per tick."""
    traj = reference_example()
    times, states = traj.sample(rate)
    fwd = states.data[:, :Column.ANGULAR_ACCELERATION.stop]
    back = fwd[::-1].copy()
    # time reversal: velocities change sign
    back[:, Column.LINEAR_VELOCITY.start:Column.ANGULAR_VELOCITY.stop] *= -1.0
    return np.concatenate([fwd, back[1:-1]])


class DemoSetpoints(Node):
    """Publishes the reference example at ``rate``; see the module docstring."""

    def __init__(self, **kwargs):
        super().__init__(NODE_NAME, **kwargs)
        values = params.declare(self, TABLE)
        rate, self._frame, depth = values['rate'], values['frame_id'], values['qos.depth']
        qos = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=depth,
                         reliability=ReliabilityPolicy.RELIABLE)
        self._schedule = values['stamps'] == 'schedule'
        self._period_ns = int(round(adapt.NS_PER_S / rate))
        hold = values['start_hold']
        self._rows = back_and_forth(rate).tolist()
        self._index = -int(round(hold * rate))     # < 0: holding row 0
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
        origin, count = self.get_clock().now().nanoseconds, 0
        while context.ok():
            try:
                self.tick(origin + count * self._period_ns if self._schedule else None)
                count += 1
            except Exception:
                if not shutting_down(context):
                    raise
                break           # the context was shut down (externally) mid-publish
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

    def _matched(self):
        return all(pub.get_subscription_count() > 0
                   for pub in (self._pose_pub, self._twist_pub, self._accel_pub))

    def tick(self, stamp_ns=None):
        """Publish the next setpoint of the loop, stamped ``stamp_ns`` [ns] (None: now)."""
        if self._index >= 0:
            r = self._rows[self._index]
            self._index = (self._index + 1) % len(self._rows)
        else:                                   # the rest phase runs once all are heard
            r = self._rows[0]
            if self._matched():
                self._index += 1
        pose, twist, accel = self._pose, self._twist, self._accel
        if stamp_ns is None:
            stamp = self.get_clock().now().to_msg()
            pose.header.stamp = twist.header.stamp = accel.header.stamp = stamp
        else:
            sec, nanosec = divmod(stamp_ns, adapt.NS_PER_S)
            for msg in (pose, twist, accel):
                msg.header.stamp.sec, msg.header.stamp.nanosec = sec, nanosec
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
    return run_node(NODE_NAME, DemoSetpoints, spin, args, python_signals=True)


if __name__ == '__main__':
    sys.exit(main())
