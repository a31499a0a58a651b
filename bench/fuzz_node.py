"""
Topic-level fuzzer of dynamics_node: hostile setpoints over real DDS (make fuzz).

A seeded generator (the seed is printed; ``--seed`` replays a run) makes
setpoint sets of every hostile kind: NaN, +-inf, +-1e308 and denormals in
any field of pose, twist and accel; quaternions of random norm (0 too); x/y
offsets; poses beyond the joint limits and at or near the singular valley
(zero yaw); wrong and empty frame ids; duplicate, reordered and zero stamps;
partial sets (a pose with no matching twist or accel, mismatched stamps);
bursts far above the rate. Known-good setpoints (the reference example) are
interleaved throughout; some of them are barriers the fuzzer waits for.

An oracle in this process judges every complete set as the node must
(``Watchdog`` screening and judging, ``RobotModel.solve`` for the numbers),
in send order: sets with strictly increasing stamps complete in send order
whatever the interleaving of the three topics, so the outcome is
deterministic. Checked after a run: no NaN or infinity on
``actuator/command``; no command for a rejected or never-complete set;
every set the oracle serves (every good one among them) is served as often
as the oracle serves it (once; in ``latest`` a resent pose is judged
again), in the oracle's order, and matches the core to 1e-9; the node is
alive; the watchdog's counters equal the fuzzer's: ``setpoints_received``
= sets judged, ``commands_published`` = commands seen,
``setpoints_rejected`` = the rest (``latest``: nothing dropped, no partial
sets).

Modes. The default (``make fuzz``) is ``sync_policy: exact`` with no
wrench. ``--wrench`` adds updates of the held external wrench
(``setpoint/wrench``, at the platform COM) between chunks: good ones, zero,
NaN / inf / 1e308 / denormals in any component, huge finite ones (beyond
``effort_limit`` or the core's 1e6 bound), wrong frames, and bursts of
poisoned wrenches ending in a good one (only the latest holds). The oracle
models the node: a wrench's six values enter the state as it arrives and
stay until the next one; its frame is checked with every later setpoint,
after the pose, twist and accel frames (wrong: rejected, no latch); a
non-finite component rejects the setpoint at screening; finite ones are
solved with (beyond the core's bound: rejected with the pose's singularity
measures, which may latch; a torque above the limit: ERROR), and served
torques include them. Wrench messages carry no stamp semantics.

``--sync-policy latest`` starts the node with ``sync_policy: latest``; the
items then are poses only (every one judged: duplicates, reordered and
zero stamps too, and ``age_edge``, a pose exactly ``max_setpoint_age``
-1 / 0 / +1 ns after a held twist or accel stamp). As in the node, each
pose is computed with the twist and the accel received last; one not
received yet, or whose stamp is more than ``max_setpoint_age`` behind the
pose's, counts as zero (a WARN; its frame is then not checked); ages are
integer ns, so one from the future counts. Twist and accel change only by
updates between chunks (fresh, stale, future, zero and near-the-limit
stamps, NaN / inf, x/y offsets, huge rates, wrong frames); no partial
sets. ``--wrench`` combines with it.

Determinism of updates. Messages on different topics are not ordered over
DDS (the node's loop takes a pose before a twist that came first), so an
update of a held input is sent only when the node is idle (the previous
barrier judged), followed by a probe: a good set the oracle judges under
every candidate (the old value, each message sent, the new value), chosen
so that the new value's outcome (served with its numbers, or rejected) is
told apart from every other one's, and nothing else is sent until the
node's verdict is known (its command, or a status whose
``setpoints_received`` counts the probe; ``commands_published`` then tells
served from rejected). A verdict matching the new value proves it in force
(taken before the probe was judged, nothing else in flight); one matching
an older candidate (``late``: the update not taken yet) commits that
branch and probes again. An update no probe tells apart (e.g. bad after
bad) is redrawn, so at most one held input is bad at a time. Within a
chunk held messages are only resent unchanged (``wrench_repeat``,
``motion_repeat``), which the node may take at any point without changing
an outcome. A barrier the oracle rejects (a bad held input) is awaited by
its count instead of a command; a run ends on a served barrier (held
inputs restored first), so every command is in the log. Probes are judged
sets like any other (counted, checked).

Discovery: a message sent before the node's side has matched the peer can
be lost, so the first barrier (the same messages) is resent if it is not
served within 3 s, and an update is resent unchanged after 10 late probes.
The node runs with ``qos.depth`` 1000 (and the fuzzer's topics too) so that
bursts are queued, not overwritten: every message sent reaches the node.
"""

import argparse
import collections
import copy
import math
import os
from pathlib import Path
import sys
import time

import numpy as np

REPO = Path(__file__).resolve().parents[1]
for _path in (REPO, REPO / 'test'):              # the checkout; harness: its test support
    if str(_path) not in sys.path:
        sys.path.insert(0, str(_path))

import harness  # noqa: E402, I100
from msg_adapters import fill_setpoint, stamp_ns  # noqa: E402
from upspru_dynamics import PlatformState, RobotModel  # noqa: E402
from upspru_dynamics.trajectory import euler_to_quaternion, reference_example  # noqa: E402
from upspru_dynamics.watchdog import ERROR, Watchdog, WatchdogConfig  # noqa: E402

NS_PER_S = 1_000_000_000
DOMAIN = 30
DEPTH = 1000
BASE = 'base'
#: The node's max_setpoint_age (default 0.1 s), in ns as the node computes it.
MAX_AGE_NS = int(0.1 * NS_PER_S)
#: Topic index of harness.Peer.pubs (and of a held input in Oracle.held).
POSE, TWIST, ACCEL, WRENCH = 0, 1, 2, 3
TOPIC_NAMES = ('pose', 'twist', 'accel', 'wrench')
#: Largest |command - core| accepted; smallest difference that tells two outcomes apart.
TOLERANCE = 1e-9
DISTINCT = 1e-7
#: Values put into any field.
HOSTILE = (math.nan, -math.nan, math.inf, -math.inf, 1e308, -1e308, 5e-324, -5e-324,
           2.2250738585072014e-309, -1e-310, 1.7976931348623157e308, 1e30, -1e30, 1e6, 0.0)
NON_FINITE = (math.nan, -math.nan, math.inf, -math.inf)
BAD_FRAMES = ('', 'world', 'Base', 'base ', ' base', 'bas', 'base/', 'bäse', 'x' * 300)
QUAT_NORMS = (0.0, 1e-300, 1e-8, 0.5, 0.99, 0.9989, 0.9995, 0.99999, 1.000001, 1.0005,
              1.0011, 1.01, 2.0, 1e10, 1e300)
PLANAR = (0, 1, 7, 8, 13, 14)
#: Kind of item -> weight in the mix (sync_policy exact).
KINDS = {'good': 28, 'value': 22, 'quaternion': 8, 'planar': 7, 'limits': 5, 'valley': 7,
         'random_pose': 4, 'frame': 5, 'partial': 6, 'duplicate': 3, 'reordered': 3,
         'zero_stamp': 2}
#: The same for sync_policy latest: poses only (twist and accel are held inputs).
LATEST_KINDS = {'good': 30, 'value': 16, 'quaternion': 8, 'planar': 5, 'limits': 5,
                'valley': 7, 'random_pose': 4, 'frame': 5, 'duplicate': 4, 'reordered': 4,
                'zero_stamp': 2, 'age_edge': 5, 'motion_repeat': 5}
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
#: Probes sent for one update before giving up; late probes before it is resent.
PROBE_LIMIT = 50
RESEND_AFTER = 10
#: The first barrier: attempts (the same messages) and seconds to wait for each.
FIRST_ATTEMPTS, FIRST_WAIT = 4, 3.0


def good_rows():
    """Known-good setpoint rows (19 columns): the reference example, 401 samples."""
    return reference_example()(np.linspace(0.0, 4.0, 401)).data[:, :19].copy()


def set_stamp(msg, stamp):
    """Set ``msg.header.stamp`` to ``stamp`` [ns]."""
    msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(int(stamp), NS_PER_S)


def distinct(a, b):
    """Tell whether two outcomes ((12,) served or None rejected) are told apart by the node."""
    if (a is None) != (b is None):
        return True
    return a is not None and float(np.abs(a - b).max()) > DISTINCT


def command_vector(msg):
    """(q, qd, effort) of a JointState as one (12,) array."""
    return np.concatenate([msg.position, msg.velocity, msg.effort]).astype(float)


# ---------------------------------------------------------------------------- oracle
class Oracle:
    """
    Judges setpoints as dynamics_node does (default parameters); keeps the latch.

    ``latest``: the node runs ``sync_policy: latest``; ``held`` are the inputs
    that hold until replaced, by topic index: the wrench (both policies) and,
    in latest, the twist and accel (None: none received yet).
    """

    def __init__(self, model=None, latest=False, max_age_ns=MAX_AGE_NS):
        import msg_adapters as adapt
        self.adapt = adapt
        self.model = model or RobotModel.default()
        self.state = PlatformState.zeros()
        self.data = self.state.data
        self.watchdog = Watchdog(WatchdogConfig(joint_limits=self.model.joint_limits))
        self.latest = bool(latest)
        self.max_age = int(max_age_ns)
        self.held = [None, None, None, None]
        self.wrench_frame = None
        self.notes = ()                     # of the last setpoint judged (latest: zeros)

    def fork(self):
        """Make an independent copy (to judge under a candidate input without committing)."""
        other = copy.copy(self)
        other.state = self.state.copy()
        other.data = other.state.data
        other.watchdog = copy.deepcopy(self.watchdog)
        other.held = list(self.held)
        return other

    def signature(self):
        """Return what later outcomes depend on: the counters and the latch."""
        wd = self.watchdog
        return (wd.setpoints_received, wd.commands_published, wd.setpoints_rejected,
                wd.singular_latched)

    def hold(self, topic, msg):
        """
        Take a held input as the node does when it arrives.

        The wrench's values go into the state at once and its frame is
        checked with every later setpoint; a latest twist / accel is kept
        as it is (judged with each pose). ``msg`` None: none yet.
        """
        self.held[topic] = msg
        if topic == WRENCH:
            if msg is None:
                self.data[25:31] = 0.0
                self.wrench_frame = None
            else:
                self.adapt.wrench_into(msg, self.data)
                self.wrench_frame = msg.header.frame_id

    def judge(self, pose, twist, accel, notes=()):
        """
        (q, qd, effort) as one (12,) array if the node must serve the setpoint, else None.

        ``twist`` / ``accel`` None count as zero (latest). The order of the
        checks is the node's: frames (pose, twist, accel, wrench), screening
        (every value of the state, the held wrench too), the core, the judge.
        """
        adapt, wd, data = self.adapt, self.watchdog, self.data
        self.notes = notes
        frames = [pose.header.frame_id] + [m.header.frame_id for m in (twist, accel)
                                           if m is not None]
        if self.wrench_frame is not None:
            frames.append(self.wrench_frame)
        if any(f != BASE for f in frames):
            wd.reject('frame')
            return None
        adapt.setpoint_into(pose, twist, accel, data)
        if wd.screen(data) is not None:
            wd.reject('screen')
            return None
        try:
            sol = self.model.solve(self.state, parts=False)
        except ValueError:
            try:
                det, icond = self.model.singularity(self.state.position, self.state.orientation)
            except ValueError:
                det, icond = math.nan, math.nan
            wd.reject('solve', None, det, icond)
            return None
        wd.judge(sol.q, sol.qd, sol.tau, sol.det_jacobian, sol.inverse_condition,
                 notes=notes)
        if wd.level == ERROR:
            return None
        wd.published()
        return np.concatenate([sol.q, sol.qd, sol.tau]).astype(float)

    def judge_pose(self, pose):
        """Latest: judge ``pose`` with the held twist and accel (missing or too old: zero)."""
        stamp = stamp_ns(pose.header.stamp)
        twist, accel = self.held[TWIST], self.held[ACCEL]
        notes = []
        if twist is None or stamp - stamp_ns(twist.header.stamp) > self.max_age:
            twist = None
            notes.append('twist counted as zero')
        if accel is None or stamp - stamp_ns(accel.header.stamp) > self.max_age:
            accel = None
            notes.append('accel counted as zero')
        return self.judge(pose, twist, accel, tuple(notes))

    def judge_messages(self, msgs):
        """Judge what a probe or item sends: a complete set (exact) or a pose (latest)."""
        if self.latest:
            return self.judge_pose(msgs[0])
        return self.judge(*msgs)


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
        from geometry_msgs.msg import AccelStamped, PoseStamped, TwistStamped, WrenchStamped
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
        self._field = 0                               # cycles through all 19 fields
        names = list(kinds)
        weights = np.array([kinds[k] for k in names], dtype=float)
        self._names, self._p = names, weights / weights.sum()

    # ------------------------------------------------------------------ messages
    def next_stamp(self):
        """Return a fresh stamp: 1 ms (+ a few us) after the previous one."""
        self.stamp += NS_PER_S // 1000 + int(self.rng.integers(0, 50)) * 1000
        return self.stamp

    def messages(self, row, stamp, frames=(BASE, BASE, BASE)):
        """Pose, twist and accel messages of a 19-column row, all at ``stamp`` [ns]."""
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

    def _record(self, stamp, outcome):
        """Book a judged setpoint and its outcome."""
        self.judged.append([stamp, outcome])
        self.expected[stamp] = outcome
        if outcome is not None:
            if np.any(self.oracle.data[25:31] != 0.0):
                self.served_with_wrench += 1
            if self.oracle.notes:
                self.served_with_zeroed += 1

    # --------------------------------------------------------------------- items
    def complete(self, kind, row, frames=(BASE, BASE, BASE)):
        """Make a complete set (latest: a pose) at a fresh stamp, judged by the oracle."""
        stamp = self.next_stamp()
        msgs = self.messages(row, stamp, frames)
        self._record(stamp, self.oracle.judge_messages(msgs))
        if kind == 'good':
            self.good.append(stamp)
        self.previous = msgs
        self.sent_sets += 1
        return kind, self._sent(msgs), stamp

    def barrier(self):
        """Make a known-good set the runner waits for."""
        return self.complete('good', self.good_row())

    def item(self):
        """One item of a random kind."""
        kind = self._names[int(self.rng.choice(len(self._names), p=self._p))]
        if kind in ('duplicate', 'reordered', 'zero_stamp') and (
                self.previous is None or self.barrier_stamp is None):
            kind = 'good'
        held = self.oracle.held
        if (kind in ('age_edge', 'motion_repeat') and held[TWIST] is None
                and held[ACCEL] is None) or (kind == 'wrench_repeat' and held[WRENCH] is None):
            kind = 'good'
        self.kinds[kind] += 1
        return getattr(self, '_' + kind)(kind)

    def _good(self, kind):
        return self.complete(kind, self.good_row())

    def _value(self, kind):
        row = self.good_row()
        rng = self.rng
        width = 7 if self.latest else 19                      # latest: the pose's fields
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
            row[3:7] = 0.0 if norm == 0.0 else rng.normal(size=4) * norm
        else:
            row[3:7] *= norm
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
        row = np.zeros(19)
        row[2] = z
        row[3:7] = euler_to_quaternion(math.radians(roll_deg), math.radians(pitch_deg),
                                       math.radians(yaw_deg))
        if self.rng.random() < 0.5:                           # with some motion
            row[9], row[15] = self.rng.normal(0.0, 0.05), self.rng.normal(0.0, 0.5)
            row[10:13] = self.rng.normal(0.0, 0.05, 3)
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
        row[2] = rng.uniform(0.0, 1.0)
        quat = rng.normal(size=4)
        row[3:7] = quat / np.linalg.norm(quat)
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
            self._record(stamp, self.oracle.judge_pose(self.previous[0]))
            return kind, [(POSE, self.previous[0])], stamp
        return kind, list(enumerate(self.previous)), None

    def _old(self, kind, stamp):
        """Make a set at an old ``stamp``: exact drops it (not new), latest judges it."""
        msgs = self.messages(self.good_row(), stamp)
        if not self.latest:
            return kind, list(enumerate(msgs)), None
        self._record(stamp, self.oracle.judge_pose(msgs[0]))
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
        values = row[7:13] if topic == TWIST else row[13:19]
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
        self._record(plan.stamp, plan.outcomes[first])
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


# ---------------------------------------------------------------------------- runner
def start_node(prefix, domain, namespace, workdir, extra=None, sync_policy='exact'):
    """Start dynamics_node as ``ros2 run`` would, queues deep enough for the bursts."""
    tag = namespace.strip('/').replace('/', '_')
    params = Path(workdir) / f'fuzz_params_{os.getpid()}_{tag}.yaml'
    text = f'/**:\n  ros__parameters:\n    qos:\n      depth: {DEPTH}\n'
    if sync_policy != 'exact':
        text += f'    sync_policy: {sync_policy}\n'
    params.write_text(text + (extra or ''))
    argv = [harness.executable(prefix, 'dynamics_node'), '--ros-args', '--params-file',
            params, '-r', f'__ns:={namespace}']
    return harness.NodeProcess(argv, env=harness.ros_env(domain, prefix))


def final_status(peer, expected_received, timeout=10.0):
    """Return the first status whose setpoints_received reaches the count (or the last)."""
    def reached(status):
        value = harness.key_values(status).get('setpoints_received', '0')
        return int(value) >= expected_received

    status = peer.wait_status(reached, timeout=timeout)
    if status is None and peer.statuses:
        status = peer.statuses[-1]
    if status is not None:                           # one more, to see nothing follows
        later = peer.wait_status(lambda s: True, start=peer.status_mark(), timeout=1.0)
        status = later or status
    return status


def publish(peer, pairs):
    """Publish ``(topic, msg)`` pairs in order."""
    pubs = peer.pubs
    for topic, msg in pairs:
        pubs[topic].publish(msg)


def received_at_least(count):
    """Predicate: a status whose setpoints_received is at least ``count``."""
    return lambda s: int(harness.key_values(s).get('setpoints_received', '0')) >= count


def await_judged(gen, peer, mark, timeout=10.0):
    """
    Wait until the node has judged the last set sent (a barrier); True if it did.

    Served: its command. Rejected (a bad held input): a status counting it.
    """
    stamp, outcome = gen.judged[-1]
    if outcome is not None:
        return peer.wait_command(stamp, timeout) is not None
    return peer.wait_status(received_at_least(len(gen.judged)), timeout,
                            start=mark) is not None


def observe(peer, stamp, counts, mark, timeout=10.0):
    """
    Wait for the node's verdict on a probe at ``stamp``: its (12,) command, None or a string.

    None: rejected; a string: what went wrong.

    ``counts``: the oracle's (received, published, rejected) before the probe.
    Nothing else is in flight, so a status that counts the probe says
    whether it was served (then its command follows) or rejected.
    """
    received, published, rejected = counts
    end = time.monotonic() + timeout
    index = mark
    served = False
    with peer.lock:
        while True:
            msg = peer.commands.get(stamp)
            if msg is not None:
                return command_vector(msg)
            while not served and index < len(peer.statuses):
                kv = harness.key_values(peer.statuses[index])
                index += 1
                got = int(kv.get('setpoints_received', '0'))
                if got < received + 1:
                    continue
                now = (got, int(kv['commands_published']), int(kv['setpoints_rejected']))
                if now == (received + 1, published, rejected + 1):
                    return None
                if now != (received + 1, published + 1, rejected):
                    return (f'node counters (received, published, rejected) {now}, the '
                            f'oracle expects {(received + 1, published, rejected + 1)} or '
                            f'{(received + 1, published + 1, rejected)}')
                served = True                        # counted as served: wait for it
            left = end - time.monotonic()
            if left <= 0:
                return f'no verdict within {timeout:g} s (served: {served})'
            peer.lock.wait(left)


def transition(gen, peer, label, msgs, plan, failures):
    """Send an update of a held input, then probe until the node is known to use it."""
    gen.updates[label] += 1
    publish(peer, [(plan.topic, msg) for msg in msgs])
    for attempt in range(PROBE_LIMIT):
        if attempt and attempt % RESEND_AFTER == 0:   # lost (a reader not matched yet)?
            publish(peer, [(plan.topic, msgs[-1])])     # the same again: nothing new
        wd = gen.oracle.watchdog
        counts = (wd.setpoints_received, wd.commands_published, wd.setpoints_rejected)
        mark = peer.status_mark()
        publish(peer, plan.msgs)
        verdict = observe(peer, plan.stamp, counts, mark)
        if isinstance(verdict, str):
            failures.append(f'probe {plan.stamp} after {label}: {verdict}')
            return
        plan = gen.settle(plan, verdict)
        if plan is None:
            return
        if isinstance(plan, str):
            failures.append(plan)
            return
    failures.append(f'{label}: not in force after {PROBE_LIMIT} probes')


def finalize(gen, peer, failures):
    """End on a served barrier (held inputs restored if need be): every command is logged."""
    for _ in range(3):
        if failures or gen.judged[-1][1] is not None:
            return
        for topic in gen.held_topics():
            update = gen.update(topic, restore=True)
            if update is not None:
                transition(gen, peer, *update, failures)
        mark = peer.status_mark()
        barrier = gen.barrier()
        publish(peer, barrier[1])
        if not await_judged(gen, peer, mark):
            failures.append(f'final barrier setpoint {barrier[2]} not judged within 10 s')
        gen.barrier_stamp = barrier[2]
    if not failures and gen.judged[-1][1] is None:
        time.sleep(1.0)                              # could not restore: let commands land


def run(count, seed, peer, node, rate=5000.0, burst=(50, 400), log=None, wrench=False,
        sync_policy='exact'):
    """
    Send ``count`` complete-or-not items through ``peer``; return the report dict.

    Items go in chunks published back to back (bursts of ``burst`` items now
    and then), paced to ``rate`` items/s on average; each chunk ends with a
    good barrier set whose command (or, rejected, whose count) is awaited.
    ``wrench``: update the held wrench between chunks; ``sync_policy`` is
    the node's (``latest``: poses only, twist and accel updated between chunks).
    """
    rng = np.random.default_rng(seed + 1)
    gen = Generator(seed, Oracle(latest=sync_policy == 'latest'), good_rows(), wrench=wrench)
    failures = []
    items = 0
    start = time.monotonic()
    next_report = start + 5.0
    gen.barrier_stamp = None
    first = gen.barrier()
    for _ in range(FIRST_ATTEMPTS):     # the same messages again if lost at discovery
        publish(peer, first[1])
        if peer.wait_command(first[2], FIRST_WAIT) is not None:
            break
    else:
        failures.append(f'the first good setpoint {first[2]} was not served')
        return report(gen, peer, node, failures, time.monotonic() - start, items)
    gen.barrier_stamp = first[2]
    while items < count and not failures:
        size = int(rng.integers(*burst)) if rng.random() < 0.1 else int(rng.integers(5, 40))
        size = min(size, count - items)
        for topic in gen.due_updates():              # the node is idle: the barrier is in
            update = gen.update(topic)
            if update is not None:
                transition(gen, peer, *update, failures)
        if failures:
            break
        chunk = [gen.item() for _ in range(size)]
        chunk.append(gen.barrier())
        t0 = time.monotonic()
        mark = peer.status_mark()
        for _, msgs, _ in chunk:
            publish(peer, msgs)
        items += size
        barrier = chunk[-1][2]
        if not await_judged(gen, peer, mark):
            failures.append(f'barrier setpoint {barrier} not judged within 10 s '
                            f'(node alive: {node.alive()})')
            break
        gen.barrier_stamp = barrier
        pause = len(chunk) / rate - (time.monotonic() - t0)
        if pause > 0:
            time.sleep(pause)
        if log is not None and time.monotonic() > next_report:
            next_report += 5.0
            log(f'  {items} items, {len(peer.command_log)} commands, '
                f'{time.monotonic() - start:.0f} s')
    finalize(gen, peer, failures)
    return report(gen, peer, node, failures, time.monotonic() - start, items)


def report(gen, peer, node, failures, elapsed, items):
    """Check everything the node did against the oracle; counts and failures."""
    judged = len(gen.judged)
    expected = [(s, e) for s, e in gen.judged if e is not None]
    served = len(expected)
    status = final_status(peer, judged)
    with peer.lock:
        log = list(peer.command_log)
    stamps = [m.header.stamp.sec * NS_PER_S + m.header.stamp.nanosec for m in log]
    non_finite = sum(1 for m in log if not np.isfinite(command_vector(m)).all())
    if non_finite:
        failures.append(f'{non_finite} command(s) with NaN or infinity')
    want, got = collections.Counter(s for s, _ in expected), collections.Counter(stamps)
    surplus = sum(got[s] - want[s] for s in got if want[s] and got[s] > want[s])
    if surplus:
        failures.append(f'{surplus} duplicate command(s)')
    unexpected = sorted(s for s in got if not want[s])
    if unexpected:
        failures.append(f'{len(unexpected)} command(s) for sets the node must not serve, '
                        f'e.g. stamps {unexpected[:5]}')
    missing = want - got
    if missing:
        missing_good = set(missing) & set(gen.good)
        failures.append(f'{sum(missing.values())} served set(s) missing '
                        f'({len(missing_good)} good), e.g. {sorted(missing)[:5]}')
    in_order = stamps == [s for s, _ in expected]
    if not (surplus or unexpected or missing or in_order):
        failures.append('commands not in the order the oracle judged the sets')
    worst = 0.0
    pairs = zip(log, (e for _, e in expected)) if in_order else (
        (m, gen.expected.get(s)) for s, m in zip(stamps, log))
    for msg, exp in pairs:
        if exp is not None:
            worst = max(worst, float(np.abs(command_vector(msg) - exp).max()))
    if worst > TOLERANCE:
        failures.append(f'commands differ from the core by up to {worst:.3g} '
                        f'(> {TOLERANCE:g})')
    counters = {}
    if status is None:
        failures.append('no watchdog status received')
    else:
        kv = harness.key_values(status)
        counters = {k: int(kv[k]) for k in ('setpoints_received', 'commands_published',
                                            'setpoints_rejected', 'setpoints_dropped')}
        counters['partial_sets'] = int(kv.get('partial_sets', -1))
        want = {'setpoints_received': judged, 'commands_published': len(log),
                'setpoints_rejected': judged - served}
        if gen.latest:                               # no synchronisation, nothing dropped
            want.update(setpoints_dropped=0, partial_sets=0)
        for key, value in want.items():
            if counters[key] != value:
                failures.append(f'diagnostics {key} = {counters[key]}, the fuzzer counts '
                                f'{value}')
    if not node.alive():
        failures.append(f'the node died (exit {node.proc.poll()})')
    output = node.output()
    if 'Traceback' in output:
        failures.append('a traceback in the node output')
    return {'items': items, 'sets_sent': gen.sent_sets, 'judged': judged,
            'served_expected': served, 'good': len(gen.good),
            'rejected_expected': judged - served, 'commands_seen': len(log),
            'max_error': worst, 'kinds': dict(gen.kinds), 'counters': counters,
            'sync_policy': 'latest' if gen.latest else 'exact', 'wrench': gen.wrench,
            'updates': dict(sorted(gen.updates.items())), 'probes': gen.probes,
            'late': gen.late, 'served_with_wrench': gen.served_with_wrench,
            'served_with_zeroed': gen.served_with_zeroed,
            'node_log_bytes': len(output), 'elapsed': elapsed, 'failures': failures}


def format_report(res, seed):
    """Human-readable counts of a run."""
    kinds = ', '.join(f'{k} {v}' for k, v in res['kinds'].items())
    mode = f'sync {res.get("sync_policy", "exact")}' + (', wrench' if res.get('wrench') else '')
    lines = [
        f'seed {seed} ({mode}): {res["items"]} fuzz items ({kinds}) + barriers in '
        f'{res["elapsed"]:.1f} s',
        f'  complete sets judged {res["judged"]} (good {res["good"]}): served '
        f'{res["served_expected"]}, rejected {res["rejected_expected"]}; commands seen '
        f'{res["commands_seen"]}; max |command - core| {res["max_error"]:.3g}']
    if res.get('updates'):
        updates = ', '.join(f'{k} {v}' for k, v in res['updates'].items())
        lines.append(f'  held-input updates {sum(res["updates"].values())} ({updates}); '
                     f'probes {res["probes"]} (judged before their update: {res["late"]})')
        lines.append(f'  served with a non-zero wrench {res["served_with_wrench"]}, with '
                     f'twist/accel counted as zero {res["served_with_zeroed"]}')
    lines += [
        f'  node diagnostics: {res["counters"]}',
        f'  node log {res["node_log_bytes"]} bytes',
        '  ' + ('PASS' if not res['failures'] else 'FAIL: ' + '; '.join(res['failures']))]
    return '\n'.join(lines)


def main():
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--count', type=int, default=100_000, help='fuzz items (>= 100000)')
    parser.add_argument('--seed', type=int, default=None, help='replay a seed')
    parser.add_argument('--rate', type=float, default=5000.0, help='mean items per second')
    parser.add_argument('--domain', type=int, default=31)
    parser.add_argument('--workdir', default='/tmp')
    parser.add_argument('--wrench', action='store_true',
                        help='update the held external wrench (good and hostile) too')
    parser.add_argument('--sync-policy', choices=('exact', 'latest'), default='exact',
                        help="the node's sync_policy (latest: poses, held twist and accel)")
    args = parser.parse_args()
    seed = args.seed if args.seed is not None else int.from_bytes(os.urandom(4), 'little')
    print(f'fuzz seed {seed} (replay: --seed {seed})', flush=True)
    prefix = harness.install_prefix()
    ns = f'/fuzz_{os.getpid()}'
    node = start_node(prefix, args.domain, ns, args.workdir, sync_policy=args.sync_policy)
    peer = None
    try:
        peer = harness.Peer(args.domain, ns, depth=DEPTH)
        if not peer.wait_matched(wrench=args.wrench):
            print('node not matched:\n' + node.output())
            return 1
        res = run(args.count, seed, peer, node, rate=args.rate,
                  log=lambda s: print(s, flush=True), wrench=args.wrench,
                  sync_policy=args.sync_policy)
    finally:
        if peer is not None:
            peer.close()
        code = node.stop()
    print(format_report(res, seed))
    print(f'  node exit {code}')
    return 0 if not res['failures'] and code == 0 else 1


if __name__ == '__main__':
    sys.exit(main())
