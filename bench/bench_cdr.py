#!/usr/bin/env python3
"""
Benchmark of msg_adapters.cdr_setpoint against rclpy's (de)serialization, no DDS.

Per setpoint message: rclpy's ``deserialize_message`` (the Python message a
take builds) against ``read_*_stamped``; the three-topic set into the state
row (``setpoint_into`` of three deserialized messages against
``logic.serving.write_setpoint`` of three reads, as the node does); the
wrench into the row (read, then ``Server.hold_wrench``); the
command: ``serialize_message`` of the JointState ``fill_joint_state``
filled (and fill + serialize) against ``JointStateWriter.write``. Both sides
of a case run alternately (ABBA) in each of ``--runs`` rounds; printed are
the medians of the per-call times [us] and the median of the rounds' ratios.
"""

import argparse
import os
import statistics
import time

from geometry_msgs.msg import AccelStamped, PoseStamped, TwistStamped, WrenchStamped
from msg_adapters import (fill_joint_state, JointStateWriter, new_joint_state,
                          read_accel_stamped, read_pose_stamped, read_twist_stamped,
                          read_wrench_stamped, setpoint_into, wrench_into)
import numpy as np
from rclpy.serialization import deserialize_message, serialize_message
from upspru_dynamics import RobotModel
from upspru_dynamics.core.state import WIDTH
from upspru_dynamics.logic.serving import Server, write_setpoint
from upspru_dynamics.logic.shared_parameters import JOINT_NAMES
from upspru_dynamics.logic.watchdog import Watchdog

JOINTS = list(JOINT_NAMES)


def _messages():
    """Serialize a pose, twist, accel and wrench (frame 'base') with a setpoint's values."""
    rng = np.random.default_rng(5)
    out = {}
    for kind, msg_type, attr, parts in (
            ('pose', PoseStamped, 'pose', (('position', 'xyz'), ('orientation', 'xyzw'))),
            ('twist', TwistStamped, 'twist', (('linear', 'xyz'), ('angular', 'xyz'))),
            ('accel', AccelStamped, 'accel', (('linear', 'xyz'), ('angular', 'xyz'))),
            ('wrench', WrenchStamped, 'wrench', (('force', 'xyz'), ('torque', 'xyz')))):
        msg = msg_type()
        msg.header.frame_id = 'base'
        msg.header.stamp.sec, msg.header.stamp.nanosec = 1_765_960_000, 123_456_789
        for name, axes in parts:
            for axis in axes:
                setattr(getattr(getattr(msg, attr), name), axis, float(rng.normal()))
        out[kind] = serialize_message(msg)
    return out


def _cases():
    """(name, rclpy's function, ours) of each comparison."""
    raw = _messages()
    pose, twist, accel, wrench = raw['pose'], raw['twist'], raw['accel'], raw['wrench']
    row = np.zeros(WIDTH)
    command = new_joint_state(JOINTS)
    writer = JointStateWriter(JOINTS)
    stamp = command.header.stamp
    stamp.sec, stamp.nanosec = 1_765_960_000, 123_456_789
    position, velocity, effort = (np.linspace(-1.0, 1.0, 4) * k for k in (0.3, 0.05, 40.0))
    fill_joint_state(command, stamp, position, velocity, effort)
    pair = (stamp.sec, stamp.nanosec)

    def rclpy_set():
        setpoint_into(deserialize_message(pose, PoseStamped),
                      deserialize_message(twist, TwistStamped),
                      deserialize_message(accel, AccelStamped), row)

    def our_set():
        write_setpoint(row, read_pose_stamped(pose), read_twist_stamped(twist),
                       read_accel_stamped(accel))

    server = Server(RobotModel.default(), Watchdog())

    def our_wrench():
        _, _, frame_id, values = read_wrench_stamped(wrench)
        server.hold_wrench(frame_id, values)

    def rclpy_fill_serialize():
        fill_joint_state(command, stamp, position, velocity, effort)
        return serialize_message(command)

    return [
        ('PoseStamped read', lambda: deserialize_message(pose, PoseStamped),
         lambda: read_pose_stamped(pose)),
        ('TwistStamped read', lambda: deserialize_message(twist, TwistStamped),
         lambda: read_twist_stamped(twist)),
        ('AccelStamped read', lambda: deserialize_message(accel, AccelStamped),
         lambda: read_accel_stamped(accel)),
        ('set of 3 into the row', rclpy_set, our_set),
        ('WrenchStamped into the row',
         lambda: wrench_into(deserialize_message(wrench, WrenchStamped), row),
         our_wrench),
        ('JointState serialize', lambda: serialize_message(command),
         lambda: writer.write(pair, position, velocity, effort)),
        ('JointState fill + serialize', rclpy_fill_serialize,
         lambda: writer.write(stamp, position, velocity, effort)),
    ]


def _per_call_us(func, calls):
    start = time.perf_counter()
    for _ in range(calls):
        func()
    return (time.perf_counter() - start) / calls * 1e6


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--runs', type=int, default=9, help='alternated rounds per case')
    parser.add_argument('--calls', type=int, default=20_000, help='calls per timed run')
    args = parser.parse_args()
    print(f'load average {os.getloadavg()[0]:.2f} {os.getloadavg()[1]:.2f} (at the start); '
          f'{args.runs} rounds (ABBA) of {args.calls} calls a side')
    print(f'{"case":<30} {"rclpy [us]":>11} {"ours [us]":>10} {"ours/rclpy":>11} '
          f'{"speed-up":>9}')
    for name, theirs, ours in _cases():
        for func in (theirs, ours):                 # warm up
            _per_call_us(func, max(args.calls // 10, 1))
        a, b = [], []
        for k in range(args.runs):
            order = ((theirs, a), (ours, b)) if k % 2 == 0 else ((ours, b), (theirs, a))
            for func, out in order:
                out.append(_per_call_us(func, args.calls))
        ratio = statistics.median(y / x for x, y in zip(a, b))
        print(f'{name:<30} {statistics.median(a):11.2f} {statistics.median(b):10.2f} '
              f'{ratio:11.3f} {1 / ratio:8.1f}x')
    print(f'load average {os.getloadavg()[0]:.2f} (at the end)')


if __name__ == '__main__':
    main()
