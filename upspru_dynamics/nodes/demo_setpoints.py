"""
demo_setpoints: a motion on the three setpoint topics (or ``setpoint/point``), forth and back.

Publishes ``setpoint/pose``, ``setpoint/twist`` and ``setpoint/accel`` (one
stamp per set), or with ``setpoint_topics: point`` the same values as one
message on ``setpoint/point`` (one DDS delivery instead of three: the
closed loop's configuration): the reference example (doc/model.md §8) sampled at
``rate`` [Hz], or ``motion_file`` (a setpoint CSV, or a bag read by
``upspru_dynamics.analysis.bags``) at its own times, paced by
sleeping, forth and back (on the way back velocities change sign,
accelerations do not).

Defaults close the loop: a setpoint's stamp is the time its values are
for. ``stamps: schedule`` (default) stamps the k-th setpoint with its
schedule time on the node's clock (the clock's now when publishing
starts, plus the motion's time): a jitter-free time axis that plant_node's
time follows; after a stall the stamps stay on that axis and fall behind
the clock. ``clock``: the node clock's now at publication. Nothing is
published before every setpoint topic has a subscriber (a message sent
before would be lost); then the first row, at rest, is repeated until
the first of ``loop_topics`` (default ``joint_states``, the plant or the
robot at the end of the loop, then ``actuator/command``) has a publisher,
and ``start_hold`` s more (default 2.0): started in any order, the loop
starts at rest. The loop topics answer the setpoints (messages with their
stamps): at most ``flow_window`` setpoints go ahead of the answers
(``logic.flow.FlowWindow``), so a loop slower than real time (a loaded
machine) slows the demo down instead of overflowing the controller's
queues (``qos.depth`` 10); the stamps stay on the schedule. No answer for
``flow_timeout`` s (nothing listens, or nothing is served): the demo goes
on at the schedule's pace until answers come back. Before the first answer
ever, another ``flow_window`` goes out every ``logic.flow.START_TIMEOUT``
(0.1 s): the answers of a start before the loop was matched are lost.
``loop_topics: ['']`` or ``flow_window: 0``: no wait, no flow control.

A start whose answers' link DDS matches late (started by hand, with the
default ``flow_timeout`` 2 s) spends the silence sending one window every
0.1 s, so its stamps fall behind the clock by about as long as it lasts.
At the first answer, if the schedule is still at rest (no row of the
motion published yet; the rest hold, 2 s by default, covers a silence that
long) and more than ``logic.schedule.START_LAG`` (1 s) behind the clock,
it moves forward to the clock: the rows skipped are the rest pose repeated, so
nothing of the motion jumps or is lost, the rest hold left is kept, and the
stamps are on the clock from then on (else they would stay behind for the
whole run, and a controller with ``max_latency`` would refuse every
setpoint). The loop sees one jump of its clock, at rest (plant_node counts
a command gap, or a clock restart over its ``max_gap``), and the demo logs
it; the same when the flow opens with no answer yet. A smaller lag is not
moved but caught up, as a stall's (each period shortened by
``REST_CATCH_UP_SHARE``, half of it, at rest, until the stamps are back on
the clock; the lag is not WARNed meanwhile): the usual start, and the
closed loop's (``flow_timeout`` 0.2 s: ~0.19 s behind when the flow opens,
back on the clock ~0.4 s later; a demo stalled 0.33 s at its start, seen
1 start in 10, likewise). The plant may have had the first
windows already, its platform not yet settled under its load: a jump of
the stamps then is a torque it holds across it, and the platform falls
(up to 17 mm with 1.5 kg not yet fed forward); one start in four of the
closed loop did that when the flow's opening moved the schedule too. The
queues see at most a window at a time all along: nothing overflows. A
motion already started is never moved at the start.

A loop that answered and then stops (a controller with ``max_latency``
refuses stamps behind the clock and answers none; a stall; an inactive
node) is not waited for: after ``logic.flow.SILENT_TIMEOUT`` s of
silence (0.5 s, or ``flow_timeout`` if shorter; a shorter hiccup is waited
for, the motion whole) the window is given up on and the schedule goes to the clock
(``Schedule.catch_up``: rows of the motion skipped, counted in
``skipped``, ``jumps`` moves) before the next window; when the flow opens
(``flow_timeout``) after answers came, it goes to the clock too, and stays
there through a stall. Stamps that run more than ``logic.schedule.LAG_WARN`` behind the
clock (a loop answering, but slower than the schedule) are a WARN
(``LagWatch``).
"""

from pathlib import Path
import sys
import time

from geometry_msgs.msg import AccelStamped, PoseStamped, TwistStamped
import msg_adapters as adapt
from msg_adapters.cdr import SinglePointWriter
import numpy as np
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
from rclpy.node import Node
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState
from trajectory_msgs.msg import MultiDOFJointTrajectory
from upspru_dynamics.core.state import Column
from upspru_dynamics.core.units import NS_PER_S, S_PER_NS
from upspru_dynamics.logic import motion_file
from upspru_dynamics.logic.flow import FlowWindow
from upspru_dynamics.logic.param_table import Check, Interval, OneOf, Parameter, Table
from upspru_dynamics.logic.schedule import (CATCH_UP_SHARE, LagWatch, REST_CATCH_UP_SHARE,
                                            Schedule, STALL)
from upspru_dynamics.nodes import node_parameters as params
from upspru_dynamics.nodes.lean_spin import lean_group
from upspru_dynamics.nodes.process import run_node, running, shutting_down

NODE_NAME = 'demo_setpoints'
_POSE, _TWIST, _ACCEL = Column.POSE, Column.TWIST, Column.ACCEL
#: [s] the executor (parameter services) is polled this often from the publishing loop: a
#: poll rebuilds the wait set of every service (~0.3 ms), 100 times a second at 10 ms.
HOUSEKEEPING_PERIOD = 0.05
TABLE = Table((
    Parameter('rate', 1000.0, '[Hz] setpoint rate of the reference example and of the rest '
              'phase', Interval(1e-3, 1e5), read_only=True),
    Parameter('frame_id', 'base', 'frame_id of the headers (any, to try wrong ones)',
              Check(lambda v: True, 'any string'), read_only=True),
    Parameter('qos.depth', 1000, 'history depth', Interval(1, 10000), read_only=True),
    Parameter('stamps', 'schedule', "'schedule': each setpoint stamped with the time its "
              "values are for (the clock's now at the start + the motion's time); 'clock': "
              "the node clock's now at publication", OneOf('schedule', 'clock'),
              read_only=True),
    Parameter('setpoint_topics', 'pose_twist_accel', "'pose_twist_accel': each setpoint on "
              "setpoint/pose, setpoint/twist and setpoint/accel; 'point': as one "
              'MultiDOFJointTrajectory point on setpoint/point',
              OneOf('pose_twist_accel', 'point'), read_only=True),
    Parameter('start_hold', 2.0, '[s] repeat the first row (at rest) this long before the '
              'motion, once the setpoint topics have subscribers and the first of loop_topics '
              'a publisher',
              Interval(0.0, 3600.0), read_only=True),
    Parameter('loop_topics', ['joint_states', 'actuator/command'],
              'JointState topics answering the setpoints (their stamps), the end of the loop '
              'first: the motion starts once the first has a publisher; flow_window counts '
              "the answers of the first answering ('' entries ignored)",
              Check(lambda v: all(isinstance(t, str) for t in v), 'a list of topic names'),
              read_only=True),
    Parameter('flow_window', 8, 'most setpoints published ahead of the answers on '
              'loop_topics (0: no flow control, the schedule alone)', Interval(0, 1000),
              read_only=True),
    Parameter('flow_timeout', 2.0, "[s] no answer for this long: go on at the schedule's "
              'pace until answers come back', Interval(0.0, 60.0, low_open=True),
              read_only=True),
    Parameter('motion_file', '', "setpoint CSV (or bag) played at its own times; '' = the "
              'reference example', Check(lambda v: True, 'a readable setpoint CSV or bag'),
              read_only=True),
))


def back_and_forth(rate):
    """(M, 19) rows of the reference example's loop at ``rate``: pose, twist, accel per tick."""
    return motion_file.back_and_forth(*motion_file.reference_motion(rate))[1]


def _is_bag(path):
    path = Path(path)
    return path.is_dir() or path.suffix.lower() in ('.mcap', '.db3')


def load_motion(path, rate):
    """(t, rows) of ``path`` ('' = the reference example at ``rate``); ParameterError."""
    if not path:
        return motion_file.reference_motion(rate)
    try:
        if _is_bag(path):
            from upspru_dynamics.analysis import bags       # the bag reader, only for a bag
            t, states, *_ = bags.read_setpoint_bag(path)
            t = np.asarray(t, dtype=float)
            return t - t[0], states.data[:, :motion_file.WIDTH].copy()
        return motion_file.read_csv_motion(path)
    except ValueError as exc:
        raise params.invalid(TABLE['motion_file'], path, exc) from None


class DemoSetpoints(Node):
    """Publishes a motion forth and back; see the module docstring."""

    def __init__(self, **kwargs):
        super().__init__(NODE_NAME, **kwargs)
        values = params.declare(self, TABLE)
        rate, self._frame, depth = values['rate'], values['frame_id'], values['qos.depth']
        qos = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=depth,
                         reliability=ReliabilityPolicy.RELIABLE)
        self._schedule_stamps = values['stamps'] == 'schedule'
        self._period_ns = int(round(NS_PER_S / rate))
        self._hold_ns = int(round(values['start_hold'] * NS_PER_S))
        t, rows = load_motion(values['motion_file'], rate)
        times, rows = motion_file.back_and_forth(t, rows)
        self._rows = rows.tolist()
        self._offsets = [int(round(x * NS_PER_S)) for x in times.tolist()]
        self._cycle_ns = int(round(motion_file.cycle_duration(t) * NS_PER_S))
        self._loop_topics = [t for t in values['loop_topics'] if t]
        self._flow = None
        self._lag = LagWatch()
        self.jumps = self.skipped = 0       # catch-ups of the schedule, the rows they skipped
        self._answers = []
        if self._loop_topics and values['flow_window']:
            self._flow = FlowWindow(values['flow_window'], values['flow_timeout'],
                                    len(self._loop_topics))
            answer_qos = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=max(depth, 100),
                                    reliability=ReliabilityPolicy.RELIABLE)
            # taken in the publishing loop, never by the executor (a group it leaves alone);
            # raw: only the stamps are wanted (msg_adapters.JointStateStamps)
            self._answers = [self.create_subscription(JointState, topic, lambda msg: None,
                                                      answer_qos, callback_group=lean_group(),
                                                      raw=True)
                             for topic in self._loop_topics]
            self._answer_stamps = adapt.JointStateStamps()
            with self.context.handle:
                self._answer_wait = _rclpy.WaitSet(len(self._answers), 0, 0, 0, 0, 0,
                                                   self.context.handle)
        # published as bytes: the three messages of a row written by one struct.pack each
        self._point = values['setpoint_topics'] == 'point'
        if self._point:
            self._writer = SinglePointWriter(self._frame)
            self._pubs = [self.create_publisher(MultiDOFJointTrajectory, 'setpoint/point', qos)]
        else:
            self._writer = adapt.SetpointWriter(self._frame)
            self._pubs = [self.create_publisher(kind, f'setpoint/{name}', qos)
                          for kind, name in ((PoseStamped, 'pose'), (TwistStamped, 'twist'),
                                             (AccelStamped, 'accel'))]
        self.period = 1.0 / rate
        what = (values['motion_file'] or 'the reference example') + (
            f' at {rate:g} Hz' if not values['motion_file'] else ' at its own times')
        self.get_logger().info(
            f'publishing {what} on {self.resolve_topic_name(self._pubs[0].topic)}'
            f'{"" if self._point else " and siblings"} '
            f"(stamps {values['stamps']}); starting once they have subscribers"
            + (f' and {self.resolve_topic_name(self._loop_topics[0])} has a publisher'
               if self._loop_topics else ''))

    def run(self, executor):
        """
        Publish on an absolute schedule until shutdown; ``executor`` serves the rest.

        Waits (publishing nothing) until the setpoint topics are matched, then
        holds the first row at ``rate`` until the motion may start, then
        plays the rows at their times (``logic.schedule.Schedule``). A
        sleep-paced loop holds 1 kHz with far less CPU than an rclpy timer;
        the executor (parameter services) is polled every
        ``HOUSEKEEPING_PERIOD`` s (and the lag behind the clock watched).
        After a stall of more than ``STALL`` s the pacing restarts instead
        of bursting (the stamps stay on their axis), then shortens each
        period by ``CATCH_UP_SHARE`` (``REST_CATCH_UP_SHARE`` at rest) until
        the stamps are back on the clock
        (a stall does not leave them behind for good), but for the start's
        and a loop's that stopped answering: see the module docstring.
        """
        context = self.context
        while running(context) and not self._matched():
            executor.spin_once(timeout_sec=0.01)
        origin = self.get_clock().now().nanoseconds
        plan = Schedule(self._offsets, self._cycle_ns, self._period_ns, self._hold_ns, origin)
        base = time.monotonic()          # monotonic time of the schedule's origin
        behind = 0.0                     # [s] the pacing's restarts not caught up yet
        cut, rest_cut = CATCH_UP_SHARE * self.period, REST_CATCH_UP_SHARE * self.period
        next_poll = 0.0
        while running(context):
            if plan.start is None and (not self._loop_topics
                                       or self.count_publishers(self._loop_topics[0]) > 0):
                plan.loop_closed()
            try:
                if self._flow is not None and self._wait_for_answers(plan):
                    base, origin, behind = time.monotonic(), plan.stamp, 0.0   # moved: now
                sent = self.tick(self._rows[plan.row],
                                 plan.stamp if self._schedule_stamps else None)
                if self._flow is not None:
                    self._flow.sent(sent)
            except Exception:
                if not shutting_down(context):
                    raise
                break           # the context was shut down (externally) mid-publish
            plan.advance()
            now = time.monotonic()
            if now >= next_poll:
                executor.spin_once(timeout_sec=0.0)
                next_poll = now + HOUSEKEEPING_PERIOD
                self._watch_lag(plan, behind)
            delay = base + (plan.stamp - origin) * S_PER_NS - time.monotonic()
            if delay > 0:
                if behind > 0.0:                        # back to the clock, a little faster
                    step = min(behind, rest_cut if plan.at_rest else cut)
                    base, behind, delay = base - step, behind - step, delay - step
                time.sleep(max(delay, 0.0))
            elif delay < -STALL:
                if self._flow is not None and self._flow.open and self._catch_up(plan):
                    base, origin, behind = time.monotonic(), plan.stamp, 0.0   # to the clock
                else:
                    base, behind = base - delay, behind - delay     # a stall: restart pacing
        raise ExternalShutdownException()

    def take_answers(self):
        """Take every answer waiting on the loop topics into the flow window."""
        flow = self._flow
        for k, sub in enumerate(self._answers):
            while True:
                taken = sub.handle.take_message(sub.msg_type, True)
                if taken is None:
                    break
                try:
                    stamp = self._answer_stamps.read(taken[0])
                except ValueError:              # no JointState (bytes rclpy would refuse)
                    continue
                flow.answer(k, stamp, time.monotonic())

    def _wait_for_answers(self, plan):
        """
        Before publishing: wait until fewer than flow_window setpoints are unanswered.

        At the first answer, a ``plan`` at rest far behind the clock is moved to
        it (``Schedule.retime``); when the loop is silent or the flow opens, to
        the clock (``_catch_up``); returns the shift [ns] (0: none).
        """
        flow, wait = self._flow, self._answer_wait
        answered = flow.answered_ever
        self.take_answers()
        was_open = flow.open
        while not flow.may_publish(time.monotonic()) and running(self.context):
            wait.clear_entities()
            for sub in self._answers:
                wait.add_subscription(sub.handle)
            wait.wait(2_000_000)                        # 2 ms at most, then look again
            self.take_answers()
        opened = flow.open and not was_open
        if opened:
            text = (f'no answer on {", ".join(self._loop_topics)} for {flow.timeout:g} s: '
                    "publishing at the schedule's pace until answers come back")
            if flow.answered_ever:
                self.get_logger().warn(text)
            else:                       # the loop is starting: its links are being matched
                self.get_logger().info(text + ' (none yet: the loop is still starting)')
        if flow.answered_ever and (opened or (flow.silent(time.monotonic()) and not flow.open)):
            return self._catch_up(plan)     # stamps behind the clock would all be refused
        first = flow.answered_ever and not answered
        if not (first or opened) or not self._schedule_stamps:
            return 0
        # the start (the first answer, or none yet for flow_timeout): the plant may have the
        # first windows already, and a jump of their stamps is a torque it holds across it
        # while its platform is not settled yet; a small lag is caught up by the pacing
        shift = plan.retime(self.get_clock().now().nanoseconds)
        if shift:
            self.get_logger().info(
                ('first answer' if first else 'no answer yet') +
                f' with the schedule {shift * S_PER_NS:.3f} s behind the clock, still at rest: '
                'the schedule moved to the clock (one jump of the stamps, at rest; the motion '
                'is whole)')
        return shift

    def _catch_up(self, plan):
        """
        Move the schedule to the clock (``Schedule.catch_up``), logged; return the shift.

        Only once the loop answered: at the start the plant may have the first
        windows, and a lag there is caught up by the pacing (or retimed), not jumped.
        """
        flow = self._flow
        if not self._schedule_stamps or not flow.answered_ever:
            return 0
        shift, skipped = plan.catch_up(self.get_clock().now().nanoseconds, self._period_ns)
        if not shift:
            return 0
        self.jumps += 1
        self.skipped += skipped
        text = (f'no answer on {", ".join(self._loop_topics)} for '
                f'{flow.silence(time.monotonic()):.3f} s: the schedule moved to the clock '
                f'({shift * S_PER_NS:.3f} s, {skipped} setpoint(s) of the motion skipped; in '
                f'all {self.jumps} move(s), {self.skipped} skipped, {flow.unanswered} '
                'unanswered)')
        self.get_logger().warn(text, throttle_duration_sec=1.0)   # refused, lost, or stalled
        return shift

    def _watch_lag(self, plan, behind):
        """
        Say so when the stamps run behind the clock (once the loop answered).

        Not while a lag at rest is being caught up (``behind`` [s] left): the
        start's, the rest pose only, is no loop that fails to keep real time.
        """
        if not self._schedule_stamps or (self._flow is not None
                                         and not self._flow.answered_ever) \
                or (behind > 0.0 and plan.at_rest):
            return
        said = self._lag.observe((self.get_clock().now().nanoseconds - plan.stamp) * S_PER_NS)
        if said is None:
            return
        severity, text = said       # one call per severity (rclpy keys a log by its call site)
        if severity == 'warn':
            self.get_logger().warn(text)
        else:
            self.get_logger().info(text)

    def _matched(self):
        return all(pub.get_subscription_count() > 0 for pub in self._pubs)

    def tick(self, row, stamp_ns=None):
        """Publish ``row`` (pose, twist, accel) as one set stamped ``stamp_ns`` (None: now); it."""
        if stamp_ns is None:
            stamp = self.get_clock().now().to_msg()
            stamp_ns = adapt.stamp_ns(stamp)
            stamp = (stamp.sec, stamp.nanosec)
        else:
            stamp = divmod(stamp_ns, NS_PER_S)
        if self._point:
            self._pubs[0].publish(self._writer.write(stamp, row[_POSE], row[_TWIST],
                                                     row[_ACCEL]))
            return stamp_ns
        pose, twist, accel = self._writer.write(stamp, row)
        pose_pub, twist_pub, accel_pub = self._pubs
        pose_pub.publish(pose)
        twist_pub.publish(twist)
        accel_pub.publish(accel)
        return stamp_ns


def main(args=None):
    """Run demo_setpoints until Ctrl-C, SIGTERM or external shutdown; 0, or 2 on bad parameters."""
    def spin(node):
        executor = SingleThreadedExecutor()
        executor.add_node(node)
        node.run(executor)
    return run_node(NODE_NAME, DemoSetpoints, spin, args, python_signals=True)


if __name__ == '__main__':
    sys.exit(main())
