"""
A bag round trip through dynamics_node: setpoints played from a bag, commands recorded into one.

The bags are written and read with the ``rosbags`` library, as ``ros2 bag``
would write them (MCAP, CDR): a test publisher plays the recorded
``setpoint/point`` messages byte for byte into the real node, and its
``actuator/command`` messages go into a second bag. Read back, that bag
holds one command per setpoint, each the core's answer to it.
"""

import time

from devkit import expected
from devkit.integration_topics import node_peer
import numpy as np
from rclpy.serialization import serialize_message
from rosbags.rosbag2 import Reader, StoragePlugin, Writer
from rosbags.typesys import get_typestore, Stores
from upspru_dynamics import RobotModel
from upspru_dynamics.core.state import Column
from upspru_dynamics.core.trajectory import reference_example
from upspru_dynamics.core.units import NS_PER_S

DOMAIN = 'bag_roundtrip'
NS = '/test_bag_roundtrip'
MODEL = RobotModel.default()
STORE = get_typestore(Stores.ROS2_JAZZY)
POINT = 'trajectory_msgs/msg/MultiDOFJointTrajectory'
JOINT_STATE = 'sensor_msgs/msg/JointState'
COUNT = 120


def point_message(row, stamp):
    """Return a one-point MultiDOFJointTrajectory of a state row, built from rosbags' types."""
    t = STORE.types
    vector, quaternion = t['geometry_msgs/msg/Vector3'], t['geometry_msgs/msg/Quaternion']
    x, y, z, qx, qy, qz, qw = row[Column.POSE].tolist()
    v, a = row[Column.TWIST].tolist(), row[Column.ACCEL].tolist()
    sec, nanosec = divmod(stamp, NS_PER_S)
    point = t['trajectory_msgs/msg/MultiDOFJointTrajectoryPoint'](
        transforms=[t['geometry_msgs/msg/Transform'](
            translation=vector(x=x, y=y, z=z), rotation=quaternion(x=qx, y=qy, z=qz, w=qw))],
        velocities=[t['geometry_msgs/msg/Twist'](linear=vector(x=v[0], y=v[1], z=v[2]),
                                                 angular=vector(x=v[3], y=v[4], z=v[5]))],
        accelerations=[t['geometry_msgs/msg/Twist'](linear=vector(x=a[0], y=a[1], z=a[2]),
                                                    angular=vector(x=a[3], y=a[4], z=a[5]))],
        time_from_start=t['builtin_interfaces/msg/Duration'](sec=0, nanosec=0))
    header = t['std_msgs/msg/Header'](
        stamp=t['builtin_interfaces/msg/Time'](sec=sec, nanosec=nanosec), frame_id='base')
    return t[POINT](header=header, joint_names=['platform'], points=[point])


def test_a_bag_of_setpoints_played_into_the_node_gives_a_bag_of_its_commands(tmp_path):
    rows = reference_example()(np.linspace(0.2, 3.8, COUNT)).data
    first = time.time_ns() // NS_PER_S * NS_PER_S
    stamps = [first + k * 10_000_000 for k in range(COUNT)]
    setpoints = tmp_path / 'setpoints'
    with Writer(setpoints, version=9, storage_plugin=StoragePlugin.MCAP) as writer:
        connection = writer.add_connection('/test_bag_roundtrip/setpoint/point', POINT,
                                           typestore=STORE)
        for row, stamp in zip(rows, stamps):
            writer.write(connection, stamp,
                         STORE.serialize_cdr(point_message(row, stamp), POINT))

    with node_peer(DOMAIN, NS) as peer:
        with Reader(setpoints) as reader:
            played = 0
            for _, _, rawdata in reader.messages():
                peer.integration.point_pub.publish(bytes(rawdata))     # as ros2 bag play does
                played += 1
                time.sleep(0.002)
        assert played == COUNT
        for stamp in stamps:
            assert peer.wait_command(stamp) is not None, \
                f'no command for {stamp}:\n{peer.explain(peer.proc)}'
        commands = dict(peer.commands)

    recorded = tmp_path / 'commands'
    with Writer(recorded, version=9, storage_plugin=StoragePlugin.MCAP) as writer:
        connection = writer.add_connection('/test_bag_roundtrip/actuator/command', JOINT_STATE,
                                           typestore=STORE)
        for stamp in sorted(commands):
            writer.write(connection, stamp, serialize_message(commands[stamp]))

    with Reader(recorded) as reader:
        assert [c.topic for c in reader.connections] == ['/test_bag_roundtrip/actuator/command']
        assert reader.message_count == COUNT
        back = [(t, STORE.deserialize_cdr(raw, JOINT_STATE)) for _, t, raw in reader.messages()]
    for (t, msg), row, stamp in zip(back, rows, stamps):
        assert t == stamp == msg.header.stamp.sec * NS_PER_S + msg.header.stamp.nanosec
        assert list(msg.name) == ['act0', 'act1', 'act2', 'act3']
        sol = expected.solve_row(MODEL, row)
        np.testing.assert_allclose(msg.position, sol.q, rtol=0, atol=1e-9)
        np.testing.assert_allclose(msg.velocity, sol.qd, rtol=0, atol=1e-9)
        np.testing.assert_allclose(msg.effort, sol.tau, rtol=0, atol=1e-9)
