"""
The fuzzer's generator: seeded hostile setpoint items and held-input updates (fuzz_node.py).

``Generator(seed, oracle, rows)`` makes items ``(kind, [(topic, msg)],
judged_stamp | None)`` of every kind in ``KINDS`` (``LATEST_KINDS`` for
``sync_policy: latest``) and books the oracle's verdict on each set the
node must judge; ``update`` / ``plan`` / ``settle`` draw an update of a
held input (wrench; latest: twist, accel) and the probe that proves which
value the node uses (see fuzz_node.py's docstring). The same seed gives the
same items, whatever the machine.
"""

import collections
import math

from bench.fuzz_oracle import (ACCEL, BASE, distinct, NS_PER_S, POSE, TOLERANCE, TOPIC_NAMES,
                               TWIST, WRENCH)
from geometry_msgs.msg import AccelStamped, PoseStamped, TwistStamped, WrenchStamped
from msg_adapters import fill_setpoint, stamp_ns
import numpy as np
from upspru_dynamics.core.state import Column
from upspru_dynamics.core.trajectory import euler_to_quaternion, reference_example
from upspru_dynamics.testing import set_stamp

#: Columns a setpoint set carries: pose, twist, accel (the jerks stay zero).
WIDTH = Column.JX
#: Values put into any field.
HOSTILE = (math.nan, -math.nan, math.inf, -math.inf, 1e308, -1e308, 5e-324, -5e-324,
           2.2250738585072014e-309, -1e-310, 1.7976931348623157e308, 1e30, -1e30, 1e6, 0.0)
NON_FINITE = (math.nan, -math.nan, math.inf, -math.inf)
BAD_FRAMES = ('', 'world', 'Base', 'base ', ' base', 'bas', 'base/', 'bäse', 'x' * 300)
QUAT_NORMS = (0.0, 1e-300, 1e-8, 0.5, 0.99, 0.9989, 0.9995, 0.99999, 1.000001, 1.0005,
              1.0011, 1.01, 2.0, 1e10, 1e300)
PLANAR = (Column.X, Column.Y, Column.VX, Column.VY, Column.AX, Column.AY)
#: Kind of item -> weight in the mix (sync_policy exact).
KINDS = {'good': 28, 'value': 22, 'quaternion': 8, 'planar': 7, 'limits': 5, 'valley': 7,
         'random_pose': 4, 'frame': 5, 'partial': 6, 'duplicate': 3, 'reordered': 3,
         'zero_stamp': 2}
#: The same for sync_policy latest: poses only (twist and accel are held inputs).
LATEST_KINDS = {'good': 30, 'value': 16, 'quaternion': 8, 'planar': 5, 'limits': 5,
                'valley': 7, 'random_pose': 4, 'frame': 5, 'duplicate': 4, 'reordered': 4,
                'zero_stamp': 2, 'age_edge': 5, 'motion_repeat': 5}
#: Most messages one setpoint topic may be ahead of another within a chunk (the
#: node's sync keeps 32 partial sets).
SKEW_LIMIT = 16
#: Added with --wrench: the held wrench resent unchanged within a chunk.
WRENCH_REPEAT = 3
#: Kind of wrench update -> weight.
WRENCH_KINDS = {'good': 35, 'zero': 8, 'value': 17, 'large': 10, 'frame': 15, 'burst': 10}
#: Kind of twist / accel update (latest) -> weight.
MOTION_KINDS = {'fresh': 33, 'stale': 9, 'future': 7, 'edge': 9, 'zero_stamp': 4, 'value': 12,
                'planar': 7, 'frame': 10, 'big': 9}
#: Probability of an update of a held input before a chunk (after a rejected barrier).
UPDATE_P = {TWIST: 0.25, ACCEL: 0.25, WRENCH: 0.4}
UPDATE_P_BAD = 0.8


def good_rows():
    """Known-good setpoint rows (WIDTH columns): the reference example, 401 samples."""
    return reference_example()(np.linspace(0.0, 4.0, 401)).data[:, :WIDTH].copy()


class Plan:
    """A probe for an update of held input ``topic``: candidates, outcomes, forks."""

    def __init__(self, topic, candidates, stamp, msgs, outcomes, forks):
        self.topic = topic
        self.candidates = candidates        # held messages, oldest first; the last is new
        self.stamp = stamp
        self.msgs = msgs                    # [(topic, msg)] of the probe
        self.outcomes = outcomes            # per candidate: (12,) or None
        self.forks = forks                  # per candidate: the oracle after the probe


# ------------------------------------------------------------------------- generator
class Generator:
    """
    Seeded source of setpoint items: ``(kind, [(topic, msg), ...], judged_stamp | None)``.

    ``judged_stamp`` is the stamp [ns] of a set (latest: a pose) the node must
    judge, else None. ``judged`` lists ``[stamp, outcome]`` in judging order,
    outcome the (12,) command the node must publish or None (rejected);
    ``expected`` maps a stamp to its last outcome. ``wrench``: updates of the
    held wrench too (``update``, ``plan``, ``settle``).
    """

    def __init__(self, seed, oracle, rows, wrench=False):
        self.types = (PoseStamped, TwistStamped, AccelStamped)
        self.wrench_type = WrenchStamped
        self.rng = np.random.default_rng(seed)
        self.oracle = oracle
        self.latest = oracle.latest
        self.wrench = bool(wrench)
        self.rows = rows
        self.stamp = 1_700_000_000 * NS_PER_S         # fresh stamps: strictly increasing
        self.first_stamp = self.stamp
        self.barrier_stamp = None                     # newest stamp known to be judged
        self.judged = []                              # [stamp, (12,) or None], in order
        self.expected = {}                            # judged stamp -> (12,) or None
        self.good = []                                # stamps of known-good sets
        kinds = dict(LATEST_KINDS if self.latest else KINDS)
        if self.wrench:
            kinds['wrench_repeat'] = WRENCH_REPEAT
        self.kinds = dict.fromkeys(kinds, 0)
        self.updates = collections.Counter()          # 'wrench good' -> updates sent
        self.probes = 0                               # probe sets judged
        self.late = 0                                 # probes judged before their update
        self.served_with_wrench = 0                   # served with a non-zero wrench
        self.served_with_zeroed = 0                   # latest: served, twist/accel as zero
        self.sent_sets = 0
        self.previous = None                          # messages of the previous complete set
        self.chunk_sent = [0, 0, 0]                   # messages per setpoint topic, this chunk
        self._field = 0                               # cycles through all WIDTH fields
        names = list(kinds)
        weights = np.array([kinds[k] for k in names], dtype=float)
        self._names, self._p = names, weights / weights.sum()

    # ------------------------------------------------------------------ messages
    def next_stamp(self):
        """Return a fresh stamp: 1 ms (+ a few us) after the previous one."""
        self.stamp += NS_PER_S // 1000 + int(self.rng.integers(0, 50)) * 1000
        return self.stamp

    def messages(self, row, stamp, frames=(BASE, BASE, BASE)):
        """Pose, twist and accel messages of a WIDTH-column row, all at ``stamp`` [ns]."""
        pose, twist, accel = (t() for t in self.types)
        for msg, frame in zip((pose, twist, accel), frames):
            msg.header.frame_id = frame
            msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(int(stamp), NS_PER_S)
        fill_setpoint(row, pose, twist, accel)
        return pose, twist, accel

    def good_row(self):
        return self.rows[int(self.rng.integers(len(self.rows)))].copy()

    def _sent(self, msgs):
        """Return the (topic, msg) pairs that carry a setpoint: the set, or (latest) the pose."""
        return [(POSE, msgs[0])] if self.latest else list(enumerate(msgs))

    def record(self, stamp, outcome):
        """Book a judged setpoint and its outcome."""
        self.judged.append([stamp, outcome])
        self.expected[stamp] = outcome
        if outcome is not None:
            if np.any(self.oracle.server.state.data[Column.EXTERNAL_FORCE.start:] != 0.0):
                self.served_with_wrench += 1
            if self.oracle.notes:
                self.served_with_zeroed += 1

    # --------------------------------------------------------------------- items
    def complete(self, kind, row, frames=(BASE, BASE, BASE)):
        """Make a complete set (latest: a pose) at a fresh stamp, judged by the oracle."""
        stamp = self.next_stamp()
        msgs = self.messages(row, stamp, frames)
        self.record(stamp, self.oracle.judge_messages(msgs))
        if kind == 'good':
            self.good.append(stamp)
        self.previous = msgs
        self.sent_sets += 1
        return kind, self._sent(msgs), stamp

    def barrier(self):
        """Make a known-good set the runner waits for."""
        return self.complete('good', self.good_row())

    def new_chunk(self):
        """Start a chunk (sent back to back, ending on a barrier the node drains)."""
        self.chunk_sent = [0, 0, 0]

    def item(self):
        """
        One item of a random kind.

        Partial sets are held back while one topic's queue is ``SKEW_LIMIT``
        messages ahead of another's within the chunk: the node takes one
        message per topic a round, so a pose that far ahead meets its twist
        only after the sync's 32 partial sets (or max_setpoint_age) have
        dropped a complete set that was still being taken.
        """
        kind = self._names[int(self.rng.choice(len(self._names), p=self._p))]
        if kind == 'partial' and max(self.chunk_sent) - min(self.chunk_sent) >= SKEW_LIMIT:
            kind = 'good'
        if kind in ('duplicate', 'reordered', 'zero_stamp') and (
                self.previous is None or self.barrier_stamp is None):
            kind = 'good'
        held = self.oracle.held
        if (kind in ('age_edge', 'motion_repeat') and held[TWIST] is None
                and held[ACCEL] is None) or (kind == 'wrench_repeat' and held[WRENCH] is None):
            kind = 'good'
        self.kinds[kind] += 1
        item = getattr(self, '_' + kind)(kind)
        for topic, _ in item[1]:
            if topic < len(self.chunk_sent):
                self.chunk_sent[topic] += 1
        return item

    def _good(self, kind):
        return self.complete(kind, self.good_row())

    def _value(self, kind):
        row = self.good_row()
        rng = self.rng
        width = Column.VX if self.latest else WIDTH            # latest: the pose's fields
        for _ in range(int(rng.integers(1, 4))):
            col = self._field if rng.random() < 0.5 else int(rng.integers(width))
            self._field = (self._field + 1) % width
            row[col] = HOSTILE[int(rng.integers(len(HOSTILE)))]
        return self.complete(kind, row)

    def _quaternion(self, kind):
        row = self.good_row()
        rng = self.rng
        norm = QUAT_NORMS[int(rng.integers(len(QUAT_NORMS)))] if rng.random() < 0.7 \
            else float(rng.uniform(0.0, 3.0))
        if norm == 0.0 or rng.random() < 0.1:
            row[Column.ORIENTATION] = 0.0 if norm == 0.0 else rng.normal(size=4) * norm
        else:
            row[Column.ORIENTATION] *= norm
        return self.complete(kind, row)

    def _planar(self, kind):
        row = self.good_row()
        rng = self.rng
        columns = PLANAR[:2] if self.latest else PLANAR        # latest: the pose's x, y
        size = int(rng.integers(1, 3 if self.latest else 4))
        for col in rng.choice(columns, size=size, replace=False):
            row[col] = float(rng.choice((-1.0, 1.0)) * 10.0 ** rng.uniform(-7.0, -2.0))
        return self.complete(kind, row)

    def _pose(self, z, roll_deg, pitch_deg, yaw_deg):
        row = np.zeros(WIDTH)
        row[Column.Z] = z
        row[Column.ORIENTATION] = euler_to_quaternion(
            math.radians(roll_deg), math.radians(pitch_deg), math.radians(yaw_deg))
        if self.rng.random() < 0.5:                           # with some motion
            row[Column.VZ], row[Column.AZ] = (self.rng.normal(0.0, 0.05),
                                              self.rng.normal(0.0, 0.5))
            row[Column.ANGULAR_VELOCITY] = self.rng.normal(0.0, 0.05, 3)
        return row

    def _limits(self, kind):
        rng = self.rng
        z = float(rng.choice((rng.uniform(0.05, 0.36), rng.uniform(0.55, 1.0))))
        return self.complete(kind, self._pose(z, rng.normal(0, 5), rng.normal(0, 5),
                                              rng.uniform(-30, 30)))

    def _valley(self, kind):
        rng = self.rng
        yaw = 0.0 if rng.random() < 0.3 else float(rng.normal(0.0, 1.5))
        tilt = 0.0 if rng.random() < 0.5 else 1.0
        return self.complete(kind, self._pose(float(rng.uniform(0.38, 0.52)),
                                              tilt * rng.normal(0, 2), tilt * rng.normal(0, 2),
                                              yaw))

    def _random_pose(self, kind):
        rng = self.rng
        row = self.good_row()
        row[Column.Z] = rng.uniform(0.0, 1.0)
        quat = rng.normal(size=4)
        row[Column.ORIENTATION] = quat / np.linalg.norm(quat)
        return self.complete(kind, row)

    def _frame(self, kind):
        rng = self.rng
        frames = [BASE, BASE, BASE]
        bad = [POSE] if self.latest else rng.choice(
            3, size=int(rng.integers(1, 4)), replace=False)
        for k in bad:
            frames[k] = BAD_FRAMES[int(rng.integers(len(BAD_FRAMES)))]
        return self.complete(kind, self.good_row(), tuple(frames))

    def _partial(self, kind):
        """Make a proper subset of a set (fresh stamps), or a set with mismatched stamps."""
        rng = self.rng
        stamp = self.next_stamp()
        msgs = self.messages(self.good_row(), stamp)
        if rng.random() < 0.3:                                 # stamps that do not match
            other = self.next_stamp()
            k = int(rng.integers(3))
            msgs[k].header.stamp.sec, msgs[k].header.stamp.nanosec = divmod(other, NS_PER_S)
            return kind, list(enumerate(msgs)), None
        keep = [k for k in range(3) if rng.random() < 0.5]
        if len(keep) == 3:
            keep = keep[:2]
        if not keep:
            keep = [0]                                         # a pose alone
        return kind, [(k, msgs[k]) for k in keep], None

    def _duplicate(self, kind):
        """Resend the previous set, the same messages: exact drops it, latest judges it again."""
        if self.latest:
            stamp = stamp_ns(self.previous[0].header.stamp)
            self.record(stamp, self.oracle.judge_pose(self.previous[0]))
            return kind, [(POSE, self.previous[0])], stamp
        return kind, list(enumerate(self.previous)), None

    def _old(self, kind, stamp):
        """Make a set at an old ``stamp``: exact drops it (not new), latest judges it."""
        msgs = self.messages(self.good_row(), stamp)
        if not self.latest:
            return kind, list(enumerate(msgs)), None
        self.record(stamp, self.oracle.judge_pose(msgs[0]))
        self.previous = msgs
        return kind, [(POSE, msgs[0])], stamp

    def _reordered(self, kind):
        """Make a complete set stamped before a set already judged."""
        rng = self.rng
        return self._old(kind, int(rng.integers(self.first_stamp - NS_PER_S,
                                                self.barrier_stamp + 1)))

    def _zero_stamp(self, kind):
        return self._old(kind, 0)

    def _age_edge(self, kind):
        """Latest: a pose max_setpoint_age (-1, 0, +1 ns) after a held twist / accel stamp."""
        rng = self.rng
        held = [m for m in (self.oracle.held[TWIST], self.oracle.held[ACCEL]) if m is not None]
        ref = held[int(rng.integers(len(held)))]
        return self._old(kind, stamp_ns(ref.header.stamp) + self.oracle.max_age
                         + int(rng.integers(-1, 2)))

    def _motion_repeat(self, kind):
        """Latest: resend the held twist or accel unchanged (no outcome depends on when)."""
        topics = [t for t in (TWIST, ACCEL) if self.oracle.held[t] is not None]
        topic = topics[int(self.rng.integers(len(topics)))]
        return kind, [(topic, self.oracle.held[topic])], None

    def _wrench_repeat(self, kind):
        """Resend the held wrench unchanged (no outcome depends on when it is taken)."""
        return kind, [(WRENCH, self.oracle.held[WRENCH])], None

    # ------------------------------------------------------------ held inputs
    def held_topics(self):
        """Topics of the held inputs this run updates."""
        return ((TWIST, ACCEL) if self.latest else ()) + ((WRENCH,) if self.wrench else ())

    def due_updates(self):
        """Topics to update before the next chunk, in a random order."""
        topics = list(self.held_topics())
        if not topics:
            return []
        bad = bool(self.judged) and self.judged[-1][1] is None    # the last barrier rejected
        due = [t for t in topics if self.rng.random() < (UPDATE_P_BAD if bad else UPDATE_P[t])]
        return [due[k] for k in self.rng.permutation(len(due))]

    def _wrench_msg(self, kind):
        """Make a wrench of ``kind`` (good, zero, value, large, frame, poison)."""
        rng = self.rng
        msg = self.wrench_type()
        msg.header.frame_id = BASE
        values = np.concatenate([rng.normal(0.0, 40.0, 3), rng.normal(0.0, 1.5, 3)])
        if kind == 'zero':
            values[:] = 0.0
        elif kind == 'value':
            for col in rng.choice(6, size=int(rng.integers(1, 4)), replace=False):
                values[col] = HOSTILE[int(rng.integers(len(HOSTILE)))]
        elif kind == 'large':
            values[int(rng.integers(6))] = float(rng.choice((-1.0, 1.0))
                                                 * 10.0 ** rng.uniform(2.0, 7.0))
        elif kind == 'frame' or (kind == 'poison' and rng.random() < 0.5):
            msg.header.frame_id = BAD_FRAMES[int(rng.integers(len(BAD_FRAMES)))]
        elif kind == 'poison':
            values[int(rng.integers(6))] = NON_FINITE[int(rng.integers(len(NON_FINITE)))]
        set_stamp(msg, (0, self.stamp, int(rng.integers(0, self.stamp)))[int(rng.integers(3))])
        f, m = msg.wrench.force, msg.wrench.torque
        f.x, f.y, f.z, m.x, m.y, m.z = (float(v) for v in values)
        return msg

    def _motion_msg(self, topic, kind):
        """Make a latest twist (TWIST) or accel (ACCEL) of ``kind``; stamps off the us grid."""
        rng = self.rng
        msg = self.types[topic]()
        msg.header.frame_id = BASE
        row = self.good_row()
        values = (row[Column.LINEAR_VELOCITY.start:Column.ANGULAR_VELOCITY.stop] if topic == TWIST
                  else row[Column.LINEAR_ACCELERATION.start:Column.ANGULAR_ACCELERATION.stop])
        ms = NS_PER_S // 1000
        stamp = self.stamp + int(rng.integers(0, 3 * ms))
        if kind == 'stale':
            stamp = self.stamp - self.oracle.max_age - int(rng.integers(0, 50 * ms))
        elif kind == 'future':
            stamp = self.stamp + int(rng.integers(150 * ms, NS_PER_S))
        elif kind == 'edge':
            stamp = self.stamp - self.oracle.max_age + int(rng.integers(2 * ms, 30 * ms))
        elif kind == 'value':
            for col in rng.choice(6, size=int(rng.integers(1, 3)), replace=False):
                values[col] = HOSTILE[int(rng.integers(len(HOSTILE)))]
        elif kind == 'planar':
            values[int(rng.integers(2))] = float(rng.choice((-1.0, 1.0))
                                                 * 10.0 ** rng.uniform(-7.0, -2.0))
        elif kind == 'frame':
            msg.header.frame_id = BAD_FRAMES[int(rng.integers(len(BAD_FRAMES)))]
        elif kind == 'big':
            values[3 + int(rng.integers(3))] = float(rng.choice((-1.0, 1.0))
                                                     * 10.0 ** rng.uniform(0.0, 3.0))
        # Off the microsecond grid of the setpoint stamps: an age_edge pose never shares
        # a stamp with a probe or barrier.
        stamp = 0 if kind == 'zero_stamp' else stamp // 1000 * 1000 + int(rng.integers(2, 999))
        set_stamp(msg, stamp)
        vec = msg.twist if topic == TWIST else msg.accel
        vec.linear.x, vec.linear.y, vec.linear.z, vec.angular.x, vec.angular.y, \
            vec.angular.z = (float(v) for v in values)
        return msg

    def draw_update(self, topic):
        """Draw a candidate update of ``topic``: (label, [messages]), the last one holds."""
        rng = self.rng
        table = WRENCH_KINDS if topic == WRENCH else MOTION_KINDS
        names = list(table)
        weights = np.array([table[k] for k in names], dtype=float)
        kind = names[int(rng.choice(len(names), p=weights / weights.sum()))]
        if topic != WRENCH:
            return f'{TOPIC_NAMES[topic]} {kind}', [self._motion_msg(topic, kind)]
        if kind == 'burst':
            msgs = [self._wrench_msg('poison') for _ in range(int(rng.integers(1, 4)))]
            msgs.append(self._wrench_msg(('good', 'zero')[int(rng.integers(2))]))
        else:
            msgs = [self._wrench_msg(kind)]
        return f'wrench {kind}', msgs

    def restoring_update(self, topic):
        """Make the benign value of ``topic``: a zero wrench, a fresh good twist / accel."""
        if topic == WRENCH:
            return 'wrench restore', [self._wrench_msg('zero')]
        return f'{TOPIC_NAMES[topic]} restore', [self._motion_msg(topic, 'fresh')]

    def plan(self, topic, candidates, tries=12):
        """
        Find a probe that tells the last candidate's outcome from every other one's.

        ``candidates``: the held messages of ``topic`` the node may be using,
        oldest first (the first is the oracle's). Candidates the probe cannot
        tell apart must leave the same counters and latch. None if not found.
        """
        stamp = self.next_stamp()
        for _ in range(tries):
            msgs = self.messages(self.good_row(), stamp)
            outcomes, forks = [], []
            for candidate in candidates:
                fork = self.oracle.fork()
                fork.hold(topic, candidate)
                outcomes.append(fork.judge_messages(msgs))
                forks.append(fork)
            last = len(candidates) - 1
            if not all(distinct(outcomes[last], outcomes[k]) for k in range(last)):
                continue
            if all(forks[i].signature() == forks[k].signature() for i in range(last)
                   for k in range(i) if not distinct(outcomes[i], outcomes[k])):
                return Plan(topic, list(candidates), stamp, self._sent(msgs), outcomes, forks)
        return None

    def update(self, topic, restore=False, draws=8):
        """Draw an update of ``topic`` some probe resolves: (label, msgs, plan) or None."""
        for _ in range(1 if restore else draws):
            label, msgs = self.restoring_update(topic) if restore else self.draw_update(topic)
            plan = self.plan(topic, [self.oracle.held[topic]] + msgs)
            if plan is not None:
                return label, msgs, plan
        return None

    def settle(self, plan, verdict):
        """
        Commit the node's ``verdict`` on ``plan``'s probe ((12,) served or None).

        Returns None when the update is in force, a new Plan when the node
        judged the probe before taking it (probe again), or a failure string.
        """
        matches = [k for k, out in enumerate(plan.outcomes)
                   if (out is None) == (verdict is None)
                   and (out is None or float(np.abs(out - verdict).max()) <= TOLERANCE)]
        if not matches:
            got = 'rejected' if verdict is None else f'served {np.round(verdict, 6).tolist()}'
            return (f'probe {plan.stamp} ({TOPIC_NAMES[plan.topic]} update): the node '
                    f'{got}, which no candidate input gives (oracle: '
                    f'{["rejected" if o is None else "served" for o in plan.outcomes]})')
        first = matches[0]
        self.oracle = plan.forks[first]
        self.record(plan.stamp, plan.outcomes[first])
        self.probes += 1
        self.sent_sets += 1
        if first == len(plan.candidates) - 1:
            return None
        self.late += 1
        new = self.plan(plan.topic, plan.candidates[first:])
        if new is None:
            return (f'probe {plan.stamp}: the {TOPIC_NAMES[plan.topic]} update was not taken '
                    f'yet and no probe tells it apart')
        return new
