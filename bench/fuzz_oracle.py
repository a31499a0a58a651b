"""
The fuzzer's oracle: what dynamics_node must do with each setpoint (bench/fuzz_node.py).

``Oracle`` judges with the node's own ``serving.Server`` (frames,
screening, the core, singularity, judgement) and its ``LatestSync``, on a
model, watchdog and server of its own, so what the node must publish is
decided by the same function and only the transport, the synchronisation
and the held inputs are the fuzzer's to model. The messages are read with
rclpy's deserialized messages (``setpoint_into``, ``wrench_into``), not the
node's CDR readers, so the fuzzer checks those too: a held wrench is held
as it arrives and its frame is checked with every later setpoint;
in ``latest`` each pose is judged with the held twist and accel (missing
or older than ``max_setpoint_age``: zero, with a note). ``fork()`` judges
under a candidate input without committing.
"""

import copy

import msg_adapters as adapt
from msg_adapters import stamp_ns
from msg_adapters import trajectory as adapt_traj
import numpy as np
from upspru_dynamics import RobotModel
from upspru_dynamics.core.state import Column, WIDTH
from upspru_dynamics.core.units import NS_PER_S
from upspru_dynamics.logic.dynamics_node_parameters import DEFAULTS
from upspru_dynamics.logic.serving import Server
from upspru_dynamics.logic.sync import LatestSync
from upspru_dynamics.logic.watchdog import Watchdog, WatchdogConfig

BASE = DEFAULTS['base_frame']
#: The node's max_setpoint_age, in ns as the node computes it.
MAX_AGE_NS = int(DEFAULTS['max_setpoint_age'] * NS_PER_S)
MAX_POINTS = DEFAULTS['max_trajectory_points']
#: Topic index of a Peer's pubs (and of a held input in Oracle.held).
POSE, TWIST, ACCEL, WRENCH = 0, 1, 2, 3
TOPIC_NAMES = ('pose', 'twist', 'accel', 'wrench')
#: Largest |command - core| accepted; smallest difference that tells two outcomes apart.
TOLERANCE = 1e-9
DISTINCT = 1e-7
_WRENCH = slice(Column.EXTERNAL_FORCE.start, Column.EXTERNAL_MOMENT.stop)


def _part(msg, values):
    """Return the part ``Server.serve`` takes of a deserialized message and its ``values``."""
    stamp = msg.header.stamp
    return stamp_ns(stamp), (stamp.sec, stamp.nanosec), msg.header.frame_id, tuple(values)


def distinct(a, b):
    """Tell whether two outcomes ((12,) served or None rejected) are told apart by the node."""
    if (a is None) != (b is None):
        return True
    return a is not None and float(np.abs(a - b).max()) > DISTINCT


def command_vector(msg):
    """(q, qd, effort) of a JointState as one (12,) array."""
    return np.concatenate([msg.position, msg.velocity, msg.effort]).astype(float)


class Oracle:
    """
    Judges setpoints as dynamics_node does (default parameters); keeps the latch.

    ``latest``: the node runs ``sync_policy: latest``; ``held`` are the inputs
    that hold until replaced, by topic index: the wrench (both policies) and,
    in latest, the twist and accel (None: none received yet).
    """

    def __init__(self, model=None, latest=False, max_age_ns=MAX_AGE_NS):
        self.model = model or RobotModel.default()
        self.row = np.zeros(WIDTH)          # where the rclpy messages are read into
        self.watchdog = Watchdog(WatchdogConfig(joint_limits=self.model.joint_limits))
        self.server = Server(self.model, self.watchdog, base_frame=BASE)
        self.latest = bool(latest)
        self.max_age = int(max_age_ns)
        self.sync = LatestSync(self.max_age)
        self.held = [None, None, None, None]
        self.notes = ()                     # of the last setpoint judged (latest: zeros)

    def fork(self):
        """Make an independent copy (to judge under a candidate input without committing)."""
        other = copy.copy(self)
        other.row = self.row.copy()
        other.watchdog = copy.deepcopy(self.watchdog)
        other.server = copy.copy(self.server)
        other.server.watchdog, other.server.state = other.watchdog, self.server.state.copy()
        other.sync = copy.copy(self.sync)
        other.sync.held = list(self.sync.held)
        other.held = list(self.held)
        return other

    def signature(self):
        """Return what later outcomes depend on: the counters and the latch."""
        wd = self.watchdog
        return (wd.setpoints_received, wd.commands_published, wd.setpoints_rejected,
                wd.singular_latched)

    def hold(self, topic, msg):
        """
        Take a held input as the node does when it arrives (``msg`` None: none yet).

        The wrench is held by the server at once and its frame is checked
        with every later setpoint; a latest twist / accel is held by the
        sync, judged with each pose.
        """
        self.held[topic] = msg
        if topic == WRENCH:
            if msg is None:
                self.server.hold_wrench(None)
            else:
                adapt.wrench_into(msg, self.row)
                self.server.hold_wrench(msg.header.frame_id, self.row[_WRENCH].tolist())
        elif msg is None:
            self.sync.held[topic] = None
        else:
            self.sync.add(topic, stamp_ns(msg.header.stamp), msg)

    def judge(self, pose, twist, accel, notes=()):
        """
        (q, qd, effort) as one (12,) array if the node must serve the setpoint, else None.

        ``twist`` / ``accel`` None count as zero (latest), as the node's.
        """
        self.notes = notes
        row = self.row
        adapt.setpoint_into(pose, twist, accel, row)
        out = self.server.serve(
            _part(pose, row[Column.POSE].tolist()),
            None if twist is None else _part(twist, row[Column.TWIST].tolist()),
            None if accel is None else _part(accel, row[Column.ACCEL].tolist()), notes=notes)
        if not out.served:
            return None
        return np.concatenate([out.position, out.velocity, out.effort]).astype(float)

    def judge_pose(self, pose):
        """Latest: judge ``pose`` with the held twist and accel (missing or too old: zero)."""
        entry = self.sync.add(POSE, stamp_ns(pose.header.stamp), pose)
        return self.judge(entry[0], entry[1], entry[2], self.sync.notes)

    def judge_messages(self, msgs):
        """Judge what a probe or item sends: a complete set (exact) or a pose (latest)."""
        if self.latest:
            return self.judge_pose(msgs[0])
        return self.judge(*msgs)

    def judge_point(self, raw):
        """
        Judge a serialized setpoint/point as the node's ``_on_point``: (stamp [ns], outcome).

        Not a point (``PointError``): rejected at the time read so far; else
        served as a pose / twist / accel set is (no notes).
        """
        try:
            pose, twist, accel = adapt_traj.point_setpoint(raw)
        except adapt_traj.PointError as exc:
            self.notes = ()
            self.server.reject(str(exc))
            return stamp_ns(exc.stamp), None
        return stamp_ns(pose.header.stamp), self.judge(pose, twist, accel)

    def judge_trajectory(self, raw):
        """
        Judge a serialized trajectory/platform as the node's ``_on_trajectory``.

        Returns None (rejected: nothing published) or what trajectory/actuators
        must carry: ``(stamp (sec, nanosec), q, qd, qdd, effort, time_from_start)``.
        """
        try:
            traj = adapt_traj.trajectory_rows(raw)
        except ValueError as exc:
            sol, error = self.server.trajectory_rejected(f'trajectory/platform: {exc}')
        else:
            sol, error = self.server.trajectory(traj, MAX_POINTS)
        if error is not None:
            return None
        return (tuple(traj.stamp), sol.q, sol.qd, sol.qdd, self.server.effort_of(sol),
                traj.time_from_start)
