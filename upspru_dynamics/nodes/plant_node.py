"""
plant_node: a simulated 3UPS-PRU with one servo drive per motor (doc/interface.md).

Subscribes ``actuator/command`` (JointState by name: q_cmd [m], qd_cmd [m/s],
feedforward motor torque [N m]); after each command publishes
``joint_states`` (the plant's q, qd and the new drive torque, stamped with
the command's stamp, the plant's time) and ``sim/platform_pose`` (ground
truth), and a status ``<node name>: plant`` on ``/diagnostics``
(``tracking_error``: max |q - q_cmd| [m] since the previous status;
``saturated``: commands after which a drive saturated; ``gaps``: command
intervals over ``max_hold``, integrated under the held torque, and
``longest_hold_ms``; ``clock_restarts``: jumps over ``max_gap``;
``commands_lost``: commands lost on the way to this node, from the
publication sequence numbers (lean loop only); the step times are of the
whole callback, since start). A gap, a restart or a loss sets WARN with
its reason: the plant never runs away silently. Time follows the command
stamps (deterministic): the callbacks translate (``msg_adapters``) and
delegate to ``simulation.ServoLoop``.
"""

import math
import sys
import time

from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PoseStamped
import msg_adapters as adapt
from rcl_interfaces.msg import SetParametersResult
from rclpy.node import Node
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState
from upspru_dynamics import PlatformState
from upspru_dynamics.core.simulation import Plant, PlantDiverged, ServoDrives, ServoLoop
from upspru_dynamics.logic.losses import SequenceGaps
from upspru_dynamics.logic.plant_node_parameters import LOOP_DEPTH, TABLE
from upspru_dynamics.nodes import node_parameters as params
from upspru_dynamics.nodes.dynamics_node import (
    diagnostics_period_ns, load_model, make_spinner, ParameterError, spinner_kind)
from upspru_dynamics.nodes.lean_spin import lean_group
from upspru_dynamics.nodes.process import run_node

NODE_NAME = 'plant_node'
OK, WARN, ERROR = 0, 1, 2
#: History depth of actuator/command: a backlog (a stall, a loaded machine) is served late
#: but in full (time follows the stamps), not dropped, up to this many commands.
COMMAND_DEPTH = LOOP_DEPTH
_QOS_DEPTH = 10


class StepTimes:
    """
    Distribution of step times [s] since start: a log histogram, O(1) per step, no allocation.

    ``BINS_PER_DECADE`` bins from 1 us to 10 s (resolution ~5 %); quantiles
    are bin centres.
    """

    BINS_PER_DECADE = 50
    LOW = 1e-6

    def __init__(self):
        self.counts = [0] * (7 * self.BINS_PER_DECADE)
        self.total = 0
        self._scale = self.BINS_PER_DECADE / math.log(10.0)

    def add(self, seconds):
        """Count one step of ``seconds``."""
        k = int(math.log(max(seconds, self.LOW) / self.LOW) * self._scale)
        self.counts[min(k, len(self.counts) - 1)] += 1
        self.total += 1

    def quantile(self, p):
        """Return the ``p``-quantile [s] (0 < p < 1), NaN before the first step."""
        if not self.total:
            return math.nan
        rank, seen = p * self.total, 0
        for k, count in enumerate(self.counts):
            seen += count
            if seen >= rank:
                return self.LOW * 10.0 ** ((k + 0.5) / self.BINS_PER_DECADE)
        return math.inf


class PlantNode(Node):
    """Simulated robot and drives; see the module docstring."""

    def __init__(self, lean=False, **kwargs):
        """Declare and validate the parameters, build the plant, create the topics."""
        super().__init__(NODE_NAME, **kwargs)
        values = params.declare(self, TABLE)
        self._model = load_model(values['model_file'])
        z, *quat = values['initial_pose']
        self._initial = PlatformState(position=(0.0, 0.0, z), orientation=quat)
        try:
            plant = Plant(self._model, self._initial)
        except ValueError as exc:
            raise ParameterError(f"parameter 'initial_pose' = {values['initial_pose']!r} is "
                                 f'invalid ({exc}); allowed: '
                                 f"{TABLE['initial_pose'].allowed}") from None
        self._loop = ServoLoop(plant, ServoDrives(self._model.transmission))
        self._origin = None                     # stamp [ns] of the clock's zero
        self._stamp = None                      # stamp [ns] of the plant's time
        self._received = self._ignored = self._saturated = self._diverged = 0
        self._restarts = 0
        self._parameters_rejected = 0
        self._tracking = 0.0                    # max |q - q_cmd| [m] since the last status
        self._level, self._reason = OK, 'waiting for the first command'
        self._times = StepTimes()
        self._pose = PoseStamped()
        self._apply(values)

        qos = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=_QOS_DEPTH,
                         reliability=ReliabilityPolicy.RELIABLE)
        self._state_pub = self.create_publisher(JointState, 'joint_states', qos)
        self._pose_pub = self.create_publisher(PoseStamped, 'sim/platform_pose', qos)
        self._diagnostics_pub = self.create_publisher(DiagnosticArray, '/diagnostics', 10)
        command_qos = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=COMMAND_DEPTH,
                                 reliability=ReliabilityPolicy.RELIABLE)
        self.realtime_subscriptions = [self.create_subscription(
            JointState, 'actuator/command', self._on_command, command_qos,
            callback_group=lean_group() if lean else None)]
        # Commands lost on the way, from publication sequence gaps (the lean loop's infos).
        self._lean = lean
        self._lost = SequenceGaps(self.realtime_subscriptions[0].get_publisher_count,
                                  on_gap=self._on_commands_lost)
        self.realtime_info = [self._lost.take_info]
        self._diagnostics_timer = self.create_timer(
            diagnostics_period_ns(values['diagnostics_rate']) / adapt.NS_PER_S,
            self._publish_diagnostics)
        self.add_pre_set_parameters_callback(self._count_invalid)
        self.add_on_set_parameters_callback(self._on_set_parameters)
        self.add_post_set_parameters_callback(lambda changes: self._apply(self._values()))
        self.get_logger().info(
            f'simulating {self._model.parameters.source}: '
            f"{self.resolve_topic_name('actuator/command')} -> "
            f"{self.resolve_topic_name('joint_states')} (kp {values['drive.kp']:g}, "
            f"kd {values['drive.kd']:g}, feedforward {values['use_feedforward']})")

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
        return changes

    def _on_set_parameters(self, changes):
        """Validate a run-time change as a whole; nothing is applied here."""
        problem = self._check_change(changes)
        if problem:
            self.get_logger().warn(f'parameter change rejected: {problem}')
            return SetParametersResult(successful=False, reason=problem)
        return SetParametersResult(successful=True)

    def _apply(self, values):
        """Take a validated parameter set into the loop."""
        self._loop.drives = ServoDrives(self._model.transmission, values['drive.kp'],
                                        values['drive.kd'], values['drive.torque_limit'])
        self._loop.max_gap = values['max_gap']
        self._loop.max_hold = values['max_hold']
        self._feedforward = values['use_feedforward']
        self._joint_names = tuple(values['joint_names'])
        self._frame = values['base_frame']
        self._joint_state = adapt.new_joint_state(self._joint_names)
        self._pose.header.frame_id = self._frame
        timer = getattr(self, '_diagnostics_timer', None)
        if timer is not None:
            timer.timer_period_ns = diagnostics_period_ns(values['diagnostics_rate'])
            timer.reset()

    # ------------------------------------------------------------ the real-time path
    def _on_command(self, msg):
        start = time.perf_counter()
        self._received += 1
        values = adapt.command_values(msg, self._joint_names)
        if isinstance(values, str):
            self._ignore(values)
            return
        stamp, q_cmd, qd_cmd, effort = values
        if self._origin is None:
            self._origin = stamp
        t = (stamp - self._origin) * 1e-9
        loop = self._loop
        reason = loop.check(t, q_cmd, qd_cmd, effort)
        if not self._feedforward:
            effort = [0.0, 0.0, 0.0, 0.0]
        if reason is not None:
            if 'before the plant time' in reason:
                reason = (f'stamp {stamp} ns is before the plant time {self._stamp} ns')
            self._ignore(reason)
            return
        try:
            q, qd, tau = loop.command(t, q_cmd, qd_cmd, effort)
        except PlantDiverged as exc:
            self._restart(f'plant diverged ({exc}) at stamp {stamp} ns: reset to initial_pose')
            return
        restarted = loop.restarts != self._restarts
        self._restarts = loop.restarts
        previous, self._stamp = self._stamp, stamp
        self._tracking = max(self._tracking, *(abs(a - b) for a, b in zip(q, q_cmd)))
        saturated = any(loop.saturated)
        self._saturated += saturated
        adapt.fill_joint_state(self._joint_state, msg.header.stamp, q, qd, tau)
        self._state_pub.publish(self._joint_state)
        y = loop.plant.y
        self._pose.header.stamp = msg.header.stamp
        adapt.fill_pose(self._pose, y[0], y[1:5])
        self._pose_pub.publish(self._pose)
        if restarted:
            self._warn(f'clock restarted: command stamp {stamp} ns is more than max_gap '
                       f'{loop.max_gap:g} s after the plant time {previous} ns (not integrated)')
        elif loop.hold > loop.max_hold:
            self._warn(f'command gap: {loop.hold * 1e3:.3f} ms since the previous command '
                       f'(> max_hold {loop.max_hold * 1e3:g} ms) integrated under the held '
                       'torque: commands missing upstream')
        else:
            self._set_level(WARN if saturated else OK,
                            'drive torque saturated' if saturated else 'ok')
        self._times.add(time.perf_counter() - start)

    def _warn(self, reason):
        self.get_logger().warn(reason, throttle_duration_sec=1.0)
        self._set_level(WARN, reason)

    def _on_commands_lost(self, count):
        self._warn(f'{count} command(s) lost on the way (publication sequence gap)')

    def _ignore(self, reason):
        self._ignored += 1
        self.get_logger().warn(f'command ignored: {reason}', throttle_duration_sec=1.0)
        self._set_level(WARN, f'command ignored: {reason}')

    def _restart(self, reason):
        """After a divergence: the plant back at initial_pose, the clock at the next command."""
        self._diverged += 1
        self._loop.plant.reset(self._initial)
        self._loop.time = None
        self._loop.torque = [0.0, 0.0, 0.0, 0.0]
        self.get_logger().error(reason, throttle_duration_sec=1.0)
        self._set_level(ERROR, reason)

    def _set_level(self, level, reason):
        changed = level != self._level
        self._level, self._reason = level, reason
        if changed:
            self._publish_diagnostics()

    # --------------------------------------------------------------- diagnostics
    def _publish_diagnostics(self):
        loop = self._loop
        stamp = self._stamp
        values = [
            ('time', 'none' if stamp is None else f'{stamp / adapt.NS_PER_S:.9f}'),
            ('commands_received', str(self._received)),
            ('commands_ignored', str(self._ignored)),
            ('steps', str(loop.steps)),
            ('tracking_error', f'{self._tracking:.6e}'),
            ('saturated', str(self._saturated)),
            ('reason', self._reason),
            ('clock_restarts', str(loop.restarts)),
            ('gaps', str(loop.gaps)),
            ('longest_hold_ms', f'{loop.longest_hold * 1e3:.3f}'),
            ('commands_lost', str(self._lost.lost) if self._lean
             else 'not counted (sequence numbers need the lean loop)'),
            ('diverged', str(self._diverged)),
            ('parameters_rejected', str(self._parameters_rejected)),
            ('step_time_median_ms', f'{self._times.quantile(0.5) * 1e3:.4f}'),
            ('step_time_p99_ms', f'{self._times.quantile(0.99) * 1e3:.4f}'),
            ('command_publishers', str(self.realtime_subscriptions[0].get_publisher_count())),
            ('joint_states_subscribers', str(self._state_pub.get_subscription_count())),
            ('sim_platform_pose_subscribers', str(self._pose_pub.get_subscription_count())),
            ('node', self.get_fully_qualified_name()),
        ]
        self._tracking = 0.0
        status = adapt.plant_status(self.get_name(), self._level, self._reason, values)
        self._diagnostics_pub.publish(
            adapt.diagnostic_array(self.get_clock().now().to_msg(), [status]))


def main(args=None):
    """Run plant_node until Ctrl-C, SIGTERM or external shutdown; 0, or 2 on bad parameters."""
    return run_node(NODE_NAME, lambda: PlantNode(lean=spinner_kind() == 'lean'),
                    lambda node: make_spinner(node, spinner_kind()).spin(), args,
                    fatal=(ParameterError,))


if __name__ == '__main__':
    sys.exit(main())
