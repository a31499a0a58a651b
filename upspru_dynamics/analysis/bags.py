"""
ROS 2 bags in place of CSV files: setpoints and joint logs read, a simulated run written.

Read with the ``rosbags`` library (no ROS install needed): a rosbag2
directory (with ``metadata.yaml``), or a single ``.mcap`` or ``.db3``
storage file. ``is_bag(path)`` tells a bag from a CSV by that rule.

- ``read_setpoint_bag``: one row per setpoint. From a
  trajectory_msgs/MultiDOFJointTrajectory topic (default ``setpoint/point``,
  exactly one point per message; time ``header.stamp + time_from_start``),
  or, when the bag has no such topic and none was asked for, from
  ``setpoint/pose``, ``setpoint/twist`` and ``setpoint/accel`` matched by
  ``header.stamp`` (with ``setpoint/wrench``, the latest one holding, when
  recorded).
- ``read_joint_log_bag``: sensor_msgs/JointState (default topic
  ``joint_states``): ``position`` and ``effort`` in the order of
  ``joint_names`` (other names ignored), time ``header.stamp``.
- ``write_setpoint_bag``: setpoints as ``setpoint/point`` messages (for
  ``ros2 bag play`` into ``dynamics_node``, and for the benchmark).
- ``write_simulation_bag``: a ``simulate`` run as an MCAP rosbag2 directory
  with ``actuator/command``, ``joint_states``, ``sim/platform_pose`` (and
  ``sim/robot_markers`` when the marker adapter is installed), serialized
  with the ROS 2 Jazzy type store of ``rosbags``.

Times in seconds are the stamps' integer nanoseconds divided by 1e9
(correctly rounded), so a stamp written from a float time ``t`` with
``round(t * 1e9)`` nanoseconds reads back as ``t`` for any ``t`` that is the
double nearest a whole number of nanoseconds. Topic names match with or
without the leading ``/`` that ``ros2 bag record`` adds, and a name that is
the end of exactly one recorded topic (a namespaced recording) matches it.

Every problem raises ``BagError`` (a ``ValueError``) with one line of text
naming the bag and, for a bad message, its topic and its number (from 1 in
the topic's order): a missing path, a file that is not a readable bag or is
truncated, a topic the bag does not have or of another type (the message
lists the topics it has), a message that does not hold a setpoint or the
joints.
"""

import math
from pathlib import Path
import shutil
import tempfile

import numpy as np

from ..core.csv_table import time_axis_problem
from ..core.simulation import PlantIndex
from ..core.state import Column, PlatformState, WIDTH
from ..core.units import JOINT_NAMES, NS_PER_S

#: Storage files ``rosbags`` reads besides a rosbag2 directory.
BAG_SUFFIXES = ('.mcap', '.db3')
SETPOINT_TOPIC = 'setpoint/point'
SETPOINT_TOPICS = ('setpoint/pose', 'setpoint/twist', 'setpoint/accel')
WRENCH_TOPIC = 'setpoint/wrench'
LOG_TOPIC = 'joint_states'
BASE_FRAME = 'base'
POINT_TYPE = 'trajectory_msgs/msg/MultiDOFJointTrajectory'
JOINT_STATE_TYPE = 'sensor_msgs/msg/JointState'
POSE_TYPE = 'geometry_msgs/msg/PoseStamped'
TWIST_TYPE = 'geometry_msgs/msg/TwistStamped'
ACCEL_TYPE = 'geometry_msgs/msg/AccelStamped'
WRENCH_TYPE = 'geometry_msgs/msg/WrenchStamped'
MARKERS_TYPE = 'visualization_msgs/msg/MarkerArray'
#: Rate of ``sim/robot_markers`` in a written bag [Hz] (the nodes' default ``markers.rate``).
MARKERS_RATE = 20.0


class BagError(ValueError):
    """A bag that cannot be read, lacks a topic, or holds a message that does not fit."""


def is_bag(path):
    """Return whether ``path`` is a bag: a directory (rosbag2), a ``.mcap`` or ``.db3`` file."""
    path = Path(path)
    return path.is_dir() or path.suffix.lower() in BAG_SUFFIXES


def typestore():
    """Return the ``rosbags`` type store of ROS 2 Jazzy (the newest one where it is absent)."""
    from rosbags.typesys import get_typestore, Stores
    return get_typestore(getattr(Stores, 'ROS2_JAZZY', Stores.LATEST))


def seconds(ns):
    """Convert integer nanoseconds to float times [s] (an array), each correctly rounded."""
    return np.array([n / NS_PER_S for n in ns], dtype=float)


def to_ns(t):
    """Float seconds -> integer nanoseconds (nearest)."""
    return int(round(float(t) * NS_PER_S))


def _stamp_ns(stamp):
    return int(stamp.sec) * NS_PER_S + int(stamp.nanosec)


class _Bag:
    """An open bag: topics (normalised names), and messages of one topic deserialised."""

    def __init__(self, path):
        self.path = Path(path)
        self.label = str(path)
        if not self.path.exists():
            raise BagError(f'{self.label}: no such bag (a rosbag2 directory, or a .mcap or '
                           '.db3 file)')
        if self.path.is_dir() and not (self.path / 'metadata.yaml').is_file():
            raise BagError(f'{self.label}: not a bag: a rosbag2 directory has a metadata.yaml')
        try:
            from rosbags.highlevel import AnyReader
        except ImportError:                                     # pragma: no cover
            raise BagError(f'{self.label}: reading a bag needs the rosbags library '
                           '(make setup installs it)') from None
        try:
            self.reader = AnyReader([self.path], default_typestore=typestore())
            self.reader.open()
            self.topics = {name: info.msgtype for name, info in self.reader.topics.items()}
        except Exception as exc:       # rosbags raises many kinds on a damaged file
            raise self.unreadable(exc) from None

    def unreadable(self, exc):
        text = ' '.join(str(exc).split()) or type(exc).__name__
        return BagError(f'{self.label}: not a readable bag (truncated or damaged?): {text}')

    def close(self):
        try:
            self.reader.close()
        except Exception:                                       # pragma: no cover
            pass

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    def listing(self):
        if not self.topics:
            return 'the bag has no topics'
        names = [f'{name} ({kind})' for name, kind in sorted(self.topics.items())]
        return 'the bag has: ' + ', '.join(names)

    def find(self, topic):
        """Return the recorded name of ``topic`` (leading '/' optional, unique suffix), or None."""
        want = topic.strip('/')
        exact = [name for name in self.topics if name.strip('/') == want]
        if exact:
            return exact[0]
        ends = [name for name in self.topics if name.strip('/').endswith('/' + want)]
        return ends[0] if len(ends) == 1 else None

    def require(self, topic, msgtype):
        """Return the recorded name of ``topic``, which must carry ``msgtype`` (else raise)."""
        name = self.find(topic)
        if name is None:
            raise BagError(f'{self.label}: no topic {topic!r}; {self.listing()}')
        if self.topics[name] != msgtype:
            raise BagError(f'{self.label}: topic {name!r} has type {self.topics[name]}, '
                           f'expected {msgtype}; {self.listing()}')
        return name

    def messages(self, name, raw=False):
        """
        Yield (number from 1, message) of topic ``name`` in the bag's order.

        ``raw``: yield (number, serialized bytes, deserialize) instead, for a
        caller that parses the common case itself.
        """
        conns = [c for c in self.reader.connections if c.topic == name]
        number = 0
        try:
            for conn, _, data in self.reader.messages(connections=conns):
                number += 1
                if raw:
                    yield number, data, conn.msgtype
                    continue
                msg = self.reader.deserialize(data, conn.msgtype)
                yield number, msg
        except BagError:
            raise
        except Exception as exc:
            raise BagError(f'{self.label}: topic {name!r}, message {number + 1}: cannot '
                           f'be read (truncated or damaged bag?): '
                           f'{" ".join(str(exc).split()) or type(exc).__name__}') from None


def _check_times(label, topic, t, numbers):
    problem = time_axis_problem(t, lambda k: f' (message {numbers[k]})')
    if problem is not None:
        raise BagError(f'{label}: topic {topic!r}, message {numbers[problem[0]]}: {problem[1]}')


def _vector_pair(twist):
    return (twist.linear.x, twist.linear.y, twist.linear.z,
            twist.angular.x, twist.angular.y, twist.angular.z)


def read_setpoint_bag(path, topic=None):
    """
    Read setpoints: (t (N,) [s], ``PlatformState`` batch, message numbers (N,), topic).

    ``topic`` None: ``setpoint/point`` when the bag has it, else the
    pose/twist/accel topics. ``topic`` given: a MultiDOFJointTrajectory
    topic. The numbers locate a row in its topic (the pose's for the
    matched set); the returned topic is the recorded name.
    """
    with _Bag(path) as bag:
        if topic is None and bag.find(SETPOINT_TOPIC) is None \
                and bag.find(SETPOINT_TOPICS[0]) is not None:
            return _read_pose_twist_accel(bag)
        name = bag.require(topic or SETPOINT_TOPIC, POINT_TYPE)
        parse = _point_parser()
        ns, rows, numbers = [], [], []
        for number, data, msgtype in bag.messages(name, raw=True):
            fast = False
            if parse is not None:      # the common case, read from the CDR bytes directly
                try:
                    stamp, _, points, counts, values, tfs = parse(data)
                    fast = points == 1 and counts[0] >= 1 and max(counts) == 1
                except ValueError:
                    fast = False
            if fast:
                rows.append(values)
                ns.append(stamp[0] * NS_PER_S + stamp[1] + tfs[0] * NS_PER_S + tfs[1])
            else:
                try:
                    msg = bag.reader.deserialize(data, msgtype)
                except Exception as exc:
                    raise BagError(f'{bag.label}: topic {name!r}, message {number}: cannot be '
                                   f'read: {" ".join(str(exc).split())}') from None
                t_ns, row = _point_row(bag.label, name, number, msg)
                rows.append(row)
                ns.append(t_ns)
            numbers.append(number)
    if not rows:
        raise BagError(f'{bag.label}: topic {name!r} has no messages')
    t = seconds(ns)
    numbers = np.array(numbers)
    _check_times(bag.label, name, t, numbers)
    data = np.zeros((len(rows), WIDTH))
    data[:, Column.POSE.start:Column.ACCEL.stop] = np.array(rows, dtype=float)
    return t, PlatformState.from_array(data), numbers, name


def _point_parser():
    """``msg_adapters.cdr.read_single_point`` where the ROS messages import, else None."""
    try:
        from msg_adapters.cdr import read_single_point
    except ImportError:
        return None
    return read_single_point


def _point_row(label, name, number, msg):
    """Return (time [ns], 19 values) of a deserialized setpoint/point message, or raise."""
    if len(msg.points) != 1:
        raise BagError(f'{label}: topic {name!r}, message {number}: {len(msg.points)} points, '
                       'a setpoint has exactly one')
    point = msg.points[0]
    if len(point.transforms) < 1:
        raise BagError(f'{label}: topic {name!r}, message {number}: the point has no '
                       'transform (the platform pose)')
    tr = point.transforms[0]
    row = [tr.translation.x, tr.translation.y, tr.translation.z,
           tr.rotation.x, tr.rotation.y, tr.rotation.z, tr.rotation.w]
    for field in (point.velocities, point.accelerations):
        row.extend(_vector_pair(field[0]) if len(field) else (0.0,) * 6)
    return _stamp_ns(msg.header.stamp) + _stamp_ns(point.time_from_start), row


def _read_pose_twist_accel(bag):
    """Pose, twist and accel messages matched by stamp (every pose needs both partners)."""
    names = [bag.require(topic, kind) for topic, kind in
             zip(SETPOINT_TOPICS, (POSE_TYPE, TWIST_TYPE, ACCEL_TYPE))]
    pose_name = names[0]
    poses, numbers = {}, {}
    for number, msg in bag.messages(pose_name):
        stamp = _stamp_ns(msg.header.stamp)
        if stamp in poses:
            raise BagError(f'{bag.label}: topic {pose_name!r}, message {number}: stamp '
                           f'{stamp / NS_PER_S!r} s repeats message {numbers[stamp]}')
        p, o = msg.pose.position, msg.pose.orientation
        poses[stamp] = (p.x, p.y, p.z, o.x, o.y, o.z, o.w)
        numbers[stamp] = number
    partners = []
    for name, attr in zip(names[1:], ('twist', 'accel')):
        found = {}
        for _, msg in bag.messages(name):
            found[_stamp_ns(msg.header.stamp)] = _vector_pair(getattr(msg, attr))
        partners.append(found)
    wrench_name = bag.find(WRENCH_TOPIC)
    wrenches = []
    if wrench_name is not None and bag.topics[wrench_name] == WRENCH_TYPE:
        for _, msg in bag.messages(wrench_name):
            w = msg.wrench
            wrenches.append((_stamp_ns(msg.header.stamp),
                             (w.force.x, w.force.y, w.force.z,
                              w.torque.x, w.torque.y, w.torque.z)))
    if not poses:
        raise BagError(f'{bag.label}: topic {pose_name!r} has no messages')
    stamps = list(poses)
    rows = []
    for stamp in stamps:
        row = list(poses[stamp])
        for name, found in zip(names[1:], partners):
            if stamp not in found:
                raise BagError(f'{bag.label}: topic {pose_name!r}, message {numbers[stamp]}: '
                               f'no {name} with its stamp {stamp / NS_PER_S!r} s')
            row.extend(found[stamp])
        rows.append(row)
    t = seconds(stamps)
    order = np.array([numbers[s] for s in stamps])
    _check_times(bag.label, pose_name, t, order)
    data = np.zeros((len(rows), WIDTH))
    data[:, Column.POSE.start:Column.ACCEL.stop] = np.array(rows, dtype=float)
    if wrenches:
        wrenches.sort(key=lambda item: item[0])
        w_ns = np.array([s for s, _ in wrenches], dtype=np.int64)
        w_val = np.array([v for _, v in wrenches], dtype=float)
        k = np.searchsorted(w_ns, np.array(stamps, dtype=np.int64), side='right') - 1
        held = k >= 0
        data[held, Column.WRENCH] = w_val[k[held]]
    return t, PlatformState.from_array(data), order, pose_name


def read_joint_log_bag(path, topic=None, joint_names=JOINT_NAMES):
    """
    Read a joint log: (t (N,) [s], q (N, 4) [m], tau (N, 4) [N m], message numbers, topic).

    JointState messages of ``topic`` (default ``joint_states``); each must
    name every one of ``joint_names`` and carry a position and an effort for
    each (other names are ignored).
    """
    joint_names = tuple(joint_names)
    with _Bag(path) as bag:
        name = bag.require(topic or LOG_TOPIC, JOINT_STATE_TYPE)
        ns, q, tau, numbers = [], [], [], []
        order, last_names = None, None
        for number, msg in bag.messages(name):
            names = list(msg.name)
            if names != last_names:
                missing = [j for j in joint_names if j not in names]
                if missing:
                    raise BagError(f'{bag.label}: topic {name!r}, message {number}: no joint '
                                   f'{missing[0]!r} among the names {names} (--joint-names '
                                   f'{" ".join(joint_names)})')
                order = np.array([names.index(j) for j in joint_names])
                last_names = names
            for field in ('position', 'effort'):
                values = getattr(msg, field)
                if len(values) != len(names):
                    raise BagError(f'{bag.label}: topic {name!r}, message {number}: {field} has '
                                   f'{len(values)} values for {len(names)} names')
            q.append(np.asarray(msg.position, dtype=float)[order])
            tau.append(np.asarray(msg.effort, dtype=float)[order])
            ns.append(_stamp_ns(msg.header.stamp))
            numbers.append(number)
    if not ns:
        raise BagError(f'{bag.label}: topic {name!r} has no messages')
    return seconds(ns), np.array(q), np.array(tau), np.array(numbers), name


# --- writing --------------------------------------------------------------------------------


def _header(store, ns, frame):
    Time = store.types['builtin_interfaces/msg/Time']
    Header = store.types['std_msgs/msg/Header']
    return Header(stamp=Time(sec=ns // NS_PER_S, nanosec=ns % NS_PER_S), frame_id=frame)


def _joint_state(store, ns, names, position, velocity, effort):
    JointState = store.types[JOINT_STATE_TYPE]
    return JointState(header=_header(store, ns, ''), name=list(names),
                      position=np.ascontiguousarray(position, dtype=float),
                      velocity=np.ascontiguousarray(velocity, dtype=float),
                      effort=np.ascontiguousarray(effort, dtype=float))


def _pose(store, ns, frame, z, quat):
    types = store.types
    Point = types['geometry_msgs/msg/Point']
    Quaternion = types['geometry_msgs/msg/Quaternion']
    Pose = types['geometry_msgs/msg/Pose']
    qx, qy, qz, qw = (float(v) for v in quat)
    return types[POSE_TYPE](header=_header(store, ns, frame),
                            pose=Pose(position=Point(x=0.0, y=0.0, z=float(z)),
                                      orientation=Quaternion(x=qx, y=qy, z=qz, w=qw)))


def _marker_factory():
    """Return the marker adapter's builder, or None where it is not installed."""
    try:
        from msg_adapters import markers
    except ImportError:
        return None
    return getattr(markers, 'robot_markers', None)


class _Writer:
    """An MCAP rosbag2 directory, written under a temporary name and renamed when complete."""

    def __init__(self, path):
        from rosbags.rosbag2 import StoragePlugin, Writer
        self.path = Path(path)
        if self.path.exists():
            raise BagError(f'{self.path}: exists; a bag is never overwritten (remove it or '
                           'choose another name)')
        parent = self.path.resolve().parent
        parent.mkdir(parents=True, exist_ok=True)
        self.stage = Path(tempfile.mkdtemp(prefix=f'.{self.path.name}.', suffix='.staging',
                                           dir=parent))
        self.store = typestore()
        self.writer = Writer(self.stage / self.path.name, version=9,
                             storage_plugin=StoragePlugin.MCAP)
        self.writer.open()
        self.connections = {}

    def add(self, topic, msgtype):
        self.connections[topic] = (self.writer.add_connection(topic, msgtype,
                                                              typestore=self.store), msgtype)

    def write(self, topic, ns, msg):
        conn, msgtype = self.connections[topic]
        self.writer.write(conn, ns, self.store.serialize_cdr(msg, msgtype))

    def commit(self):
        self.writer.close()
        (self.stage / self.path.name).rename(self.path)
        shutil.rmtree(self.stage, ignore_errors=True)
        return self.path

    def abort(self):
        try:
            self.writer.close()
        except Exception:
            pass
        shutil.rmtree(self.stage, ignore_errors=True)


def check_new_bag(path):
    """Refuse (``BagError``) an output bag path that exists already: nothing is overwritten."""
    if Path(path).exists():
        raise BagError(f'{path}: exists; a bag is never overwritten (remove it or choose '
                       'another name)')


def write_setpoint_bag(path, t, states, topic='/' + SETPOINT_TOPIC, base_frame=BASE_FRAME):
    """
    Write setpoints as an MCAP bag directory ``path``: one MultiDOFJointTrajectory per row.

    Each message has one point (pose, twist and acceleration of the row),
    ``header.stamp`` = t rounded to whole nanoseconds, ``time_from_start``
    zero, frame ``base_frame``: what ``read_setpoint_bag`` reads back (the
    jerk and the external wrench are not carried). Returns the message count.
    """
    out = _Writer(path)
    try:
        out.add(topic, POINT_TYPE)
        types = out.store.types
        Vector3 = types['geometry_msgs/msg/Vector3']
        Twist = types['geometry_msgs/msg/Twist']
        Transform = types['geometry_msgs/msg/Transform']
        Quaternion = types['geometry_msgs/msg/Quaternion']
        Point = types['trajectory_msgs/msg/MultiDOFJointTrajectoryPoint']
        Duration = types['builtin_interfaces/msg/Duration']
        Trajectory = types[POINT_TYPE]
        data = states.data
        for k, tk in enumerate(np.asarray(t, dtype=float).tolist()):
            x, y, z, qx, qy, qz, qw = data[k, Column.POSE].tolist()
            v = data[k, Column.TWIST].tolist()
            a = data[k, Column.ACCEL].tolist()
            ns = to_ns(tk)
            point = Point(
                transforms=[Transform(translation=Vector3(x=x, y=y, z=z),
                                      rotation=Quaternion(x=qx, y=qy, z=qz, w=qw))],
                velocities=[Twist(linear=Vector3(x=v[0], y=v[1], z=v[2]),
                                  angular=Vector3(x=v[3], y=v[4], z=v[5]))],
                accelerations=[Twist(linear=Vector3(x=a[0], y=a[1], z=a[2]),
                                     angular=Vector3(x=a[3], y=a[4], z=a[5]))],
                time_from_start=Duration(sec=0, nanosec=0))
            out.write(topic, ns, Trajectory(header=_header(out.store, ns, base_frame),
                                            joint_names=['platform'], points=[point]))
        out.commit()
    except BaseException:
        out.abort()
        raise
    return len(t)


def write_simulation_bag(path, result, model, plant_model=None, qd_ref=None,
                         joint_names=JOINT_NAMES, base_frame=BASE_FRAME):
    """
    Write a ``SimulationResult`` as an MCAP bag directory ``path``; returns topics -> counts.

    Per row k, stamped t_k: ``/actuator/command`` (q_ref, qd_ref, tau_ff:
    what ``dynamics_node`` publishes), ``/joint_states`` (the plant's q, qd
    and the applied torque, as ``plant_node``), ``/sim/platform_pose`` (the
    plant's pose in ``base_frame``) and, when the marker adapter and its ROS
    messages are installed, ``/sim/robot_markers`` at ``MARKERS_RATE`` (the
    first row, then each row at least 1 / rate after the last one).
    ``model``: the controller's (for qd_ref when not given);
    ``plant_model``: the plant's (its qd from the recorded twist).
    The bag is written under a temporary name and renamed when complete.
    """
    n = result.t.shape[0]
    plant_model = plant_model or model
    data = np.zeros((n, WIDTH))
    data[:, [Column.Z, Column.QX, Column.QY, Column.QZ, Column.QW, Column.VZ,
             Column.WX, Column.WY, Column.WZ]] = result.plant
    qd_plant = plant_model.solve_batch(PlatformState.from_array(data), parts=False).qd
    if qd_ref is None:
        qd_ref = np.zeros((n, 4))
    markers = _marker_factory()
    out = _Writer(path)
    topics = {'/actuator/command': JOINT_STATE_TYPE, '/joint_states': JOINT_STATE_TYPE,
              '/sim/platform_pose': POSE_TYPE}
    if markers is not None:
        topics['/sim/robot_markers'] = MARKERS_TYPE
    try:
        for topic, msgtype in topics.items():
            out.add(topic, msgtype)
        store = out.store
        counts = dict.fromkeys(topics, 0)
        next_marker = -math.inf
        for k in range(n):
            ns = to_ns(result.t[k])
            out.write('/actuator/command', ns, _joint_state(
                store, ns, joint_names, result.q_ref[k], qd_ref[k], result.tau_ff[k]))
            out.write('/joint_states', ns, _joint_state(
                store, ns, joint_names, result.q[k], qd_plant[k], result.tau[k]))
            pose = _pose(store, ns, base_frame, result.plant[k, PlantIndex.Z],
                         result.plant[k, PlantIndex.QUAT])
            out.write('/sim/platform_pose', ns, pose)
            for topic in ('/actuator/command', '/joint_states', '/sim/platform_pose'):
                counts[topic] += 1
            if markers is not None and ns >= next_marker:
                out.write('/sim/robot_markers', ns,
                          markers(store, plant_model, pose, ns, base_frame))
                counts['/sim/robot_markers'] += 1
                next_marker = ns + NS_PER_S / MARKERS_RATE
        out.commit()
    except BaseException:
        out.abort()
        raise
    return counts


def bag_unit(topic):
    """Name what a row number counts in a bag's topic (``CsvError``'s ``unit``)."""
    return f'topic {topic!r}, message'


def load_setpoints(path, topic=None):
    """
    Read setpoints from a CSV file or a bag: (t, ``PlatformState`` batch, numbers, unit).

    The numbers locate each row: the file's line (``unit`` 'line') or the
    message's number in its topic (``unit`` naming the topic), for
    ``csv_io.CsvError``. ``topic``: the bag's setpoint topic (refused for a
    CSV file, which has none).
    """
    if is_bag(path):
        t, states, numbers, name = read_setpoint_bag(path, topic)
        return t, states, numbers, bag_unit(name)
    if topic is not None:
        raise ValueError(f'{path}: --topic applies to a bag (a rosbag2 directory, .mcap or '
                         '.db3), not to a CSV file')
    from .csv_io import read_setpoints
    t, states, lines = read_setpoints(path)
    return t, states, lines, 'line'
