"""
The fuzzer's integration inputs of dynamics_node: points, trajectories, joint states.

``Integration(gen, seed)`` draws, on a random stream of its own (seeded
from the run's seed), hostile items for the node's integration topics and
books the oracle's verdict in ``gen`` (fuzz_generator.Generator):

- ``setpoint/point`` (POINT): one-point MultiDOFJointTrajectory messages,
  serialized (the node takes them raw): good ones (with and without
  velocities / accelerations, header.stamp + time_from_start split at
  random), hostile values, quaternions, x/y offsets, singular and
  out-of-limit poses, wrong frames, wrong counts of points, transforms,
  velocities and accelerations, times before 0, truncated bytes (cut at
  a multiple of 4: the transport pads a payload to 4 bytes with zeros,
  so the node would read other bytes than the oracle; never empty: an
  empty payload stops the fuzzer's own writer, for good). A point
  chunk holds points only (one topic: taken in send order) and ends on a
  good point the runner waits for; the oracle judges each as ``_on_point``
  does (``msg_adapters.trajectory.point_setpoint``, ``serving.Server``).
- ``trajectory/platform`` (TRAJECTORY): small whole trajectories, good and
  bad (values, quaternions, x/y, singular points, limits, times not
  increasing, no points, wrong frames, wrong lists, truncated bytes), sent
  while the node is idle; the oracle judges each as ``_on_trajectory`` does
  (``trajectory_judge.judge_trajectory`` with the held wrench): the node
  answers ``trajectory/actuators`` whole, or not at all.
- ``joint_states`` (JOINTS): good joint states (of a good row's q, names
  shuffled, extra joints) and hostile ones (a name missing or repeated,
  lengths that differ, NaN / inf, empty, unreachable lengths). Nothing the
  setpoints' outcome depends on: the node must stay alive, publish only
  finite ``platform/pose`` / ``platform/twist``, and count every one
  (``joint_states_received``).
"""

import math

from bench.fuzz_oracle import BASE, NS_PER_S
from devkit import integration_topics as topics
import numpy as np
from rclpy.serialization import serialize_message
from upspru_dynamics import PlatformState
from upspru_dynamics.core.state import Column, PLANAR_COLUMNS
from upspru_dynamics.core.trajectory import euler_to_quaternion
from upspru_dynamics.logic.shared_parameters import JOINT_NAMES

#: Topic index of the integration publishers in a Peer's pubs (after the four setpoint ones).
POINT, TRAJECTORY, JOINTS = 4, 5, 6
POINT_KINDS = {'point_good': 30, 'point_bare': 6, 'point_value': 14, 'point_quaternion': 7,
               'point_planar': 6, 'point_singular': 6, 'point_limits': 5, 'point_frame': 6,
               'point_count': 8, 'point_time': 3, 'point_bytes': 5}
TRAJECTORY_KINDS = {'good': 30, 'value': 10, 'quaternion': 6, 'planar': 6, 'singular': 8,
                    'limits': 6, 'times': 8, 'empty': 4, 'frame': 6, 'lists': 6, 'bytes': 5}
JOINT_KINDS = {'good': 30, 'shuffled': 10, 'missing': 8, 'repeated': 8, 'lengths': 10,
               'value': 12, 'empty': 4, 'unreachable': 14, 'no_velocity': 6}
#: Per chunk: probability of a point chunk instead of a set chunk; of a trajectory, of
#: joint states before it.
POINT_P, TRAJECTORY_P, JOINTS_P = 0.12, 0.1, 0.2
_HOSTILE = (math.nan, -math.nan, math.inf, -math.inf, 1e308, -1e308, 5e-324, 1e30, -1e30, 1e6)
_BAD_FRAMES = ('', 'world', 'Base', 'base ', 'x' * 300)


def _draw(rng, table):
    names = list(table)
    weights = np.array([table[k] for k in names], dtype=float)
    return names[int(rng.choice(len(names), p=weights / weights.sum()))]


def full_row(row19):
    """Return a (31,) state row of a WIDTH-column setpoint row."""
    row = np.zeros(31)
    row[:len(row19)] = row19
    return row


class Integration:
    """Seeded items of the integration topics; ``kinds`` counts what was drawn."""

    def __init__(self, gen, seed):
        self.gen = gen
        self.rng = np.random.default_rng([int(seed), 14])
        self.kinds = {}
        self.trajectories = []          # [(kind, expected or None)] in send order
        self.joint_states_sent = 0
        self.good_joint_states = {}     # stamp -> the row whose q it carries

    def _count(self, kind):
        self.kinds[kind] = self.kinds.get(kind, 0) + 1

    # ------------------------------------------------------------ setpoint/point
    def _hostile_row(self, kind):
        """Make a row for ``kind`` (value, quaternion, planar, singular, limits; else good)."""
        gen, rng = self.gen, self.rng
        row = gen.good_row()
        if kind.endswith('value'):
            for _ in range(int(rng.integers(1, 4))):
                row[int(rng.integers(19))] = _HOSTILE[int(rng.integers(len(_HOSTILE)))]
        elif kind.endswith('quaternion'):
            norm = float(rng.choice((0.0, 1e-8, 0.5, 0.9989, 1.0011, 1.01, 2.0, 1e300)))
            row[Column.ORIENTATION] *= norm
        elif kind.endswith('planar'):
            for col in rng.choice(PLANAR_COLUMNS[:6], size=int(rng.integers(1, 3)),  # x, y
                                  replace=False):
                row[col] = float(rng.choice((-1.0, 1.0)) * 10.0 ** rng.uniform(-7.0, -2.0))
        elif kind.endswith('singular'):
            yaw = 0.0 if rng.random() < 0.4 else float(rng.normal(0.0, 1.5))
            row = np.zeros(19)
            row[Column.Z] = float(rng.uniform(0.38, 0.52))
            row[Column.ORIENTATION] = euler_to_quaternion(0.0, 0.0, math.radians(yaw))
        elif kind.endswith('limits'):
            row = np.zeros(19)
            row[Column.Z] = float(rng.choice((rng.uniform(0.05, 0.36), rng.uniform(0.55, 1.0))))
            row[Column.ORIENTATION] = euler_to_quaternion(
                math.radians(rng.normal(0, 5)), math.radians(rng.normal(0, 5)),
                math.radians(rng.uniform(-30, 30)))
        return row

    def _point_msg(self, row, stamp, frame=BASE, velocities=True, accelerations=True):
        """Make a one-point message whose time (header.stamp + time_from_start) is ``stamp``."""
        tfs = int(self.rng.integers(0, 3)) * int(self.rng.integers(0, NS_PER_S))
        return topics.point_msg(full_row(row), stamp - tfs, frame, tfs, velocities,
                                accelerations)

    def point_item(self, kind=None):
        """Make one point of a random kind: (kind, [(POINT, bytes)], judged stamp)."""
        gen, rng = self.gen, self.rng
        kind = kind or _draw(rng, POINT_KINDS)
        self._count(kind)
        stamp = gen.next_stamp()
        frame = BASE
        bare = kind == 'point_bare'
        if kind == 'point_frame':
            frame = _BAD_FRAMES[int(rng.integers(len(_BAD_FRAMES)))]
        msg = self._point_msg(self._hostile_row(kind), stamp, frame,
                              velocities=not bare or rng.random() < 0.5,
                              accelerations=not bare or rng.random() < 0.5)
        if kind == 'point_count':
            point = msg.points[0]
            which = int(rng.integers(4))
            if which == 0:
                msg.points = [] if rng.random() < 0.5 else [point] * int(rng.integers(2, 4))
            elif which == 1:
                point.transforms = [] if rng.random() < 0.5 else list(point.transforms) * 2
            elif which == 2:
                point.velocities = list(point.velocities) * int(rng.integers(2, 4))
            else:
                point.accelerations = list(point.accelerations) * int(rng.integers(2, 4))
        elif kind == 'point_time':                       # header.stamp + time_from_start < 0
            msg.points[0].time_from_start.sec = -int(msg.header.stamp.sec) - 1
            msg.points[0].time_from_start.nanosec = 0
        raw = serialize_message(msg)
        if kind == 'point_bytes':
            raw = raw[:4 * int(rng.integers(1, len(raw) // 4))] if rng.random() < 0.8 \
                else b'\x00\x00' + raw[2:]              # big-endian encapsulation
        judged, outcome = gen.oracle.judge_point(raw)
        gen.record(judged, outcome)
        if kind == 'point_good' and outcome is not None:
            gen.good.append(judged)
        gen.sent_sets += 1
        return kind, [(POINT, raw)], judged

    def point_barrier(self):
        """Make a good point (velocities and accelerations) the runner waits for."""
        gen = self.gen
        stamp = gen.next_stamp()
        raw = serialize_message(self._point_msg(gen.good_row(), stamp))
        judged, outcome = gen.oracle.judge_point(raw)
        gen.record(judged, outcome)
        if outcome is not None:
            gen.good.append(judged)
        gen.sent_sets += 1
        return 'point_barrier', [(POINT, raw)], judged

    # ------------------------------------------------------- trajectory/platform
    def trajectory(self):
        """Make a whole trajectory: (kind, bytes, expected) with expected the oracle's or None."""
        gen, rng = self.gen, self.rng
        kind = _draw(rng, TRAJECTORY_KINDS)
        self._count('trajectory_' + kind)
        n = int(rng.integers(1, 13))
        start = int(rng.integers(0, len(gen.rows) - n))
        rows = [full_row(r) for r in gen.rows[start:start + n]]
        times = np.cumsum(rng.integers(1, 20_000_000, size=n))
        k = int(rng.integers(n))
        if kind in ('value', 'quaternion', 'planar', 'singular', 'limits'):
            rows[k] = full_row(self._hostile_row('trajectory_' + kind))
        elif kind == 'times' and n > 1:
            k = max(k, 1)
            times[k] = times[k - 1] - int(rng.integers(0, 2)) * int(rng.integers(1, 1000))
        elif kind == 'times':
            times[0] = -int(rng.integers(1, 1000))
        frame = _BAD_FRAMES[int(rng.integers(len(_BAD_FRAMES)))] if kind == 'frame' else BASE
        stamp = int(rng.integers(0, 2)) * gen.next_stamp()
        msg = topics.trajectory_msg(rows, times, stamp, frame)
        if kind == 'empty':
            msg.points = []
        elif kind == 'lists':
            point = msg.points[k]
            which = int(rng.integers(3))
            if which == 0:
                point.transforms = [] if rng.random() < 0.5 else list(point.transforms) * 2
            elif which == 1:
                point.velocities = list(point.velocities) * 2
            else:
                point.accelerations = list(point.accelerations) * 3
        raw = serialize_message(msg)
        if kind == 'bytes':
            raw = raw[:4 * int(rng.integers(1, len(raw) // 4))]
        expected = gen.oracle.judge_trajectory(raw)
        self.trajectories.append((kind, expected))
        return kind, raw, expected

    # --------------------------------------------------------------- joint_states
    def joint_states(self):
        """Make 1 to 4 JointState messages of random kinds (stamps fresh, unique)."""
        gen, rng = self.gen, self.rng
        msgs = []
        for _ in range(int(rng.integers(1, 5))):
            kind = _draw(rng, JOINT_KINDS)
            self._count('joint_states_' + kind)
            row = gen.good_row()
            sol = gen.oracle.model.solve_batch(PlatformState.from_array(full_row(row)[None]),
                                               parts=False)
            names, q, qd = list(JOINT_NAMES), list(sol.q[0]), list(sol.qd[0])
            if kind == 'shuffled':
                names += ['gripper', 'wheel']
                q += [0.25, -3.0]
                qd += [0.0, 1.0]
                order = rng.permutation(len(names))
                names, q, qd = ([v[i] for i in order] for v in (names, q, qd))
            elif kind == 'missing':
                k = int(rng.integers(4))
                del names[k], q[k], qd[k]
            elif kind == 'repeated':
                k = int(rng.integers(4))
                names.append(names[k])
                q.append(q[k])
                qd.append(qd[k])
            elif kind == 'lengths':
                if rng.random() < 0.5:
                    q = q[:int(rng.integers(0, 4))]
                else:
                    qd = qd[:int(rng.integers(1, 4))]
            elif kind == 'value':
                target = q if rng.random() < 0.6 else qd
                target[int(rng.integers(4))] = _HOSTILE[int(rng.integers(4))]
            elif kind == 'empty':
                names, q, qd = [], [], []
            elif kind == 'unreachable':
                how = int(rng.integers(3))
                if how == 0:
                    q = list(rng.uniform(-1.0, 3.0, 4))
                elif how == 1:
                    q[int(rng.integers(4))] = float(rng.choice((0.0, -0.5, 5.0, 1e6, 1e308)))
                else:
                    q = [q[0] + float(rng.uniform(0.1, 0.4))] + q[1:]
            elif kind == 'no_velocity':
                qd = []
            stamp = gen.next_stamp()
            if kind in ('good', 'shuffled', 'no_velocity'):
                self.good_joint_states[stamp] = row
            msgs.append((JOINTS, topics.joint_state_msg(names, q, qd, stamp)))
        self.joint_states_sent += len(msgs)
        return msgs
