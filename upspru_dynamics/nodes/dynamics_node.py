"""
dynamics_node: platform setpoints in, feedforward actuator commands out (doc/interface.md).

Subscribes ``setpoint/pose``, ``setpoint/twist``, ``setpoint/accel`` (and
``setpoint/wrench``), synchronised by ``sync_policy``; publishes
``actuator/command`` (JointState: q [m], q_dot [m/s], motor torque [N m] or
axial force [N]), optionally ``actuator/effort_breakdown``, and the
watchdog's status on ``/diagnostics``. The callbacks translate
(``msg_adapters``) and delegate: to the syncs and to ``serving.Server``,
which makes the whole serving decision (``max_latency`` included). Gaps in
the publication sequence numbers (``losses.SequenceGaps``) are setpoints
lost on the way. Setpoints are taken, and commands published, serialized
(``msg_adapters.cdr_setpoint``, ``cdr_joint_state.JointStateWriter``): the
values of rclpy's messages, bit for bit, without building them.

Integration topics: ``setpoint/point``, ``trajectory/platform`` ->
``trajectory/actuators`` (judged whole by ``trajectory_judge``),
``actuator/effort_command``, and ``joint_states`` -> ``platform/pose``,
``platform/twist`` (``measured.MeasuredState``). The payload
(``payload_port.PayloadPort``): the one fed forward, its estimate from
``joint_states``' efforts, ``payload/estimate``. ``robot_markers``: the
commanded robot. The lifecycle, parameters, status and markers' rate are
``managed.ManagedNode``'s.
"""
from functools import partial
import sys
import time

from geometry_msgs.msg import AccelStamped, InertiaStamped, PoseStamped, TwistStamped, \
    WrenchStamped
import msg_adapters as adapt
from msg_adapters import cdr_setpoint
from msg_adapters import trajectory as adapt_traj
from rclpy.event_handler import SubscriptionEventCallbacks
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray
from trajectory_msgs.msg import JointTrajectory, MultiDOFJointTrajectory
from upspru_dynamics.core.units import NS_PER_S
from upspru_dynamics.logic.dynamics_node_parameters import TABLE
from upspru_dynamics.logic.losses import SequenceGaps
from upspru_dynamics.logic.marker_pose import MarkerPose
from upspru_dynamics.logic.measured import MeasuredState
from upspru_dynamics.logic.serving import Server, status_values
from upspru_dynamics.logic.sync import ACCEL, configured_sync, POSE, TWIST
from upspru_dynamics.logic.watchdog import LEVEL_NAMES, Watchdog, WatchdogConfig
from upspru_dynamics.nodes import node_parameters as params
from upspru_dynamics.nodes.lean_spin import make_spinner, spinner_kind
from upspru_dynamics.nodes.managed import ManagedNode
from upspru_dynamics.nodes.node_parameters import ParameterError
from upspru_dynamics.nodes.payload_port import PayloadPort
from upspru_dynamics.nodes.process import run_node

NODE_NAME = 'dynamics_node'
#: The outputs (message type, topic); the status counts the subscriptions matched on each
#: (``<topic>_subscribers``, '/' as '_'): a wiring check, and what a peer waits for.
OUTPUTS = ((JointState, 'actuator/command'), (Float64MultiArray, 'actuator/effort_breakdown'),
           (Float64MultiArray, 'actuator/effort_command'),
           (JointTrajectory, 'trajectory/actuators'), (PoseStamped, 'platform/pose'),
           (TwistStamped, 'platform/twist'), (InertiaStamped, 'payload/estimate'))


class DynamicsNode(PayloadPort, ManagedNode):
    """Feedforward inverse dynamics with a singularity watchdog; see the module docstring."""

    TABLE = TABLE
    MARKERS_TOPIC = 'robot_markers'

    def __init__(self, lean=False, **kwargs):
        """Declare the parameters; with ``autostart``, configure and activate (``ManagedNode``)."""
        self._model = self._pending_model = None        # until configured
        super().__init__(NODE_NAME, lean, **kwargs)

    # ------------------------------------------------------------------ configure
    def _build(self, values):
        """Load the model; the serving state (ParameterError naming a bad ``model_file``)."""
        model = params.load_model(TABLE['model_file'], values['model_file'])
        clock = self.get_clock()
        self._model = model
        self._watchdog = Watchdog()
        self._server = Server(model, self._watchdog, clock=lambda: clock.now().nanoseconds)
        self._payload_build(model, values)
        self._sync = None
        self._breakdown = adapt.new_breakdown()
        self._effort_command = adapt_traj.new_effort_command()
        self._measured = MeasuredState(model)
        self._measured_pose, self._measured_twist = PoseStamped(), TwistStamped()
        self._marker_pose = MarkerPose()        # the last drawable setpoint judged
        self._dds_lost = 0                      # what DDS's message_lost events report

    def _create(self, values):
        """Create the topics (the configure transition)."""
        depth = values['qos.depth']
        qos = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=depth,
                         reliability=ReliabilityPolicy.RELIABLE
                         if values['qos.reliability'] == 'reliable'
                         else ReliabilityPolicy.BEST_EFFORT)
        pubs = [self.create_publisher(kind, topic, qos) for kind, topic in OUTPUTS]
        (self._command_pub, self._breakdown_pub, self._effort_pub, self._trajectory_pub,
         self._pose_pub, self._twist_pub, self._payload_pub) = pubs
        self._outputs = [(f"{topic.replace('/', '_')}_subscribers", pub)
                         for (_, topic), pub in zip(OUTPUTS, pubs)]
        group = self.realtime_group()
        # Served in this order each round: what a pose is computed with (wrench, and in
        # `latest` the twist and accel) before the pose, so that a set published together
        # is computed together. Losses on the way, from publication sequence gaps (the lean
        # loop gives the infos): a lost pose or point is a lost setpoint; every topic's
        # count is in the status.
        self._gaps = []
        for kind, topic, callback in (
                (WrenchStamped, 'setpoint/wrench', self._on_wrench),
                (TwistStamped, 'setpoint/twist', partial(
                    self._on_setpoint, TWIST, cdr_setpoint.read_twist_stamped)),
                (AccelStamped, 'setpoint/accel', partial(
                    self._on_setpoint, ACCEL, cdr_setpoint.read_accel_stamped)),
                (PoseStamped, 'setpoint/pose', partial(
                    self._on_setpoint, POSE, cdr_setpoint.read_pose_stamped)),
                (MultiDOFJointTrajectory, 'setpoint/point', self._on_point)):
            sub = self.create_subscription(
                kind, topic, callback, qos, callback_group=group, raw=True,
                event_callbacks=SubscriptionEventCallbacks(message_lost=self._on_message_lost))
            self._gaps.append(SequenceGaps(sub.get_publisher_count))
            self.realtime.add(sub, self._gaps[-1].take_info)
        for gaps in self._gaps[3:]:                 # the pose's and the point's
            gaps.on_gap = self._on_setpoints_lost
        # The other inputs, serialized, no gap counted (joint_states read only when due):
        for kind, topic, callback in (
                (MultiDOFJointTrajectory, 'trajectory/platform', self._on_trajectory),
                (JointState, 'joint_states', self._on_joint_states)):
            self.realtime.add(self.create_subscription(kind, topic, callback, qos,
                                                       callback_group=group, raw=True))
        self._payload_create(values, self._payload_pub)
        self.get_logger().info(
            f"serving {self.resolve_topic_name('setpoint/pose')} -> "
            f"{self.resolve_topic_name('actuator/command')} (sync {values['sync_policy']}, "
            f"qos depth {depth} {values['qos.reliability']}, "
            f'model {self._model.parameters.source})')

    # ---------------------------------------------------------------- parameters
    def _check_change(self, values, changes):
        """Load a changed ``model_file`` now (kept for ``_apply``); its problem, or None."""
        self._pending_model = None
        if any(c.name == 'model_file' for c in changes):
            try:
                self._pending_model = params.load_model(TABLE['model_file'],
                                                        values['model_file'])
            except ParameterError as exc:
                return str(exc)
        return self._payload_problem(values, self._pending_model or self._model)

    def _apply(self, values):
        """Take a validated parameter set (and a model loaded for it) into the serving state."""
        model = self._pending_model or self._model
        self._pending_model = None
        self._model = model
        self._payload_apply(values, model)
        self._sync = configured_sync(self._sync, values['sync_policy'],
                                     int(values['max_setpoint_age'] * NS_PER_S))
        self._parts = bool(values['publish_breakdown'])
        self._server.configure(model, values['base_frame'], values['on_error'],
                               values['effort_mode'], self._parts, values['max_latency'],
                               self._payload.feed)
        self._command = adapt.JointStateWriter(values['joint_names'])
        self._joint_names = list(values['joint_names'])
        self._publish_effort = bool(values['publish_effort_command'])
        self._max_points = values['max_trajectory_points']
        self._measured.configure(model, values['measured_state.max_rate'])
        self._watchdog.configure(WatchdogConfig.from_parameters(values, model.joint_limits))

    # ------------------------------------------------------------------ inputs
    def _on_setpoint(self, slot, read, raw):
        """
        Synchronise a serialized pose, twist or accel (``slot``); serve the set it completes.

        ``read``: its ``cdr_setpoint`` reader; the sync holds what it returns,
        ``(stamp_ns, (sec, nanosec), frame_id, values)``.
        """
        if not self._active:
            self._inactive += slot == POSE
            return
        try:
            part = read(raw)
        except ValueError as exc:
            self._unreadable(('pose', 'twist', 'accel')[slot], exc)
            return
        sync = self._sync
        done = sync.add(slot, part[0], part)
        if sync.dropped and self._watchdog.dropped(sync.take_dropped()):
            self.level_changed()
        if done is not None:
            pose = done[0]
            self._publish_outcome(pose[1], pose[0], self._server.serve(
                pose, done[1], done[2], time.monotonic(), sync.notes))

    def _on_setpoints_lost(self, count):
        if self._watchdog.lost(count):
            self.level_changed()

    def _on_message_lost(self, info):
        """DDS reports messages lost (overlaps the sequence gaps: counted apart)."""
        self._dds_lost += info.total_count_change

    def _on_wrench(self, raw):
        """Hold the latest wrench (serialized); its frame is checked with each setpoint."""
        try:
            _, _, frame_id, values = cdr_setpoint.read_wrench_stamped(raw)
        except ValueError as exc:
            self._unreadable('wrench', exc)
            return
        self._server.hold_wrench(frame_id, values)

    def _unreadable(self, topic, exc):
        """Reject bytes on setpoint/``topic`` that are not its type's CDR (no ROS publisher's)."""
        self._publish_outcome((0, 0), 0, self._server.reject(f'setpoint/{topic}: {exc}',
                                                             time.monotonic()))

    def _on_point(self, raw):
        """setpoint/point (serialized): served at once, as a pose / twist / accel set is."""
        if not self._active:
            self._inactive += 1
            return
        try:
            pose, twist, accel = adapt_traj.point_parts(raw)
        except adapt_traj.PointError as exc:
            stamp = exc.stamp
            self._publish_outcome((stamp.sec, stamp.nanosec), adapt.stamp_ns(stamp),
                                  self._server.reject(str(exc), time.monotonic()))
            return
        self._publish_outcome(pose[1], pose[0], self._server.serve(
            pose, twist, accel, time.monotonic()))

    def _on_trajectory(self, raw):
        """trajectory/platform (serialized): judged whole; trajectory/actuators, or ERROR."""
        if not self._active:
            self._inactive += 1
            return
        try:
            traj = adapt_traj.trajectory_rows(raw)
        except ValueError as exc:
            sol, error = self._server.trajectory_rejected(f'trajectory/platform: {exc}')
        else:
            sol, error = self._server.trajectory(traj, self._max_points)
        if error is None:
            effort = self._server.effort_of(sol)
            self._trajectory_pub.publish(adapt_traj.joint_trajectory_bytes(
                traj.stamp, self._joint_names, sol, effort, traj.time_from_start))
        else:
            self.get_logger().warn(f'trajectory rejected: {error}', throttle_duration_sec=1.0)
        self.level_changed(force=True)          # rare: its outcome at once

    def _on_joint_states(self, raw):
        """joint_states (serialized): efforts to the payload's estimate; FK when due."""
        measured = self._measured
        if not self._active:
            return
        due = measured.due(time.monotonic())
        if not (due or self._estimate):
            return
        try:
            stamp_ns, stamp, _, names, position, velocity, effort = adapt.read_joint_state(raw)
            if self._estimate:
                self._payload_measured(stamp_ns, names, effort, position)
            if not due:
                return
            q, qd = adapt_traj.joint_values(names, position, velocity, self._joint_names)
            state, icond = measured.solve(q, qd)
        except ValueError as exc:
            if self._watchdog.measured(f'measured state: {exc}'):
                self.level_changed()
            return
        base = self._server.base_frame
        adapt_traj.fill_pose(self._measured_pose, stamp, base, state.position,
                             state.orientation)
        self._pose_pub.publish(self._measured_pose)
        if qd is not None:
            adapt_traj.fill_twist(self._measured_twist, stamp, base, state.linear_velocity,
                                  state.angular_velocity)
            self._twist_pub.publish(self._measured_twist)
        if self._watchdog.measured_pose(icond, measured.tracking_error(stamp_ns, q)):
            self.level_changed()

    # ------------------------------------------------------------ the real-time path
    def _publish_outcome(self, stamp, stamp_ns, out):
        """
        Publish what ``out`` (a serving.Outcome) says, for the setpoint stamped ``stamp``.

        ``stamp``: (sec, nanosec); ``stamp_ns`` the same in nanoseconds.
        """
        if out.command:
            self._command_pub.publish(self._command.write(stamp, out.position, out.velocity,
                                                          out.effort))
            if self._publish_effort:
                adapt_traj.fill_effort_command(self._effort_command, out.effort)
                self._effort_pub.publish(self._effort_command)
            self._measured.history.add(stamp_ns, out.position)
            if self._estimate and out.served:
                self._payload.served(stamp_ns, self._server.state.data)
            if out.served and self._parts:
                sol = out.solution
                adapt.fill_breakdown(self._breakdown, sol.tau_by_body, sol.tau_by_cause,
                                     self._server.effort_scale)
                self._breakdown_pub.publish(self._breakdown)
        if out.rejected:
            self.get_logger().warn(f'setpoint rejected: {out.reason}',
                                   throttle_duration_sec=1.0)
        elif out.late:
            self.get_logger().warn(out.reason, throttle_duration_sec=1.0)
        if out.changed:
            self.level_changed()
        self.markers_gate.pending = True
        self.markers_due()
        if self._payload.updating:
            self._payload_step()

    # --------------------------------------------------------------- status, markers
    def _tick(self):
        self._watchdog.check_stale(time.monotonic())

    def _level(self):
        return self._payload.worst(self._watchdog.level, self._watchdog.reason)

    def _status(self, level, texts):
        """Build the watchdog's status showing ``level`` and its reason (``texts``)."""
        values = status_values(
            self._watchdog, reason=texts[0], late=self._server.lateness.late,
            partial_sets=self._sync.partial_sets, joint_states_received=self._measured.received,
            gaps=self._gaps, dds_lost=self._dds_lost, lean=self.lean,
            publishers=[(sub.topic_name.rsplit('/', 1)[1], sub.get_publisher_count())
                        for sub in self.realtime.subscriptions],
            subscribers=[(key, pub.get_subscription_count()) for key, pub in self._outputs],
            lifecycle_state=self.state_label(), inactive=self._inactive,
            node=self.get_fully_qualified_name())
        return adapt.watchdog_status(self.get_name(), level, texts[0],
                                     values + self._payload.status_values())

    def _drawn(self):
        """Draw the robot at the last drawable setpoint judged, coloured by the level now."""
        pose = self._marker_pose.take(*self._server.last_pose())
        if pose is None:
            return None
        wd = self._watchdog
        return (self._model, *pose, wd.level, f'{LEVEL_NAMES[wd.level]}: {wd.reason}')


def main(args=None):
    """Run dynamics_node until Ctrl-C, SIGTERM, shutdown transition; 0, or 2 on bad parameters."""
    return run_node(NODE_NAME, lambda: DynamicsNode(lean=spinner_kind() == 'lean'),
                    lambda node: make_spinner(node, spinner_kind()).spin(), args)


if __name__ == '__main__':
    sys.exit(main())
