"""
dynamics_node: platform setpoints in, feedforward actuator commands out (doc/interface.md).

Subscribes ``setpoint/pose``, ``setpoint/twist``, ``setpoint/accel`` (and
``setpoint/wrench``), synchronised by ``sync_policy``; publishes
``actuator/command`` (JointState: q [m], q_dot [m/s], motor torque [N m] or
axial force [N]), optionally ``actuator/effort_breakdown``, and the
singularity watchdog's status on ``/diagnostics``. The callbacks translate
(``msg_adapters``) and delegate: to the syncs (``ExactSync`` / ``LatestSync``)
and to ``serving.Server``, which makes the whole serving decision. The
lean loop hands each message's info to ``losses.SequenceGaps``: gaps in
the publication sequence numbers are setpoints lost on the way. The
setpoint topics are taken serialized and read with ``struct``
(``msg_adapters.cdr_setpoint``), and the command is published serialized
(``JointStateWriter``): the same values as rclpy's messages, bit for bit,
without building them.

Integration topics: ``setpoint/point`` (one message, served as a set),
``trajectory/platform`` -> ``trajectory/actuators`` (taken and published
serialized; judged whole by ``trajectory_judge``), ``actuator/effort_command``,
and ``joint_states`` -> ``platform/pose``, ``platform/twist``
(``measured.MeasuredState``: forward kinematics, tracking error).

``robot_markers``: the commanded robot (the last setpoint judged) as a
MarkerArray, at most ``markers.rate`` Hz, coloured by the watchdog's level.
A managed (lifecycle) node: ``autostart`` (default) configures and
activates it at start-up; otherwise ``configure`` loads the model and
creates the topics, ``activate`` serves; an inactive node serves nothing
and counts setpoints (``setpoints_inactive``). Statuses on a change of
level go out at most ``status_rate.MAX_CHANGES_PER_SECOND`` a second.
"""

from functools import partial
import sys
import time

from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import AccelStamped, PoseStamped, TwistStamped, WrenchStamped
import msg_adapters as adapt
from msg_adapters import cdr_setpoint
from msg_adapters import markers as adapt_markers
from msg_adapters import trajectory as adapt_traj
from rcl_interfaces.msg import SetParametersResult
from rclpy.event_handler import SubscriptionEventCallbacks
from rclpy.lifecycle import LifecycleNode
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray
from trajectory_msgs.msg import JointTrajectory, MultiDOFJointTrajectory
from upspru_dynamics import PlatformState
from upspru_dynamics.core.geometry import joint_centres
from upspru_dynamics.core.state import Column
from upspru_dynamics.core.units import NS_PER_S
from upspru_dynamics.logic.dynamics_node_parameters import TABLE
from upspru_dynamics.logic.latency import LatenessBound
from upspru_dynamics.logic.losses import SequenceGaps
from upspru_dynamics.logic.marker_pose import MarkerPose
from upspru_dynamics.logic.measured import MeasuredState
from upspru_dynamics.logic.serving import Server, status_values
from upspru_dynamics.logic.status_rate import ChangeLimiter, RateGate
from upspru_dynamics.logic.sync import ACCEL, configured_sync, POSE, TWIST
from upspru_dynamics.logic.watchdog import LEVEL_NAMES, Watchdog, WatchdogConfig
from upspru_dynamics.nodes import managed
from upspru_dynamics.nodes import node_parameters as params
from upspru_dynamics.nodes.lean_spin import (  # noqa: F401 (make_spinner, ... re-exported)
    lean_group, make_spinner, spinner_kind, SPINNERS)
from upspru_dynamics.nodes.node_parameters import ParameterError
from upspru_dynamics.nodes.process import run_node
from visualization_msgs.msg import MarkerArray

NODE_NAME = 'dynamics_node'


def load_model(model_file):
    """Load the RobotModel of ``model_file`` ('' = packaged); ParameterError naming model_file."""
    return params.load_model(model_file, TABLE['model_file'].allowed)


def diagnostics_period_ns(rate):
    """Timer period [ns] of ``diagnostics_rate`` [Hz] > 0, capped to what an rcl timer takes."""
    return params.period_ns(rate)


class DynamicsNode(managed.ServingTransitions, LifecycleNode):
    """Feedforward inverse dynamics with a singularity watchdog; see the module docstring."""

    def __init__(self, lean=False, **kwargs):
        """
        Declare the parameters; with ``autostart``, configure and activate.

        ``lean``: the setpoint subscriptions are served by ``LeanSpinner``
        (``self.realtime_subscriptions``, in serving order) instead of an executor.
        """
        super().__init__(NODE_NAME, **kwargs)
        values = params.declare(self, TABLE)
        self._lean = lean
        self._configured = False
        self._active = False
        self._inactive = 0                   # setpoints taken while inactive
        self.configure_error = None
        self.autostarting = False
        self._limiter = ChangeLimiter()
        self._markers_gate = RateGate()
        self._entities = []
        self.realtime_subscriptions, self.realtime_info = [], []
        self.realtime_generation = 0
        self.add_on_set_parameters_callback(self._on_set_parameters)
        self.add_post_set_parameters_callback(self._post_set_parameters)
        managed.refuse_unavailable(self)
        if values['autostart']:
            managed.autostart(self)

    # ------------------------------------------------------------------ lifecycle
    def on_configure(self, state):
        """Load and check the model and parameters, then create the topics."""
        values = params.values(self, TABLE)
        try:
            problem = TABLE.check_all(values)
            if problem:
                raise ParameterError(problem)
            model = load_model(values['model_file'])
        except ParameterError as exc:
            return managed.configure_failed(self, exc)
        self.configure_error = None
        before = self._entity_sets()
        self._create(values, model, self._lean)
        after = self._entity_sets()
        self._entities = [(kind, entity) for kind, old, new in zip(
            ('publisher', 'subscription', 'timer'), before, after) for entity in new - old]
        self.realtime_generation += 1
        self._configured = True
        return managed.SUCCESS

    def on_cleanup(self, state):
        """Destroy the topics (back to unconfigured)."""
        self._destroy()
        return managed.SUCCESS

    def on_shutdown(self, state):
        """Destroy the topics; the process then ends with exit code 0."""
        self._active = False
        if self._configured:
            self._destroy()
        managed.end_process_soon(self)
        return managed.SUCCESS

    def _entity_sets(self):
        return (set(self.publishers), set(self.subscriptions), set(self.timers))

    def _destroy(self):
        self._configured = False
        self.realtime_subscriptions, self.realtime_info = [], []
        self.realtime_generation += 1
        for kind, entity in self._entities:
            getattr(self, f'destroy_{kind}')(entity)
        self._entities = []

    def _create(self, values, model, lean):
        """Build the serving state and create the topics (the configure transition)."""
        self._state = PlatformState.zeros()
        self._data = self._state.data
        self._watchdog = Watchdog()
        self._server = Server(model, self._watchdog, self._state)
        self._lateness = LatenessBound()        # max_latency
        self._sync = None
        self._pending_model = None
        self._command = None                # JointStateWriter: the serialized command
        self._breakdown = adapt.new_breakdown()
        self._effort_command = adapt_traj.new_effort_command()
        self._measured = MeasuredState(model)
        self._measured_pose, self._measured_twist = PoseStamped(), TwistStamped()
        self._markers = adapt_markers.new_robot_markers(values['base_frame'])
        self._marker_pose = MarkerPose()        # the last drawable setpoint judged
        self._apply(values, model)

        depth = values['qos.depth']
        qos = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=depth,
                         reliability=ReliabilityPolicy.RELIABLE
                         if values['qos.reliability'] == 'reliable'
                         else ReliabilityPolicy.BEST_EFFORT)
        self._command_pub = self.create_publisher(JointState, 'actuator/command', qos)
        self._breakdown_pub = self.create_publisher(Float64MultiArray,
                                                    'actuator/effort_breakdown', qos)
        self._diagnostics_pub = self.create_publisher(DiagnosticArray, '/diagnostics', 10)
        self._effort_pub = self.create_publisher(Float64MultiArray, 'actuator/effort_command',
                                                 qos)
        self._trajectory_pub = self.create_publisher(JointTrajectory, 'trajectory/actuators',
                                                     qos)
        self._pose_pub = self.create_publisher(PoseStamped, 'platform/pose', qos)
        self._twist_pub = self.create_publisher(TwistStamped, 'platform/twist', qos)
        self._markers_pub = self.create_publisher(MarkerArray, 'robot_markers', 10)
        # Subscriptions matched on each output, in the status: a wiring check, and what a
        # peer waits for before its first setpoint (matching is discovered on each side).
        self._output_keys = [
            (f"{topic.replace('/', '_')}_subscribers", pub) for topic, pub in (
                ('actuator/command', self._command_pub),
                ('actuator/effort_breakdown', self._breakdown_pub),
                ('actuator/effort_command', self._effort_pub),
                ('trajectory/actuators', self._trajectory_pub),
                ('platform/pose', self._pose_pub), ('platform/twist', self._twist_pub))]
        group = lean_group() if lean else None
        # Served in this order each round: what a pose is computed with (wrench, and in
        # `latest` the twist and accel) before the pose, so that a set published together
        # is computed together.
        self.realtime_subscriptions = [
            self.create_subscription(
                kind, topic, callback, qos, callback_group=group, raw=True,
                event_callbacks=SubscriptionEventCallbacks(message_lost=self._on_message_lost))
            for kind, topic, callback in (
                (WrenchStamped, 'setpoint/wrench', self._on_wrench),
                (TwistStamped, 'setpoint/twist', partial(
                    self._on_setpoint, TWIST, cdr_setpoint.read_twist_stamped)),
                (AccelStamped, 'setpoint/accel', partial(
                    self._on_setpoint, ACCEL, cdr_setpoint.read_accel_stamped)),
                (PoseStamped, 'setpoint/pose', partial(
                    self._on_setpoint, POSE, cdr_setpoint.read_pose_stamped)))]
        # Losses on the way, from publication sequence gaps (the lean loop gives the
        # infos): a lost pose is a lost setpoint; every topic's count is in the status.
        self._gaps = [SequenceGaps(sub.get_publisher_count) for sub in
                      self.realtime_subscriptions]
        self._gaps[-1].on_gap = self._on_setpoints_lost
        self._dds_lost = 0                  # what DDS's message_lost events report
        self.realtime_info = [gaps.take_info for gaps in self._gaps]
        # The integration inputs, after the setpoint topics (no sequence-gap counting), all
        # taken serialized (msg_adapters.cdr): joint_states is read only when it is due.
        self.realtime_subscriptions += [
            self.create_subscription(kind, topic, callback, qos, callback_group=group,
                                     raw=raw)
            for kind, topic, callback, raw in (
                (MultiDOFJointTrajectory, 'setpoint/point', self._on_point, True),
                (MultiDOFJointTrajectory, 'trajectory/platform', self._on_trajectory, True),
                (JointState, 'joint_states', self._on_joint_states, True))]
        self.realtime_info += [None] * 3
        self._diagnostics_timer = self.create_timer(
            diagnostics_period_ns(values['diagnostics_rate']) / NS_PER_S,
            self._on_diagnostics_timer)
        self.get_logger().info(
            f"serving {self.resolve_topic_name('setpoint/pose')} -> "
            f"{self.resolve_topic_name('actuator/command')} (sync {values['sync_policy']}, "
            f"qos depth {depth} {values['qos.reliability']}, model {model.parameters.source})")

    # ---------------------------------------------------------------- parameters
    def _on_set_parameters(self, changes):
        """Validate a run-time change as a whole; nothing is applied here."""
        values = params.proposed(self, TABLE, changes)
        problem = TABLE.check_all(values)
        self._pending_model = None
        if problem is None and any(c.name == 'model_file' for c in changes):
            try:
                self._pending_model = load_model(values['model_file'])
            except ParameterError as exc:
                problem = str(exc)
        if problem:
            self.get_logger().warn(f'parameter change rejected: {problem}')
            return SetParametersResult(successful=False, reason=problem)
        return SetParametersResult(successful=True)

    def _post_set_parameters(self, changes):
        if not self._configured:            # taken at configure
            self._pending_model = None
            return
        names = {c.name for c in changes}
        model = self._pending_model or self._model
        self._pending_model = None
        self._apply(params.values(self, TABLE), model)
        if 'diagnostics_rate' in names:
            self._diagnostics_timer.timer_period_ns = diagnostics_period_ns(
                self.get_parameter('diagnostics_rate').value)
            self._diagnostics_timer.reset()

    def _apply(self, values, model):
        """Take a validated parameter set into the real-time state."""
        self._model = model
        self._sync = configured_sync(self._sync, values['sync_policy'],
                                     int(values['max_setpoint_age'] * NS_PER_S))
        self._parts = bool(values['publish_breakdown'])
        self._server.configure(model, values['base_frame'], values['on_error'],
                               values['effort_mode'], self._parts)
        self._command = adapt.JointStateWriter(values['joint_names'])
        self._joint_names = list(values['joint_names'])
        self._markers_gate.configure(values['markers.rate'])
        for marker in self._markers.markers:
            marker.header.frame_id = values['base_frame']
        self._publish_effort = bool(values['publish_effort_command'])
        self._max_points = values['max_trajectory_points']
        self._measured.configure(model, values['measured_state.max_rate'])
        self._watchdog.configure(WatchdogConfig.from_parameters(values, model.joint_limits))
        self._lateness.configure(values['max_latency'])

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
            self._level_changed()
        if done is not None:
            self._serve(done[0], done[1], done[2], sync.notes)

    def _on_setpoints_lost(self, count):
        if self._watchdog.lost(count):
            self._level_changed()

    def _on_message_lost(self, info):
        """DDS reports messages lost (overlaps the sequence gaps: counted apart)."""
        self._dds_lost += info.total_count_change

    def _on_wrench(self, raw):
        """Hold the latest wrench (serialized); its frame is checked with each setpoint."""
        try:
            frame_id = cdr_setpoint.read_wrench_into(raw, self._data)[2]
        except ValueError as exc:
            self._unreadable('wrench', exc)
            return
        self._server.hold_wrench(frame_id)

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
        self._serve(pose, twist, accel, ())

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
        self._level_changed(force=True)        # rare: its outcome at once

    def _on_joint_states(self, raw):
        """joint_states (serialized, read when due): measured pose and twist by FK, measures."""
        measured = self._measured
        if not self._active or not measured.due(time.monotonic()):
            return
        try:
            stamp_ns, stamp, _, names, position, velocity, _ = adapt.read_joint_state(raw)
            q, qd = adapt_traj.joint_values(names, position, velocity, self._joint_names)
            state, icond = measured.solve(q, qd)
        except ValueError as exc:
            if self._watchdog.measured(f'measured state: {exc}'):
                self._level_changed()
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
            self._level_changed()

    # ------------------------------------------------------------ the real-time path
    def _serve(self, pose, twist, accel, notes):
        """
        Serve one setpoint: translate, judge, publish.

        ``pose``, ``twist``, ``accel``: parts ``(stamp_ns, (sec, nanosec),
        frame_id, values)`` (twist / accel None: zero).
        """
        stamp_ns, stamp, frame_id, values = pose
        lateness = self._lateness
        if lateness.max_ns:             # max_latency: a set already too old is not served
            if self._too_late(stamp_ns):
                return
            notes += lateness.take_notes()
        if twist is None:
            twist_frame = twist_values = None
        else:
            twist_frame, twist_values = twist[2], twist[3]
        if accel is None:
            accel_frame = accel_values = None
        else:
            accel_frame, accel_values = accel[2], accel[3]
        cdr_setpoint.setpoint_values_into(values, twist_values, accel_values, self._data)
        # With max_latency, checked again once solved: a stall in the solve is not published.
        self._publish_outcome(stamp, stamp_ns, self._server.serve(
            frame_id, twist_frame, accel_frame, time.monotonic(), notes,
            partial(self._too_late, stamp_ns) if lateness.max_ns else None))

    def _too_late(self, stamp_ns):
        """Say whether ``stamp_ns`` is older than the clock's now - max_latency (counted, WARN)."""
        lateness = self._lateness
        late = lateness.check(stamp_ns, self.get_clock().now().nanoseconds)
        if late is None:
            return False
        self.get_logger().warn(late, throttle_duration_sec=1.0)
        if self._watchdog.late(late):
            self._level_changed()
        return True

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
            if out.served and self._parts:
                sol = out.solution
                adapt.fill_breakdown(self._breakdown, sol.tau_by_body, sol.tau_by_cause,
                                     self._server.effort_scale)
                self._breakdown_pub.publish(self._breakdown)
        if out.rejected:
            self.get_logger().warn(f'setpoint rejected: {out.reason}',
                                   throttle_duration_sec=1.0)
        if out.changed:
            self._level_changed()
        gate = self._markers_gate
        gate.pending = True
        if gate.interval is not None and gate.take(time.monotonic()):
            self._publish_markers()

    # --------------------------------------------------------------- diagnostics
    def _level_changed(self, force=False):
        """Publish the status now (a change of level), at most a few times a second."""
        self._markers_gate.changed()
        if self._limiter.allow(time.monotonic()) or force:
            self._publish_diagnostics()

    def _publish_markers(self):
        """robot_markers: the robot at the last setpoint judged, coloured by the level."""
        if self._markers_pub.get_subscription_count() == 0:
            return                              # nobody looks: not even built
        data = self._data
        pose = self._marker_pose.take(data[Column.POSITION].tolist(),
                                      data[Column.ORIENTATION].tolist())
        if pose is None:
            return                              # nothing drawable judged yet
        position, orientation = pose
        wd = self._watchdog
        b, A = joint_centres(self._model, position, orientation)
        adapt_markers.fill_robot_markers(self._markers, b, A, orientation, wd.level,
                                         f'{LEVEL_NAMES[wd.level]}: {wd.reason}',
                                         self.get_clock().now().to_msg())
        self._markers_pub.publish(self._markers)

    def _on_diagnostics_timer(self):
        if self._markers_gate.take(time.monotonic()):       # the last change, if held
            self._publish_markers()
        self._watchdog.check_stale(time.monotonic())
        self._publish_diagnostics()

    def _publish_diagnostics(self):
        if not self._configured:
            return
        wd = self._watchdog
        values = status_values(
            wd, late=self._lateness.late, partial_sets=self._sync.partial_sets,
            joint_states_received=self._measured.received, gaps=self._gaps,
            dds_lost=self._dds_lost, lean=self._lean,
            publishers=[(sub.topic_name.rsplit('/', 1)[1], sub.get_publisher_count())
                        for sub in self.realtime_subscriptions],
            subscribers=[(key, pub.get_subscription_count()) for key, pub in self._output_keys],
            lifecycle_state=managed.state_label(self), inactive=self._inactive,
            node=self.get_fully_qualified_name())
        status = adapt.watchdog_status(self.get_name(), wd.level, wd.reason, values)
        self._diagnostics_pub.publish(
            adapt.diagnostic_array(self.get_clock().now().to_msg(), [status]))


def main(args=None):
    """Run dynamics_node until Ctrl-C, SIGTERM, shutdown transition; 0, or 2 on bad parameters."""
    return run_node(NODE_NAME, lambda: DynamicsNode(lean=spinner_kind() == 'lean'),
                    lambda node: make_spinner(node, spinner_kind()).spin(), args)


if __name__ == '__main__':
    sys.exit(main())
