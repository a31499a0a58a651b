"""
plant_node: a simulated 3UPS-PRU with one servo drive per motor (doc/interface.md).

Subscribes ``actuator/command`` (JointState by name: q_cmd [m], qd_cmd [m/s],
feedforward motor torque [N m]); after each command publishes
``joint_states`` (the plant's q, qd and the new drive torque, stamped with
the command's stamp, the plant's time; measurement noise when ``noise.*``
ask for it) and ``sim/platform_pose`` (ground truth), the simulated robot
on ``sim/robot_markers`` (at most ``markers.rate`` Hz) and a status
``<node name>: plant`` on ``/diagnostics``. ``~/reset`` (std_srvs/Trigger)
puts the plant back at ``initial_pose`` at rest, counters kept.

A managed (lifecycle) node: ``autostart`` (default) configures and
activates it at start-up; otherwise ``configure`` loads the model and
creates the topics, ``activate`` serves, an inactive plant ignores and
counts commands (``commands_inactive``). Every decision is
``logic.plant_server.PlantServer``'s (time follows the command stamps: a
run is deterministic); the callbacks translate (``msg_adapters``),
publish and log.
"""

import sys
import time

from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PoseStamped
import msg_adapters as adapt
from msg_adapters import markers as adapt_markers
from rcl_interfaces.msg import SetParametersResult
from rclpy.lifecycle import LifecycleNode
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState
from std_srvs.srv import Trigger
from upspru_dynamics.core.geometry import joint_centres
from upspru_dynamics.core.simulation import PlantIndex
from upspru_dynamics.core.units import NS_PER_S
from upspru_dynamics.logic.loop_wiring import LOOP_DEPTH
from upspru_dynamics.logic.losses import SequenceGaps
from upspru_dynamics.logic.plant_node_parameters import TABLE
from upspru_dynamics.logic.plant_server import PlantServer
from upspru_dynamics.logic.status_rate import ChangeLimiter, RateGate
from upspru_dynamics.logic.watchdog import LEVEL_NAMES
from upspru_dynamics.nodes import managed
from upspru_dynamics.nodes import node_parameters as params
from upspru_dynamics.nodes.lean_spin import lean_group, make_spinner, spinner_kind
from upspru_dynamics.nodes.node_parameters import ParameterError
from upspru_dynamics.nodes.process import run_node
from visualization_msgs.msg import MarkerArray

NODE_NAME = 'plant_node'
#: History depth of actuator/command: a backlog (a stall, a loaded machine) is served late
#: but in full (time follows the stamps), not dropped, up to this many commands.
COMMAND_DEPTH = LOOP_DEPTH
_QOS_DEPTH = 10


class PlantNode(managed.ServingTransitions, LifecycleNode):
    """Simulated robot and drives; see the module docstring."""

    def __init__(self, lean=False, **kwargs):
        """Declare the parameters; with ``autostart``, configure and activate."""
        super().__init__(NODE_NAME, **kwargs)
        values = params.declare(self, TABLE)
        self._lean = lean
        self._server = None
        self._active = False
        self._inactive = 0                      # commands while inactive
        self._parameters_rejected = 0
        self.configure_error = None
        self.autostarting = False
        self._limiter = ChangeLimiter()
        self.realtime_subscriptions, self.realtime_info = [], []
        self.realtime_generation = 0
        self._entities = []
        self._markers_gate = RateGate()
        self.add_pre_set_parameters_callback(self._count_invalid)
        self.add_on_set_parameters_callback(self._on_set_parameters)
        self.add_post_set_parameters_callback(lambda changes: self._apply(self._values()))
        managed.refuse_unavailable(self)
        if values['autostart']:
            managed.autostart(self)

    # ------------------------------------------------------------------ lifecycle
    def on_configure(self, state):
        """Load and check the model and parameters, build the plant, create the topics."""
        values = self._values()
        try:
            problem = TABLE.check_all(values)
            if problem:
                raise ParameterError(problem)
            model = params.load_model(values['model_file'], TABLE['model_file'].allowed)
            try:
                server = PlantServer(model, values['initial_pose'], values)
            except ValueError as exc:
                raise ParameterError(f"parameter 'initial_pose' = {values['initial_pose']!r} "
                                     f'is invalid ({exc}); allowed: '
                                     f"{TABLE['initial_pose'].allowed}") from None
        except ParameterError as exc:
            return managed.configure_failed(self, exc)
        self.configure_error = None
        server.parameters_rejected = self._parameters_rejected
        server.losses_counted = self._lean
        self._server = server
        self._create_entities(values)
        self._apply(values)
        self.get_logger().info(
            f'simulating {model.parameters.source}: '
            f"{self.resolve_topic_name('actuator/command')} -> "
            f"{self.resolve_topic_name('joint_states')} (kp {values['drive.kp']:g}, "
            f"kd {values['drive.kd']:g}, feedforward {values['use_feedforward']})")
        return managed.SUCCESS

    def on_cleanup(self, state):
        """Destroy the topics and the plant (back to unconfigured)."""
        self._destroy_entities()
        self._server = None
        return managed.SUCCESS

    def on_shutdown(self, state):
        """Destroy everything; the process then ends with exit code 0."""
        self._active = False
        self._destroy_entities()
        self._server = None
        managed.end_process_soon(self)
        return managed.SUCCESS

    def _create_entities(self, values):
        qos = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=_QOS_DEPTH,
                         reliability=ReliabilityPolicy.RELIABLE)
        self._state_pub = self.create_publisher(JointState, 'joint_states', qos)
        self._pose_pub = self.create_publisher(PoseStamped, 'sim/platform_pose', qos)
        self._markers_pub = self.create_publisher(MarkerArray, 'sim/robot_markers', 10)
        self._diagnostics_pub = self.create_publisher(DiagnosticArray, '/diagnostics', 10)
        command_qos = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=COMMAND_DEPTH,
                                 reliability=ReliabilityPolicy.RELIABLE)
        # Taken raw (bytes) and read by msg_adapters.JointStateCommands; the joint state and
        # the pose are published as bytes (JointStateWriter, PoseStampedWriter).
        command_sub = self.create_subscription(
            JointState, 'actuator/command', self._on_command, command_qos,
            callback_group=lean_group() if self._lean else None, raw=True)
        # Commands lost on the way, from publication sequence gaps (the lean loop's infos).
        self._lost = SequenceGaps(command_sub.get_publisher_count,
                                  on_gap=self._on_commands_lost)
        self._reset_service = self.create_service(Trigger, '~/reset', self._on_reset)
        self._diagnostics_timer = self.create_timer(
            params.period_ns(values['diagnostics_rate']) / NS_PER_S,
            self._on_diagnostics_timer)
        self._markers = adapt_markers.new_robot_markers(values['base_frame'])
        self._entities = [('publisher', p) for p in (self._state_pub, self._pose_pub,
                                                     self._markers_pub, self._diagnostics_pub)]
        self._entities += [('subscription', command_sub), ('service', self._reset_service),
                           ('timer', self._diagnostics_timer)]
        self.realtime_subscriptions = [command_sub]
        self.realtime_info = [self._lost.take_info]
        self.realtime_generation += 1

    def _destroy_entities(self):
        self.realtime_subscriptions, self.realtime_info = [], []
        self.realtime_generation += 1
        for kind, entity in self._entities:
            getattr(self, f'destroy_{kind}')(entity)
        self._entities = []

    # ---------------------------------------------------------------- parameters
    def _values(self):
        return params.values(self, TABLE)

    def _check_change(self, changes):
        """Return the first problem of a run-time change as a whole (a message), or None."""
        return TABLE.check_all(params.proposed(self, TABLE, changes))

    def _count_invalid(self, changes):
        """Count a change that will be refused (here or by rclpy's declared ranges)."""
        if self._check_change(changes):
            self._parameters_rejected += 1
            if self._server is not None:
                self._server.parameters_rejected = self._parameters_rejected
        return changes

    def _on_set_parameters(self, changes):
        """Validate a run-time change as a whole; nothing is applied here."""
        problem = self._check_change(changes)
        if problem:
            self.get_logger().warn(f'parameter change rejected: {problem}')
            return SetParametersResult(successful=False, reason=problem)
        return SetParametersResult(successful=True)

    def _apply(self, values):
        """Take a validated parameter set into the plant (when configured)."""
        if self._server is None:
            return
        self._server.configure(values)
        self._joint_names = tuple(values['joint_names'])
        self._frame = values['base_frame']
        self._commands = adapt.JointStateCommands(self._joint_names)
        self._state_writer = adapt.JointStateWriter(self._joint_names)
        self._pose_writer = adapt.PoseStampedWriter(self._frame)
        for marker in self._markers.markers:
            marker.header.frame_id = self._frame
        self._diagnostics_timer.timer_period_ns = params.period_ns(values['diagnostics_rate'])
        self._diagnostics_timer.reset()
        self._markers_gate.configure(values['markers.rate'])
        self._markers_gate.changed()

    # ------------------------------------------------------------ the real-time path
    def _on_command(self, data):
        """Serve one serialized command (bytes): read, step the plant, publish (as bytes)."""
        start = time.perf_counter()
        if not self._active:
            self._inactive += 1
            return
        server = self._server
        try:
            command = self._commands.read(data)
        except ValueError as exc:
            out = server.unreadable(str(exc))
        else:
            out = server.command(command)
        if out.published:
            stamp = command.stamp               # (sec, nanosec): the command's, as sent
            self._state_pub.publish(self._state_writer.write(stamp, out.q, out.qd, out.effort))
            if self._pose_pub.get_subscription_count():     # ground truth: often unheard
                pose = out.pose
                writer = self._pose_writer
                self._pose_pub.publish(writer.write_platform(stamp, pose[PlantIndex.Z],
                                                             pose[PlantIndex.QUAT]))
            self._markers_gate.pending = True
        if out.log is not None:
            self._log(*out.log)
        if out.changed:
            self._level_changed()
        gate = self._markers_gate
        if gate.interval is not None and gate.take(time.monotonic()):
            self._publish_markers()
        server.step_time(time.perf_counter() - start)

    def _log(self, severity, text):
        # One call per severity: rclpy keys a throttled log by its call site and refuses
        # another severity there (ValueError), e.g. a divergence's error after a warning.
        if severity == 'error':
            self.get_logger().error(text, throttle_duration_sec=1.0)
        else:
            self.get_logger().warn(text, throttle_duration_sec=1.0)

    def _on_commands_lost(self, count):
        self._log('warn', f'{count} command(s) lost on the way (publication sequence gap)')
        if self._server.commands_lost(count):
            self._level_changed()

    def _on_reset(self, request, response):
        """~/reset: back to initial_pose at rest, the clock at the next command."""
        if self._server is None:
            response.success, response.message = False, 'not configured'
            return response
        self._server.reset()
        self.get_logger().info('reset to initial_pose (counters kept)')
        self._markers_gate.changed()
        self._publish_diagnostics()
        response.success, response.message = True, 'reset to initial_pose at rest'
        return response

    # --------------------------------------------------------------- diagnostics
    def _level_changed(self):
        """Publish the status now, unless too many changes went out this second."""
        self._markers_gate.changed()
        if self._limiter.allow(time.monotonic()):
            self._publish_diagnostics()

    def _on_diagnostics_timer(self):
        if self._markers_gate.take(time.monotonic()):       # the last change, if held
            self._publish_markers()
        self._publish_diagnostics()

    def _publish_diagnostics(self):
        server = self._server
        if server is None:
            return
        sub = self.realtime_subscriptions[0] if self.realtime_subscriptions else None
        level, message, values = server.status(
            inactive=self._inactive, lifecycle_state=managed.state_label(self),
            command_publishers=sub.get_publisher_count() if sub else 0,
            subscribers=[(key, pub.get_subscription_count()) for key, pub in (
                ('joint_states_subscribers', self._state_pub),
                ('sim_platform_pose_subscribers', self._pose_pub),
                ('sim_robot_markers_subscribers', self._markers_pub))],
            node=self.get_fully_qualified_name())
        status = adapt.plant_status(self.get_name(), level, message, values)
        self._diagnostics_pub.publish(
            adapt.diagnostic_array(self.get_clock().now().to_msg(), [status]))

    def _publish_markers(self):
        """sim/robot_markers: the simulated robot, when it moved or its level changed."""
        server = self._server
        if server is None or self._markers_pub.get_subscription_count() == 0:
            return                              # nobody looks: not even built
        z, qx, qy, qz, qw = server.pose()
        quat = (qx, qy, qz, qw)
        try:
            b, A = joint_centres(server.model, (0.0, 0.0, z), quat)
        except ValueError:                      # not a drawable pose (never at rest)
            return
        adapt_markers.fill_robot_markers(
            self._markers, b, A, quat, server.level,
            f'plant {LEVEL_NAMES[server.level]}: {server.reason}',
            self.get_clock().now().to_msg())
        self._markers_pub.publish(self._markers)


def main(args=None):
    """Run plant_node until Ctrl-C, SIGTERM, shutdown transition; 0, or 2 on bad parameters."""
    return run_node(NODE_NAME, lambda: PlantNode(lean=spinner_kind() == 'lean'),
                    lambda node: make_spinner(node, spinner_kind()).spin(), args,
                    fatal=(ParameterError,))


if __name__ == '__main__':
    sys.exit(main())
