"""
The node's serving decision for one setpoint, without ROS (doc/interface.md, Watchdog).

``Server.serve(pose, twist, accel, now, notes)`` judges one setpoint set,
given as the parts the readers make of its messages, ``(stamp_ns, (sec,
nanosec), frame_id, values)``, and returns an ``Outcome``: what to
publish, if anything, and whether the status changed. The server writes
the values into its own ``state`` (the held wrench's columns stay as the
last ``hold_wrench`` left them; ``last_pose()`` is the last pose judged).
With ``max_latency`` (``lateness``, a ``latency.LatenessBound`` on the
``clock`` given), a set older than the clock's now minus ``max_latency``
when it comes, or again once it is solved (just before its command would
be published), is not served: an Outcome with ``late`` true, its reason,
nothing to publish, counted (``setpoints_late``) and WARN if the level was
OK (``Watchdog.late``). Otherwise, in this order, the first failing step
rejects (ERROR, no torque):

1. frames: pose, twist, accel (None: not given, counted as zero), then
   the held wrench's (``hold_wrench``), each must be ``base_frame``;
2. ``Watchdog.screen``: non-finite values, x/y off zero, the quaternion's
   norm (small errors are fixed in place);
3. ``RobotModel.solve``; its ValueError (e.g. singular) rejects with the
   pose's singularity measures, which may latch the singularity ERROR;
4. ``Watchdog.judge``: singularity (latched, hysteresis), joint limits,
   effort limit, non-finite results: ERROR, else WARN or OK.

The lateness is checked again between 3 and 4.

On ERROR, ``on_error: hold`` publishes nothing and ``zero_effort`` the
last served positions with zero velocity and effort (nothing before the
first served setpoint). The node and the fuzzer's oracle both judge with
this one function.

``status_values`` builds the rest of the node's status (after the
watchdog's keys): its counters and its wiring, from plain numbers the node
reads off its entities.
"""

import math

from .latency import LatenessBound
from .trajectory_judge import judge_trajectory
from .watchdog import ERROR
from ..core.solution import SLICE
from ..core.state import Column, PlatformState

_Q, _QD, _TAU = SLICE['q'], SLICE['qd'], SLICE['tau']
_DET, _ICOND = SLICE['det_jacobian'].start, SLICE['inverse_condition'].start
_POSE, _TWIST, _ACCEL, _WRENCH = Column.POSE, Column.TWIST, Column.ACCEL, Column.WRENCH
_SETPOINT = slice(_POSE.start, _ACCEL.stop)
if not (_POSE.stop == _TWIST.start and _TWIST.stop == _ACCEL.start):
    raise ImportError('write_setpoint needs pose, twist and accel in adjacent columns')


def write_setpoint(data, pose, twist=None, accel=None):
    """
    Write the values of a setpoint's parts into the state row ``data`` (31,).

    The parts as ``Server.serve`` takes them; twist / accel None: zero. The
    other columns (the jerks, the held wrench) are left as they are.
    """
    if twist is None or accel is None:
        data[_POSE] = pose[3]
        data[_TWIST] = 0.0 if twist is None else twist[3]
        data[_ACCEL] = 0.0 if accel is None else accel[3]
    else:
        data[_SETPOINT] = pose[3] + twist[3] + accel[3]


class Outcome:
    """
    The verdict on one setpoint.

    ``command``: publish a command, namely ``position``, ``velocity``,
    ``effort`` (lists of 4 floats, or floats to broadcast); ``served``: that
    command is the setpoint's own (``solution`` holds it), not on_error's
    zero effort. ``rejected``: ERROR, ``reason`` says why. ``late``: not
    served for being older than ``max_latency`` (not judged; ``reason``
    says how old). ``changed``: the watchdog's level changed (publish the
    status now).
    """

    __slots__ = ('command', 'served', 'position', 'velocity', 'effort', 'solution',
                 'rejected', 'reason', 'changed', 'late')

    def __init__(self, served, position, velocity, effort, solution, rejected, reason,
                 changed, late=False):
        self.command = position is not None
        self.served = served
        self.position = position
        self.velocity = velocity
        self.effort = effort
        self.solution = solution
        self.rejected = rejected
        self.reason = reason
        self.changed = changed
        self.late = late

    def __repr__(self):
        what = ('served' if self.served else 'zero effort' if self.command else
                'late' if self.late else 'nothing')
        return f'Outcome({what}, rejected={self.rejected}, reason={self.reason!r})'


class Server:
    """
    Serves setpoints with ``model`` and ``watchdog``; holds what outlives a setpoint.

    ``clock``: a function returning the time now [ns] on the clock the stamps
    are compared with (the node's), asked only with ``max_latency`` > 0.
    Held: ``state`` (a PlatformState: the last setpoint judged and the held
    wrench), the wrench's frame, the last served positions (for zero_effort),
    ``lateness`` (its counts) and, in the watchdog, the counters and the
    singularity latch.
    """

    def __init__(self, model, watchdog, base_frame='base', on_error='hold',
                 effort_mode='motor_torque', parts=False, max_latency=0.0, clock=None,
                 feed=None):
        self.watchdog = watchdog
        self.state = PlatformState.zeros()
        self.lateness = LatenessBound()
        self.clock = clock
        self.wrench_frame = None
        self.last_q = None
        self.configure(model, base_frame, on_error, effort_mode, parts, max_latency, feed)

    def configure(self, model, base_frame, on_error, effort_mode, parts, max_latency=0.0,
                  feed=None):
        """
        Take (new) settings: the node's parameters of those names; ``parts``: the split.

        ``feed``: a ``payload_feed.PayloadFeed`` that solves each setpoint with
        the payload fed forward at its stamp (None: ``model`` alone).
        """
        if max_latency and self.clock is None:
            raise ValueError('max_latency needs a clock to compare the stamps with')
        self.model = model
        self.feed = feed
        self.base_frame = base_frame
        self.zero_effort = on_error == 'zero_effort'
        self.joint_force = effort_mode == 'joint_force'
        #: What an effort in the breakdown is multiplied by: G [rad/m] for joint forces.
        self.effort_scale = model.transmission if self.joint_force else 1.0
        self.parts = bool(parts)
        self.lateness.configure(max_latency)

    def effort_of(self, sol):
        """Return the effort ``effort_mode`` says to publish of ``sol``: forces [N] or torques."""
        return sol.force if self.joint_force else sol.tau

    def hold_wrench(self, frame, values=(0.0,) * 6):
        """
        Hold a wrench from now on: ``values`` (force x y z [N], torque x y z [N m]), ``frame``.

        Its frame is checked with every setpoint; ``frame`` None: no wrench.
        """
        self.state.data[_WRENCH] = values
        self.wrench_frame = frame

    def last_pose(self):
        """Return (position, orientation) of the last setpoint judged (lists of 3 and 4)."""
        data = self.state.data
        return data[Column.POSITION].tolist(), data[Column.ORIENTATION].tolist()

    def frame_problem(self, pose_frame, twist_frame=None, accel_frame=None, what='pose'):
        """
        None if every given frame (and the held wrench's) is base_frame, else the reason.

        ``what`` names the message of ``pose_frame`` in the reason (e.g. 'trajectory').
        """
        base = self.base_frame
        if pose_frame != base:
            return f"{what} frame '{pose_frame}' is not base_frame '{base}'"
        if twist_frame is not None and twist_frame != base:
            return f"twist frame '{twist_frame}' is not base_frame '{base}'"
        if accel_frame is not None and accel_frame != base:
            return f"accel frame '{accel_frame}' is not base_frame '{base}'"
        if self.wrench_frame is not None and self.wrench_frame != base:
            return f"wrench frame '{self.wrench_frame}' is not base_frame '{base}'"
        return None

    def serve(self, pose, twist=None, accel=None, now=None, notes=()):
        """
        Judge one setpoint set; return its Outcome.

        ``pose``, ``twist``, ``accel``: ``(stamp_ns, (sec, nanosec), frame_id,
        values)``, values in the order of ``Column.POSE`` (7), ``TWIST``,
        ``ACCEL`` (6); twist / accel None: not given (zero, no frame to
        check). ``now``: a monotonic time [s] for the stale check;
        ``notes``: WARN reasons from outside (e.g. a twist counted as zero).
        """
        stamp_ns, _, pose_frame, values = pose
        lateness = self.lateness
        if lateness.max_ns:             # max_latency: a set already too old is not served
            late = self._late(stamp_ns)
            if late is not None:
                return late
            notes += lateness.take_notes()
        data = self.state.data
        write_setpoint(data, pose, twist, accel)
        watchdog = self.watchdog
        problem = self.frame_problem(pose_frame, None if twist is None else twist[2],
                                     None if accel is None else accel[2])
        if problem is None:
            problem = watchdog.screen(data)
        if problem is not None:
            return self._rejected(watchdog.reject(problem, now), problem)
        try:
            sol = self.model.solve(self.state, parts=self.parts) if self.feed is None else \
                self.feed.solve(self.state, stamp_ns, self.parts)
        except ValueError as exc:
            det, icond = self._singularity()
            return self._rejected(watchdog.reject(str(exc), now, det, icond), str(exc))
        if lateness.max_ns:             # again once solved: a stall in the solve is not served
            late = self._late(stamp_ns)
            if late is not None:
                return late
        flat = sol.flat.tolist()                # plain floats: cheaper than views of 4
        q, qd, tau = flat[_Q], flat[_QD], flat[_TAU]
        changed = watchdog.judge(q, qd, tau, flat[_DET], flat[_ICOND], now, notes)
        if watchdog.level == ERROR:
            return self._rejected(changed, watchdog.reason)
        watchdog.published()
        self.last_q = q
        return Outcome(True, q, qd, sol.force.tolist() if self.joint_force else tau, sol,
                       False, watchdog.reason, changed)

    def trajectory(self, traj, max_points):
        """
        Judge a whole platform trajectory, as read by ``trajectory_rows``; counted.

        Its frame is checked and the held wrench acts on every point, as for a
        setpoint; then ``trajectory_judge``. Returns (solution, None) to publish
        on trajectory/actuators, or (None, reason).
        """
        error = self.frame_problem(traj.frame_id, what='trajectory')
        if error is not None:
            return self.trajectory_rejected(error)
        traj.rows[:, Column.WRENCH] = self.state.data[Column.WRENCH]    # the latest holds
        model = self.model if self.feed is None else self.feed.model
        verdict = judge_trajectory(model, traj.rows, traj.times_ns, self.watchdog.config,
                                   max_points)
        if verdict.error is not None:
            return self.trajectory_rejected(verdict.error)
        self.watchdog.trajectory(warning=verdict.warning)
        return verdict.solution, None

    def trajectory_rejected(self, reason):
        """Count a trajectory rejected for ``reason`` (e.g. unreadable); None, reason."""
        self.watchdog.trajectory(error=reason)
        return None, reason

    def reject(self, reason, now=None):
        """Reject a setpoint that could not even be read (``reason``); its Outcome."""
        return self._rejected(self.watchdog.reject(reason, now), reason)

    def _late(self, stamp_ns):
        """None if the set stamped ``stamp_ns`` may still be served now, else its Outcome."""
        reason = self.lateness.check(stamp_ns, self.clock())
        if reason is None:
            return None
        return Outcome(False, None, None, None, None, False, reason, self.watchdog.late(reason),
                       True)

    def _singularity(self):
        """(det J, inverse condition) of the current pose, NaN if it cannot be judged."""
        try:
            return self.model.singularity(self.state.position, self.state.orientation)
        except ValueError:
            return math.nan, math.nan

    def _rejected(self, changed, reason):
        if self.zero_effort and self.last_q is not None:
            return Outcome(False, self.last_q, 0.0, 0.0, None, True, reason, changed)
        return Outcome(False, None, None, None, None, True, reason, changed)


def loss_attribution(lean, publishers, gaps):
    """
    Say whether ``setpoints_lost`` can be trusted (one publisher per topic) or why not.

    ``lean``: the node runs the lean loop (the only one that gives sequence
    numbers); ``publishers``: (topic name, publisher count) of the topics
    whose ``gaps`` (``losses.SequenceGaps``, in the same order) are counted.
    """
    if not lean:
        return 'not counted (sequence numbers need the lean loop)'
    several = [f'{count} on setpoint/{name}' for name, count in publishers if count > 1]
    if several:
        return 'cannot attribute gaps: publishers ' + ', '.join(several)
    skipped = sum(g.unattributed for g in gaps)
    if skipped:
        return f'{skipped} gap(s) not counted (several publishers were matched)'
    return 'sequence gaps, one publisher per topic'


def status_values(watchdog, *, late, partial_sets, joint_states_received, gaps, dds_lost, lean,
                  publishers, subscribers, lifecycle_state, inactive, node, reason=None):
    """
    Return dynamics_node's status as (key, value string) pairs, the watchdog's keys first.

    ``reason``: the one the status shows (the worst level's since the last
    status, ``status_rate.StatusGate``; None: the watchdog's now). The node
    reads the numbers off its entities: ``late`` (``setpoints_late``),
    ``partial_sets``, ``joint_states_received``, ``dds_lost`` (DDS's
    message_lost events), ``inactive`` (setpoints while not active): counts;
    ``gaps``: the ``SequenceGaps`` of the first topics of ``publishers``
    ((topic name, publisher count) of every input, a wiring check);
    ``subscribers``: (status key, subscription count) of each output;
    ``lifecycle_state``, ``node`` (the full name): text.
    """
    values = watchdog.key_values(reason)
    values += [('setpoints_late', str(late)), ('partial_sets', str(partial_sets)),
               ('joint_states_received', str(joint_states_received)),
               ('messages_lost', str(sum(g.lost for g in gaps))),
               ('loss_attribution', loss_attribution(lean, publishers[:len(gaps)], gaps)),
               ('dds_messages_lost', str(dds_lost))]
    values += [(f'{name}_publishers', str(count)) for name, count in publishers]
    values += [(key, str(count)) for key, count in subscribers]
    values += [('lifecycle_state', lifecycle_state), ('setpoints_inactive', str(inactive)),
               ('node', node)]
    return values


__all__ = ['loss_attribution', 'Outcome', 'Server', 'status_values', 'write_setpoint']
