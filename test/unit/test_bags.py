"""
ROS 2 bags in place of CSV files: setpoints and logs read, ``simulate --bag`` written.

The bags here are built message by message with ``rosbags`` (its Jazzy type
store), independently of the package's own writer, and the package's results
are compared with those of the same data given as CSV files.
"""

import os
from pathlib import Path

import numpy as np
import pytest
from rosbags.highlevel import AnyReader
from rosbags.rosbag2 import StoragePlugin, Writer
from rosbags.typesys import get_typestore, Stores
from upspru_dynamics.analysis import bags
from upspru_dynamics.analysis.cli import main
from upspru_dynamics.analysis.csv_io import write_setpoints
from upspru_dynamics.core.state import Column
from upspru_dynamics.core.trajectory import PointToPoint, reference_example

STORE = get_typestore(Stores.ROS2_JAZZY)
T = STORE.types
RATE = 250.0


def motion(rate=RATE, duration=None):
    """Return the reference example (or a shorter motion) sampled, t in whole nanoseconds."""
    if duration is None:
        move = reference_example()
    else:
        move = PointToPoint((0.40, -0.05, 0.05, 0.17), (0.45, 0.05, -0.05, 0.3), duration)
    t, states = move.sample(rate)
    return np.arange(t.shape[0]) / rate, states


def stamp(t):
    """builtin_interfaces/Time of a time [s] (whole nanoseconds)."""
    ns = int(round(t * 1e9))
    return T['builtin_interfaces/msg/Time'](sec=ns // 10 ** 9, nanosec=ns % 10 ** 9)


def header(t, frame='base'):
    """std_msgs/Header stamped t."""
    return T['std_msgs/msg/Header'](stamp=stamp(t), frame_id=frame)


def vec(values):
    """geometry_msgs/Vector3."""
    return T['geometry_msgs/msg/Vector3'](x=float(values[0]), y=float(values[1]),
                                          z=float(values[2]))


def twist(row, block):
    """geometry_msgs/Twist of a state row's (linear, angular) block."""
    return T['geometry_msgs/msg/Twist'](linear=vec(row[block][:3]), angular=vec(row[block][3:]))


def write_bag(path, messages, plugin=StoragePlugin.MCAP):
    """Write a rosbag2 directory of ``messages``: (topic, msgtype, t [s], message) each."""
    with Writer(path, version=9, storage_plugin=plugin) as writer:
        conns = {}
        for topic, msgtype, t, msg in messages:
            if topic not in conns:
                conns[topic] = writer.add_connection(topic, msgtype, typestore=STORE)
            writer.write(conns[topic], int(round(t * 1e9)),
                         STORE.serialize_cdr(msg, msgtype))
    return Path(path)


def point_messages(t, states, topic='/setpoint/point', split_time=False):
    """One MultiDOFJointTrajectory per row (split_time: half the time in time_from_start)."""
    kind = 'trajectory_msgs/msg/MultiDOFJointTrajectory'
    for tk, row in zip(t, states.data):
        p, o = row[Column.POSITION], row[Column.ORIENTATION]
        transform = T['geometry_msgs/msg/Transform'](
            translation=vec(p), rotation=T['geometry_msgs/msg/Quaternion'](
                x=o[0], y=o[1], z=o[2], w=o[3]))
        base, offset = (int(round(tk * 1e9)) // 2, None) if split_time else (None, 0)
        if split_time:
            offset = int(round(tk * 1e9)) - base
            hdr = T['std_msgs/msg/Header'](stamp=T['builtin_interfaces/msg/Time'](
                sec=base // 10 ** 9, nanosec=base % 10 ** 9), frame_id='base')
        else:
            hdr = header(tk)
        point = T['trajectory_msgs/msg/MultiDOFJointTrajectoryPoint'](
            transforms=[transform], velocities=[twist(row, Column.TWIST)],
            accelerations=[twist(row, Column.ACCEL)],
            time_from_start=T['builtin_interfaces/msg/Duration'](
                sec=offset // 10 ** 9, nanosec=offset % 10 ** 9))
        yield topic, kind, tk, T[kind](header=hdr, joint_names=['platform'], points=[point])


def topic_messages(t, states):
    """PoseStamped, TwistStamped and AccelStamped per row; the twists in reverse order."""
    poses, twists, accels = [], [], []
    for tk, row in zip(t, states.data):
        p, o = row[Column.POSITION], row[Column.ORIENTATION]
        pose = T['geometry_msgs/msg/Pose'](
            position=T['geometry_msgs/msg/Point'](x=p[0], y=p[1], z=p[2]),
            orientation=T['geometry_msgs/msg/Quaternion'](x=o[0], y=o[1], z=o[2], w=o[3]))
        poses.append(('/setpoint/pose', 'geometry_msgs/msg/PoseStamped', tk,
                      T['geometry_msgs/msg/PoseStamped'](header=header(tk), pose=pose)))
        twists.append(('/setpoint/twist', 'geometry_msgs/msg/TwistStamped', tk,
                       T['geometry_msgs/msg/TwistStamped'](header=header(tk),
                                                           twist=twist(row, Column.TWIST))))
        accels.append(('/setpoint/accel', 'geometry_msgs/msg/AccelStamped', tk,
                       T['geometry_msgs/msg/AccelStamped'](
                           header=header(tk), accel=T['geometry_msgs/msg/Accel'](
                               linear=vec(row[Column.ACCEL][:3]),
                               angular=vec(row[Column.ACCEL][3:])))))
    return poses + twists[::-1] + accels


def joint_messages(t, q, tau, names=('act0', 'act1', 'act2', 'act3'), topic='/joint_states'):
    """sensor_msgs/JointState per row, in the order of ``names``."""
    kind = 'sensor_msgs/msg/JointState'
    for tk, qk, fk in zip(t, q, tau):
        yield topic, kind, tk, T[kind](header=header(tk, ''), name=list(names),
                                       position=np.array(qk, dtype=float),
                                       velocity=np.zeros(len(names)),
                                       effort=np.array(fk, dtype=float))


def run(argv, capsys):
    """Run the command line: (exit code, stdout, stderr)."""
    code = main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return code, out, err


def analyze_both(tmp_path, capsys, bag_path, t, states, extra=()):
    """``analyze`` of the bag and of the same setpoints as CSV: the two result texts."""
    csv = tmp_path / 'setpoints.csv'
    write_setpoints(csv, t, states, with_jerk=False)
    texts = []
    for source, out in ((bag_path, 'from_bag.csv'), (csv, 'from_csv.csv')):
        code, _, err = run(['analyze', source, '-o', tmp_path / out]
                           + (list(extra) if source == bag_path else []), capsys)
        assert code == 0, err
        texts.append((tmp_path / out).read_bytes())
    return texts


def test_point_bag_analyzes_as_the_csv_bit_for_bit(tmp_path, capsys):
    t, states = motion()
    bag = write_bag(tmp_path / 'points', point_messages(t, states, split_time=True))
    from_bag, from_csv = analyze_both(tmp_path, capsys, bag, t, states)
    assert from_bag == from_csv
    # the storage file alone, and a .db3 bag, read the same
    mcap = next(bag.glob('*.mcap'))
    assert analyze_both(tmp_path, capsys, mcap, t, states)[0] == from_csv
    db3 = write_bag(tmp_path / 'sqlite', point_messages(t, states), StoragePlugin.SQLITE3)
    assert analyze_both(tmp_path, capsys, next(db3.glob('*.db3')), t, states)[0] == from_csv


def test_pose_twist_accel_bag_analyzes_as_the_csv_bit_for_bit(tmp_path, capsys):
    t, states = motion()
    bag = write_bag(tmp_path / 'topics', topic_messages(t, states))
    from_bag, from_csv = analyze_both(tmp_path, capsys, bag, t, states)
    assert from_bag == from_csv


def test_named_topic_and_namespaced_recording(tmp_path, capsys):
    t, states = motion(duration=0.5)
    bag = write_bag(tmp_path / 'ns', point_messages(t, states, topic='/robot1/setpoint/point'))
    assert analyze_both(tmp_path, capsys, bag, t, states)[0] == \
        analyze_both(tmp_path, capsys, bag, t, states, ['--topic', 'robot1/setpoint/point'])[1]


def test_size_and_simulate_take_bags(tmp_path, capsys):
    t, states = motion(rate=1000.0, duration=0.5)
    bag = write_bag(tmp_path / 'points', point_messages(t, states))
    csv = tmp_path / 'setpoints.csv'
    write_setpoints(csv, t, states, with_jerk=False)
    for source, name in ((bag, 'b'), (csv, 'c')):
        assert run(['size', source, '-o', tmp_path / f'size_{name}'], capsys)[0] == 0
        assert run(['simulate', source, '-o', tmp_path / f'sim_{name}.csv'], capsys)[0] == 0
    assert (tmp_path / 'size_b' / 'sizing.csv').read_bytes() == \
        (tmp_path / 'size_c' / 'sizing.csv').read_bytes()
    assert (tmp_path / 'sim_b.csv').read_bytes() == (tmp_path / 'sim_c.csv').read_bytes()


def test_simulate_writes_a_bag_that_rosbags_reads(tmp_path, capsys):
    t, states = motion(rate=1000.0, duration=0.3)
    csv = tmp_path / 'setpoints.csv'
    write_setpoints(csv, t, states)
    out = tmp_path / 'run_bag'
    code, stdout, err = run(['simulate', csv, '-o', tmp_path / 'sim.csv', '--bag', out], capsys)
    assert code == 0, err
    n = t.shape[0]
    with AnyReader([out]) as reader:
        topics = {name.strip('/'): (info.msgtype, info.msgcount)
                  for name, info in reader.topics.items()}
        assert topics['actuator/command'] == ('sensor_msgs/msg/JointState', n)
        assert topics['joint_states'] == ('sensor_msgs/msg/JointState', n)
        assert topics['sim/platform_pose'] == ('geometry_msgs/msg/PoseStamped', n)
        if 'sim/robot_markers' in topics:          # at 20 Hz, where the marker adapter runs
            kind, count = topics['sim/robot_markers']
            assert kind == 'visualization_msgs/msg/MarkerArray'
            assert count == int(np.floor(t[-1] * 20.0 + 1e-9)) + 1
        conns = [c for c in reader.connections if c.topic.strip('/') == 'joint_states']
        q, tau, stamps = [], [], []
        for conn, _, raw in reader.messages(connections=conns):
            msg = reader.deserialize(raw, conn.msgtype)
            assert list(msg.name) == ['act0', 'act1', 'act2', 'act3']
            q.append(msg.position)
            tau.append(msg.effort)
            stamps.append(msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9)
    result = np.genfromtxt(tmp_path / 'sim.csv', delimiter=',', names=True)
    np.testing.assert_array_equal(np.array(q), np.column_stack(
        [result[f'q{i}'] for i in range(4)]))
    np.testing.assert_array_equal(np.array(tau), np.column_stack(
        [result[f'tau{i}'] for i in range(4)]))
    np.testing.assert_allclose(stamps, t, atol=1e-9)
    assert 'joint_states' in stdout
    # an existing bag is never overwritten, and then nothing is written
    code, _, err = run(['simulate', csv, '-o', tmp_path / 'again.csv', '--bag', out], capsys)
    assert code == 1 and 'exists' in err and not (tmp_path / 'again.csv').exists()


def test_joint_log_by_name(tmp_path):
    t = np.arange(5) / 100.0
    q = np.arange(20.0).reshape(5, 4)
    tau = -q
    names = ('act2', 'other', 'act0', 'act3', 'act1')
    order = [2, 4, 0, 3]          # where act0..act3 sit in the message, per actuator

    def shuffled(values):
        out = np.full((values.shape[0], 5), 99.0)
        out[:, order] = values
        return out

    bag = write_bag(tmp_path / 'log', joint_messages(t, shuffled(q), shuffled(tau), names))
    tr, qr, taur, numbers, topic = bags.read_joint_log_bag(bag)
    np.testing.assert_array_equal(tr, t)
    np.testing.assert_array_equal(qr, q)
    np.testing.assert_array_equal(taur, tau)
    assert list(numbers) == [1, 2, 3, 4, 5] and topic == '/joint_states'
    with pytest.raises(ValueError, match=r"message 1: no joint 'j0'"):
        bags.read_joint_log_bag(bag, joint_names=('j0', 'act1', 'act2', 'act3'))


def refused(argv, capsys, *needles):
    """Check the command fails with exit code 1 and an error line holding every needle."""
    code, _, err = run(argv, capsys)
    assert code == 1, err
    assert 'Traceback' not in err and err.startswith('upspru_dynamics: error: ')
    for needle in needles:
        assert needle in err, (needle, err)


def truncated(path, fraction=0.5):
    """Cut a file to ``fraction`` of its size."""
    os.truncate(path, int(os.path.getsize(path) * fraction))
    return path


def test_bad_bags_are_refused_with_a_clear_error(tmp_path, capsys):
    t, states = motion(duration=0.5)
    out = tmp_path / 'out.csv'
    refused(['analyze', tmp_path / 'missing.mcap', '-o', out], capsys, 'no such bag')
    empty_dir = tmp_path / 'not_a_bag'
    empty_dir.mkdir()
    refused(['analyze', empty_dir, '-o', out], capsys, 'metadata.yaml')
    cut = write_bag(tmp_path / 'cut', point_messages(t, states))
    truncated(next(cut.glob('*.mcap')))
    refused(['analyze', cut, '-o', out], capsys, 'not a readable bag')
    cut_db3 = write_bag(tmp_path / 'cut_db3', point_messages(t, states), StoragePlugin.SQLITE3)
    refused(['analyze', truncated(next(cut_db3.glob('*.db3')), 0.3), '-o', out], capsys,
            'cut_db3')
    garbage = tmp_path / 'garbage.mcap'
    garbage.write_bytes(b'not a bag at all' * 10)
    refused(['analyze', garbage, '-o', out], capsys, 'not a readable bag')
    log = write_bag(tmp_path / 'log', joint_messages(t, np.zeros((len(t), 4)),
                                                     np.zeros((len(t), 4))))
    refused(['analyze', log, '-o', out], capsys, "no topic 'setpoint/point'",
            '/joint_states (sensor_msgs/msg/JointState)')
    refused(['analyze', log, '--topic', 'joint_states', '-o', out], capsys,
            'has type sensor_msgs/msg/JointState', 'MultiDOFJointTrajectory')
    points = write_bag(tmp_path / 'points', point_messages(t, states))
    refused(['identify', points, '-o', tmp_path / 'id'], capsys, "no topic 'joint_states'",
            '/setpoint/point')
    refused(['analyze', tmp_path / 'setpoints.csv', '--topic', 'x', '-o', out], capsys)
    assert not out.exists() and not (tmp_path / 'id').exists()


def test_bad_setpoint_messages_are_located(tmp_path, capsys):
    t, states = motion(duration=0.2)
    messages = list(point_messages(t, states))
    topic, kind, tk, msg = messages[3]
    msg.header.stamp = messages[2][3].header.stamp       # time does not increase
    bag = write_bag(tmp_path / 'repeat', messages)
    refused(['analyze', bag, '-o', tmp_path / 'o.csv'], capsys, "topic '/setpoint/point'",
            'message 4', 'strictly increasing')
    messages = list(point_messages(t, states))
    messages[5][3].points.append(messages[5][3].points[0])
    bag = write_bag(tmp_path / 'two', messages)
    refused(['analyze', bag, '-o', tmp_path / 'o.csv'], capsys, 'message 6', '2 points')
    partial = topic_messages(t, states)
    partial = [m for m in partial if not (m[0] == '/setpoint/accel' and m[2] == t[7])]
    bag = write_bag(tmp_path / 'partial', partial)
    refused(['analyze', bag, '-o', tmp_path / 'o.csv'], capsys, 'message 8', 'setpoint/accel')
    bad = states.copy()
    bad.data[9, Column.QW] = 3.0                                      # not a unit quaternion
    bag = write_bag(tmp_path / 'quat', point_messages(t, bad))
    refused(['analyze', bag, '-o', tmp_path / 'o.csv'], capsys,
            "topic '/setpoint/point', message 10", 'quaternion')
    assert not (tmp_path / 'o.csv').exists()


def test_the_result_csv_holds_the_repr_of_every_value(tmp_path, capsys):
    """Each cell of ``analyze``'s result is the shortest text of its float: its ``repr``."""
    t, states = motion(duration=0.4)
    bag = write_bag(tmp_path / 'points', point_messages(t, states))
    code, _, err = run(['analyze', bag, '-o', tmp_path / 'result.csv'], capsys)
    assert code == 0, err
    lines = (tmp_path / 'result.csv').read_text().splitlines()
    cells = [line.split(',') for line in lines[1:]]
    assert len(cells) == t.shape[0] and {len(row) for row in cells} == {len(lines[0].split(','))}
    assert all(repr(float(cell)) == cell for row in cells for cell in row)


def test_the_csv_readers_share_their_row_checks(tmp_path):
    """``analyze``'s and the demo's CSV readers refuse a bad row alike: its first problem."""
    from upspru_dynamics.analysis.csv_io import CsvError, read_setpoints
    from upspru_dynamics.logic.motion_file import read_csv_motion
    head = 't,z,qx,qy,qz,qw,vz,wx,wy,wz,az,dwx,dwy,dwz'
    good = '0,0.4,0,0,0,1,0,0,0,0,0,0,0,0'
    path = tmp_path / 'bad.csv'
    for rows, where in (([good, '0.1,0.4'], 'line 3: 2 fields, expected 14 (as the header)'),
                        ([good.replace('0.4', 'abc')], "line 2, column 'z': non-numeric value "
                                                       "'abc'"),
                        ([good, '0.1' + good[1:].replace(',1,', ',inf,')],
                         "line 3, column 'qw': non-finite value 'inf'"),
                        ([good.replace('0.4', 'x'), '0.1,0.4'],     # the first problem: line 2
                         "line 2, column 'z': non-numeric value 'x'")):
        path.write_text('\n'.join([head] + rows) + '\n')
        for read, kind in ((read_setpoints, CsvError), (read_csv_motion, ValueError)):
            with pytest.raises(kind) as info:
                read(path)
            assert str(info.value) == f'{path}: {where}'


def test_a_topic_is_matched_by_whole_name_parts(tmp_path):
    """Check ``joint_states`` finds ``/robot/joint_states`` but not ``/xjoint_states``."""
    t = np.arange(5) / 100.0
    q = np.arange(20.0).reshape(5, 4)
    bag = write_bag(tmp_path / 'other', joint_messages(t, q, -q, topic='/xjoint_states'))
    with pytest.raises(ValueError, match=r"no topic 'joint_states'"):
        bags.read_joint_log_bag(bag)
    bag = write_bag(tmp_path / 'ns', joint_messages(t, q, -q, topic='/robot/joint_states'))
    assert bags.read_joint_log_bag(bag)[4] == '/robot/joint_states'


def test_a_joint_order_that_changes_mid_bag_is_followed(tmp_path):
    """Check every message is read by its own names, when the order changes between them."""
    t = np.arange(6) / 100.0
    q = np.arange(24.0).reshape(6, 4) + 1.0
    orders = [('act0', 'act1', 'act2', 'act3'), ('act3', 'act2', 'act1', 'act0'),
              ('act1', 'act0', 'act3', 'act2')]
    messages = []
    for k in range(6):
        names = orders[k % 3]
        index = [int(name[-1]) for name in names]
        messages += list(joint_messages(t[k:k + 1], q[k:k + 1, index], -q[k:k + 1, index],
                                        names=names))
    bag = write_bag(tmp_path / 'log', messages)
    _, qr, taur, _, _ = bags.read_joint_log_bag(bag)
    np.testing.assert_array_equal(qr, q)
    np.testing.assert_array_equal(taur, -q)
