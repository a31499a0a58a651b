"""
dynamics_node: platform setpoints in, feedforward actuator commands out (INTERFACE.md).

Subscribes ``setpoint/pose``, ``setpoint/twist``, ``setpoint/accel`` (and
``setpoint/wrench``), synchronised by ``sync_policy``; publishes
``actuator/command`` (JointState: q [m], q_dot [m/s], motor torque [N m] or
axial force [N]), optionally ``actuator/effort_breakdown``, and the
singularity watchdog's status on ``/diagnostics``. The callbacks translate
(``msg_adapters``) and delegate (``Watchdog``, ``ExactSync``, the core).

Integration topics (INTERFACE.md): ``setpoint/point`` (one message, served as
a set), ``trajectory/platform`` -> ``trajectory/actuators`` (taken and
published serialized; ``judge_trajectory``), ``actuator/effort_command``, and
``joint_states`` -> ``platform/pose``, ``platform/twist`` (``MeasuredState``).
"""

import math
import os
import sys
import time

from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import AccelStamped, PoseStamped, TwistStamped, WrenchStamped
import msg_adapters as adapt
from msg_adapters import trajectory as adapt_traj
import numpy as np
from rcl_interfaces.msg import SetParametersResult
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray
from trajectory_msgs.msg import JointTrajectory, MultiDOFJointTrajectory
from upspru_dynamics import PlatformState, RobotModel
from upspru_dynamics.measured import MeasuredState
from upspru_dynamics.nodes import node_parameters as params
from upspru_dynamics.nodes.lean_spin import lean_group, LeanSpinner
from upspru_dynamics.nodes.shutdown import run_node
from upspru_dynamics.nodes.sync import ACCEL, ExactSync, POSE, TWIST
from upspru_dynamics.state import Column
from upspru_dynamics.trajectory_judge import judge_trajectory
from upspru_dynamics.watchdog import ERROR, Watchdog, WatchdogConfig

NODE_NAME = 'dynamics_node'
_MAX_PERIOD_NS = 2 ** 62        # ~146 years; an rcl timer's period is an int64 [ns]


class ParameterError(ValueError):
    """An invalid parameter at start-up; the message names it and its allowed range."""


def load_model(model_file):
    """Load the RobotModel of ``model_file`` ('' = packaged); ParameterError naming model_file."""
    try:
        return RobotModel.from_yaml(model_file) if model_file else RobotModel.default()
    except (ValueError, OSError) as exc:
        problem = ' '.join(str(exc).split())        # one line (YAML errors span several)
        raise ParameterError(f"parameter 'model_file' = {model_file!r} is invalid ({problem}); "
                             f"allowed: {params.BY_NAME['model_file'].allowed}") from None


def diagnostics_period_ns(rate):
    """Timer period [ns] of ``diagnostics_rate`` [Hz] > 0, capped to what an rcl timer takes."""
    return int(min(adapt.NS_PER_S / rate, _MAX_PERIOD_NS))


def watchdog_config(values, model):
    """Build the WatchdogConfig from the node's parameter values and the model's joint limits."""
    return WatchdogConfig(
        warn_threshold=values['watchdog.warn_threshold'],
        error_threshold=values['watchdog.error_threshold'],
        hysteresis=values['watchdog.hysteresis'],
        joint_margin=values['watchdog.joint_margin'],
        stale_timeout=values['stale_timeout'],
        effort_limit=values['effort_limit'],
        position_tolerance=values['position_tolerance'],
        quaternion_tolerance=values['quaternion_tolerance'],
        joint_limits=model.joint_limits)


class DynamicsNode(Node):
    """Feedforward inverse dynamics with a singularity watchdog; see the module docstring."""

    def __init__(self, lean=False, **kwargs):
        """
        Declare and validate the parameters, then create the topics.

        ``lean``: the setpoint subscriptions are served by ``LeanSpinner``
        (``self.realtime_subscriptions``, in serving order) instead of an executor.
        """
        super().__init__(NODE_NAME, **kwargs)
        values = self._declare_parameters()
        problem = params.check_all(values)
        if problem:
            raise ParameterError(problem)
        model = load_model(values['model_file'])
        self._state = PlatformState.zeros()
        self._data = self._state.data
        self._watchdog = Watchdog()
        self._sync = ExactSync(1)
        self._pending_model = None
        self._last_q = np.zeros(4)
        self._have_last_q = False
        self._twist = self._accel = None
        self._wrench_frame = None
        self._command = None
        self._breakdown = adapt.new_breakdown()
        self._effort_command = adapt_traj.new_effort_command()
        self._measured = MeasuredState(model)
        self._measured_pose, self._measured_twist = PoseStamped(), TwistStamped()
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
        group = lean_group() if lean else None
        # Served in this order each round: what a pose is computed with (wrench, and in
        # `latest` the twist and accel) before the pose, so that a set published together
        # is computed together.
        self.realtime_subscriptions = [
            self.create_subscription(kind, topic, callback, qos, callback_group=group)
            for kind, topic, callback in (
                (WrenchStamped, 'setpoint/wrench', self._on_wrench),
                (TwistStamped, 'setpoint/twist', self._on_twist),
                (AccelStamped, 'setpoint/accel', self._on_accel),
                (PoseStamped, 'setpoint/pose', self._on_pose),
                (JointState, 'joint_states', self._on_joint_states))]
        self.realtime_subscriptions[4:4] = [      # taken serialized (msg_adapters.cdr)
            self.create_subscription(MultiDOFJointTrajectory, topic, callback, qos,
                                     callback_group=group, raw=True)
            for topic, callback in (('setpoint/point', self._on_point),
                                    ('trajectory/platform', self._on_trajectory))]
        self._diagnostics_timer = self.create_timer(
            diagnostics_period_ns(values['diagnostics_rate']) / adapt.NS_PER_S,
            self._on_diagnostics_timer)
        self.add_on_set_parameters_callback(self._on_set_parameters)
        self.add_post_set_parameters_callback(self._post_set_parameters)
        self.get_logger().info(
            f"serving {self.resolve_topic_name('setpoint/pose')} -> "
            f"{self.resolve_topic_name('actuator/command')} (sync {self._policy}, "
            f"qos depth {depth} {values['qos.reliability']}, model {model.parameters.source})")

    # ---------------------------------------------------------------- parameters
    def _declare_parameters(self):
        values = {}
        for param in params.PARAMETERS:
            try:
                value = self.declare_parameter(param.name, param.default,
                                               params.descriptor(param)).value
            except Exception as exc:  # rclpy's type / range exceptions
                raise ParameterError(f"parameter '{param.name}': {exc}; allowed: "
                                     f'{param.allowed}') from None
            values[param.name] = list(value) if isinstance(param.default, list) else value
        unknown = sorted(set(self._parameter_overrides) - set(values) - {'use_sim_time'})
        if unknown:
            self.get_logger().warn(f'ignoring unknown parameter(s): {", ".join(unknown)}')
        return values

    def _values(self):
        values = {}
        for param in params.PARAMETERS:
            value = self.get_parameter(param.name).value
            values[param.name] = list(value) if isinstance(param.default, list) else value
        return values

    def _on_set_parameters(self, changes):
        """Validate a run-time change as a whole; nothing is applied here."""
        values = self._values()
        for change in changes:
            if change.name not in params.BY_NAME:
                continue
            value = change.value
            if change.type_ == Parameter.Type.STRING_ARRAY:
                value = list(value)
            values[change.name] = value
        problem = params.check_all(values)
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
        names = {c.name for c in changes}
        model = self._pending_model or self._model
        self._pending_model = None
        self._apply(self._values(), model)
        if 'diagnostics_rate' in names:
            self._diagnostics_timer.timer_period_ns = diagnostics_period_ns(
                self.get_parameter('diagnostics_rate').value)
            self._diagnostics_timer.reset()

    def _apply(self, values, model):
        """Take a validated parameter set into the real-time state."""
        self._model = model
        self._base_frame = values['base_frame']
        policy = values['sync_policy']
        if getattr(self, '_policy', None) != policy:
            self._sync.reset()
            self._twist = self._accel = None
        self._policy = policy
        self._exact = policy == 'exact'
        self._max_age_ns = int(values['max_setpoint_age'] * adapt.NS_PER_S)
        self._sync.max_age = self._max_age_ns
        self._joint_force = values['effort_mode'] == 'joint_force'
        self._effort_scale = model.transmission if self._joint_force else 1.0
        self._parts = bool(values['publish_breakdown'])
        self._zero_effort = values['on_error'] == 'zero_effort'
        self._command = adapt.new_joint_state(values['joint_names'])
        self._joint_names = list(values['joint_names'])
        self._publish_effort = bool(values['publish_effort_command'])
        self._max_points = values['max_trajectory_points']
        self._measured.configure(model, values['measured_state.max_rate'])
        self._watchdog.configure(watchdog_config(values, model))

    # ------------------------------------------------------------------ inputs
    def _on_pose(self, msg):
        if self._exact:
            done = self._sync.add(POSE, adapt.stamp_ns(msg.header.stamp),
                                  msg)
            self._after_sync(done)
            return
        notes = []
        stamp = adapt.stamp_ns(msg.header.stamp)
        twist, accel = self._twist, self._accel
        if twist is None or stamp - adapt.stamp_ns(twist.header.stamp) > self._max_age_ns:
            twist = None
            notes.append('twist missing or older than max_setpoint_age: counted as zero')
        if accel is None or stamp - adapt.stamp_ns(accel.header.stamp) > self._max_age_ns:
            accel = None
            notes.append('accel missing or older than max_setpoint_age: counted as zero')
        self._serve(msg, twist, accel, notes)

    def _on_twist(self, msg):
        if self._exact:
            self._after_sync(self._sync.add(
                TWIST, adapt.stamp_ns(msg.header.stamp), msg))
        else:
            self._twist = msg

    def _on_accel(self, msg):
        if self._exact:
            self._after_sync(self._sync.add(
                ACCEL, adapt.stamp_ns(msg.header.stamp), msg))
        else:
            self._accel = msg

    def _on_wrench(self, msg):
        """Hold the latest wrench; its frame is checked with each setpoint."""
        adapt.wrench_into(msg, self._data)
        self._wrench_frame = msg.header.frame_id

    def _on_point(self, raw):
        """setpoint/point (serialized): served at once as a pose / twist / accel set is."""
        try:
            pose, twist, accel = adapt_traj.point_setpoint(raw)
        except adapt_traj.PointError as exc:
            self._rejected(exc.stamp, str(exc), time.monotonic())
            return
        self._serve(pose, twist, accel, ())

    def _on_trajectory(self, raw):
        """trajectory/platform (serialized): judged whole; trajectory/actuators, or ERROR."""
        verdict, base = None, self._base_frame
        try:
            traj = adapt_traj.trajectory_rows(raw)
        except ValueError as exc:
            error = f'trajectory/platform: {exc}'
        else:
            error = (None if traj.frame_id == base else
                     f"trajectory frame '{traj.frame_id}' is not base_frame '{base}'")
            if error is None and self._wrench_frame not in (None, base):
                error = f"wrench frame '{self._wrench_frame}' is not base_frame '{base}'"
        if error is None:
            for wrench in (Column.EXTERNAL_FORCE, Column.EXTERNAL_MOMENT):   # the latest holds
                traj.rows[:, wrench] = self._data[wrench]
            verdict = judge_trajectory(self._model, traj.rows, traj.times_ns,
                                       self._watchdog.config, self._max_points)
            error = verdict.error
        if error is None:
            sol = verdict.solution
            self._trajectory_pub.publish(adapt_traj.joint_trajectory_bytes(
                traj.stamp, self._joint_names, sol, sol.force if self._joint_force else sol.tau,
                traj.time_from_start))
            self._watchdog.trajectory(warning=verdict.warning)
        else:
            self._watchdog.trajectory(error=error)
            self.get_logger().warn(f'trajectory rejected: {error}', throttle_duration_sec=1.0)
        self._publish_diagnostics()            # rare: its outcome at once

    def _on_joint_states(self, msg):
        """joint_states: measured pose (and twist) by forward kinematics, the measures."""
        measured = self._measured
        if not measured.due(time.monotonic()):
            return
        try:
            q, qd = adapt_traj.joint_positions(msg, self._joint_names)
            state, icond = measured.solve(q, qd)
        except ValueError as exc:
            if self._watchdog.measured(f'measured state: {exc}'):
                self._publish_diagnostics()
            return
        stamp, base = msg.header.stamp, self._base_frame
        adapt_traj.fill_pose(self._measured_pose, stamp, base, state.position,
                             state.orientation)
        self._pose_pub.publish(self._measured_pose)
        if qd is not None:
            adapt_traj.fill_twist(self._measured_twist, stamp, base, state.linear_velocity,
                                  state.angular_velocity)
            self._twist_pub.publish(self._measured_twist)
        warn = self._watchdog.config.warn_threshold
        problem = None if icond >= warn else (
            f'measured pose near singular: inverse condition {icond:.4g} below '
            f'warn_threshold {warn:g}')
        if self._watchdog.measured(problem, icond,
                                   measured.tracking_error(adapt.stamp_ns(stamp), q)):
            self._publish_diagnostics()

    def _after_sync(self, done):
        if self._sync.dropped:
            if self._watchdog.dropped(self._sync.take_dropped()):
                self._publish_diagnostics()
        if done is not None:
            self._serve(done[0], done[1], done[2], ())

    # ------------------------------------------------------------ the real-time path
    def _serve(self, pose, twist, accel, notes):
        """Judge and solve one setpoint (twist / accel None: zero) and publish its command."""
        watchdog = self._watchdog
        now = time.monotonic()
        data = self._data
        stamp = pose.header.stamp
        base = self._base_frame
        problem = None
        if pose.header.frame_id != base:
            problem = f"pose frame '{pose.header.frame_id}' is not base_frame '{base}'"
        elif twist is not None and twist.header.frame_id != base:
            problem = f"twist frame '{twist.header.frame_id}' is not base_frame '{base}'"
        elif accel is not None and accel.header.frame_id != base:
            problem = f"accel frame '{accel.header.frame_id}' is not base_frame '{base}'"
        elif self._wrench_frame is not None and self._wrench_frame != base:
            problem = f"wrench frame '{self._wrench_frame}' is not base_frame '{base}'"
        if problem is None:
            adapt.setpoint_into(pose, twist, accel, data)
            problem = watchdog.screen(data)
        if problem is not None:
            self._rejected(stamp, problem, now)
            return
        try:
            sol = self._model.solve(self._state, parts=self._parts)
        except ValueError as exc:
            det, icond = self._singularity()
            self._rejected(stamp, str(exc), now, det, icond)
            return
        tau = sol.tau
        changed = watchdog.judge(sol.q, sol.qd, tau, sol.det_jacobian, sol.inverse_condition,
                                 now, notes)
        if watchdog.level == ERROR:
            self._on_error(stamp)
            self._log_rejected(watchdog.reason)
        else:
            command = self._command
            adapt.fill_joint_state(command, stamp, sol.q, sol.qd,
                                   sol.force if self._joint_force else tau)
            self._command_pub.publish(command)
            self._command_sent(stamp, sol.q)
            watchdog.published()
            if self._parts:
                adapt.fill_breakdown(self._breakdown, sol.tau_by_body, sol.tau_by_cause,
                                     self._effort_scale)
                self._breakdown_pub.publish(self._breakdown)
            self._last_q[:] = sol.q
            self._have_last_q = True
        if changed:
            self._publish_diagnostics()

    def _singularity(self):
        """(det J, inverse condition) of the current pose, NaN if it cannot be judged."""
        try:
            return self._model.singularity(self._state.position, self._state.orientation)
        except ValueError:
            return math.nan, math.nan

    def _rejected(self, stamp, reason, now, det=math.nan, icond=math.nan):
        changed = self._watchdog.reject(reason, now, det, icond)
        self._on_error(stamp)
        self._log_rejected(reason)
        if changed:
            self._publish_diagnostics()

    def _on_error(self, stamp):
        """on_error: hold publishes nothing; zero_effort the last valid q, zero rates."""
        if self._zero_effort and self._have_last_q:
            adapt.fill_joint_state(self._command, stamp, self._last_q, 0.0, 0.0)
            self._command_pub.publish(self._command)
            self._command_sent(stamp, self._last_q)

    def _command_sent(self, stamp, q):
        """With each command: actuator/effort_command (when enabled), the tracking history."""
        if self._publish_effort:
            adapt_traj.fill_effort_command(self._effort_command, self._command.effort)
            self._effort_pub.publish(self._effort_command)
        self._measured.history.add(adapt.stamp_ns(stamp), q)

    def _log_rejected(self, reason):
        self.get_logger().warn(f'setpoint rejected: {reason}', throttle_duration_sec=1.0)

    # --------------------------------------------------------------- diagnostics
    def _on_diagnostics_timer(self):
        self._watchdog.check_stale(time.monotonic())
        self._publish_diagnostics()

    def _publish_diagnostics(self):
        wd = self._watchdog
        values = wd.key_values()
        values.append(('partial_sets', str(len(self._sync.pending))))   # bounded (capacity)
        values.append(('joint_states_received', str(self._measured.received)))
        values.extend((f"{sub.topic_name.rsplit('/', 1)[1]}_publishers",     # wiring check
                       str(sub.get_publisher_count())) for sub in self.realtime_subscriptions)
        status = adapt.watchdog_status(self.get_name(), wd.level, wd.reason, values)
        self._diagnostics_pub.publish(
            adapt.diagnostic_array(self.get_clock().now().to_msg(), [status]))


def make_spinner(node, kind):
    """Make what spins the node: 'lean' (LeanSpinner), 'single' or 'events' (executors)."""
    if kind == 'lean':
        return LeanSpinner(node, node.realtime_subscriptions)
    if kind == 'events':
        from rclpy.experimental import EventsExecutor
        executor = EventsExecutor()
    else:
        executor = SingleThreadedExecutor()
    executor.add_node(node)
    return executor


def main(args=None):
    """Run dynamics_node until Ctrl-C, SIGTERM or external shutdown; 0, or 2 on bad parameters."""
    kind = os.environ.get('UPSPRU_EXECUTOR', 'lean')
    return run_node(NODE_NAME, lambda: DynamicsNode(lean=kind == 'lean'),
                    lambda node: make_spinner(node, kind).spin(), args,
                    fatal=(ParameterError,))


if __name__ == '__main__':
    sys.exit(main())
