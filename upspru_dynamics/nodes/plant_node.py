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

The lifecycle, the parameters, the status timer and the markers' rate are
``managed.ManagedNode``'s: ``configure`` loads the model and creates the
topics, ``activate`` serves, an inactive plant ignores and counts commands
(``commands_inactive``). Every decision is
``logic.plant_server.PlantServer``'s (time follows the command stamps: a
run is deterministic); the callbacks translate (``msg_adapters``),
publish and log.
"""

import sys
import time

from geometry_msgs.msg import PoseStamped
import msg_adapters as adapt
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState
from std_srvs.srv import Trigger
from upspru_dynamics.core.simulation import PlantIndex
from upspru_dynamics.logic.loop_wiring import LOOP_DEPTH
from upspru_dynamics.logic.losses import SequenceGaps
from upspru_dynamics.logic.plant_node_parameters import TABLE
from upspru_dynamics.logic.plant_server import PlantServer
from upspru_dynamics.logic.watchdog import LEVEL_NAMES
from upspru_dynamics.nodes import node_parameters as params
from upspru_dynamics.nodes.lean_spin import make_spinner, spinner_kind
from upspru_dynamics.nodes.managed import ManagedNode
from upspru_dynamics.nodes.node_parameters import ParameterError
from upspru_dynamics.nodes.process import run_node

NODE_NAME = 'plant_node'
#: History depth of actuator/command: a backlog (a stall, a loaded machine) is served late
#: but in full (time follows the stamps), not dropped, up to this many commands.
COMMAND_DEPTH = LOOP_DEPTH
#: History depth of joint_states and sim/platform_pose.
STATE_DEPTH = 10


class PlantNode(ManagedNode):
    """Simulated robot and drives; see the module docstring."""

    TABLE = TABLE
    MARKERS_TOPIC = 'sim/robot_markers'

    def __init__(self, lean=False, **kwargs):
        """Declare the parameters; with ``autostart``, configure and activate (``ManagedNode``)."""
        self._server = None
        super().__init__(NODE_NAME, lean, **kwargs)

    # ------------------------------------------------------------------ configure
    def _build(self, values):
        """Load the model and build the plant (ParameterError naming what is wrong)."""
        model = params.load_model(TABLE['model_file'], values['model_file'])
        try:
            server = PlantServer(model, values['initial_pose'], values)
        except ValueError as exc:
            raise params.invalid(TABLE['initial_pose'], values['initial_pose'], exc) from None
        server.losses_counted = self.lean
        self._server = server

    def _release(self):
        self._server = None

    def _create(self, values):
        """Create the topics and the ~/reset service (the configure transition)."""
        qos = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=STATE_DEPTH,
                         reliability=ReliabilityPolicy.RELIABLE)
        self._state_pub = self.create_publisher(JointState, 'joint_states', qos)
        self._pose_pub = self.create_publisher(PoseStamped, 'sim/platform_pose', qos)
        command_qos = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=COMMAND_DEPTH,
                                 reliability=ReliabilityPolicy.RELIABLE)
        # Taken raw (bytes) and read by msg_adapters.JointStateCommands; the joint state and
        # the pose are published as bytes (JointStateWriter, PoseStampedWriter).
        command_sub = self.create_subscription(
            JointState, 'actuator/command', self._on_command, command_qos,
            callback_group=self.realtime_group(), raw=True)
        # Commands lost on the way, from publication sequence gaps (the lean loop's infos).
        lost = SequenceGaps(command_sub.get_publisher_count, on_gap=self._on_commands_lost)
        self.realtime.add(command_sub, lost.take_info)
        self.create_service(Trigger, '~/reset', self._on_reset)
        self.get_logger().info(
            f'simulating {self._server.model.parameters.source}: '
            f"{self.resolve_topic_name('actuator/command')} -> "
            f"{self.resolve_topic_name('joint_states')} (kp {values['drive.kp']:g}, "
            f"kd {values['drive.kd']:g}, feedforward {values['use_feedforward']})")

    def _apply(self, values):
        """Take a validated parameter set into the plant."""
        self._server.configure(values)
        joint_names = tuple(values['joint_names'])
        self._commands = adapt.JointStateCommands(joint_names)
        self._state_writer = adapt.JointStateWriter(joint_names)
        self._pose_writer = adapt.PoseStampedWriter(values['base_frame'])
        self.markers_gate.changed()

    # ------------------------------------------------------------ the real-time path
    def _on_command(self, data):
        """Serve one serialized command (bytes): read, step the plant, publish (as bytes)."""
        start = time.perf_counter()
        if not self._active:
            self._inactive += 1
            return
        server = self._server
        starved = server.arrived(time.monotonic())
        if starved is not None:                 # commands had stopped: said, then served
            self._log('warn', starved)
            self.level_changed()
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
            self.markers_gate.pending = True
        if out.log is not None:
            self._log(*out.log)
        if out.changed:
            self.level_changed()
        self.markers_due()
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
            self.level_changed()

    def _on_reset(self, request, response):
        """~/reset: back to initial_pose at rest, the clock at the next command."""
        if self._server is None:
            response.success, response.message = False, 'not configured'
            return response
        self._server.reset()
        self.get_logger().info('reset to initial_pose (counters kept)')
        self.markers_gate.changed()
        self.publish_status()
        response.success, response.message = True, 'reset to initial_pose at rest'
        return response

    def on_activate(self, state):
        """Serve; a silence of the commands counts from the first one now."""
        self._server.silence.forget()
        return super().on_activate(state)

    # --------------------------------------------------------------- status, markers
    def _tick(self):
        """Before each periodic status: WARN while no command comes (the status shows it)."""
        starved = self._server.check_stale(time.monotonic()) if self._active else None
        if starved is not None:
            self._log('warn', starved)

    def _level(self):
        server = self._server
        return server.level, (server.message, server.reason)

    def _status(self, level, texts):
        """Build the plant's status showing ``level``, its message and reason (``texts``)."""
        server = self._server
        server.parameters_rejected = self.parameters_rejected
        subs = self.realtime.subscriptions
        level, message, values = server.status(
            level=level, message=texts[0], reason=texts[1], inactive=self._inactive,
            lifecycle_state=self.state_label(),
            command_publishers=subs[0].get_publisher_count() if subs else 0,
            subscribers=[(key, pub.get_subscription_count()) for key, pub in (
                ('joint_states_subscribers', self._state_pub),
                ('sim_platform_pose_subscribers', self._pose_pub),
                ('sim_robot_markers_subscribers', self._markers_pub))],
            node=self.get_fully_qualified_name())
        return adapt.plant_status(self.get_name(), level, message, values)

    def _drawn(self):
        """Draw the simulated robot now, coloured by its level."""
        server = self._server
        z, qx, qy, qz, qw = server.pose()
        return (server.model, (0.0, 0.0, z), (qx, qy, qz, qw), server.level,
                f'plant {LEVEL_NAMES[server.level]}: {server.reason}')


def main(args=None):
    """Run plant_node until Ctrl-C, SIGTERM, shutdown transition; 0, or 2 on bad parameters."""
    return run_node(NODE_NAME, lambda: PlantNode(lean=spinner_kind() == 'lean'),
                    lambda node: make_spinner(node, spinner_kind()).spin(), args,
                    fatal=(ParameterError,))


if __name__ == '__main__':
    sys.exit(main())
