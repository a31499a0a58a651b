"""
plant_node's decisions, without ROS (doc/interface.md, Node ``plant_node``): ``PlantServer``.

Beside ``serving.Server`` (dynamics_node's): the node translates a message
into a ``Command`` (``msg_adapters.JointStateCommands``: the serialized
command read as ``msg_adapters.command_values`` reads rclpy's; a message
that is no command raises ValueError, and the node hands its reason to
``PlantServer.unreadable``) and hands it to ``PlantServer.command``, which
runs ``simulation.ServoLoop`` and returns a ``PlantOutcome``: the joint
state to publish (with the measurement noise, if any), the plant's pose
(ground truth, never noisy), and whether the level changed. Here too:

- the levels and reasons: OK, WARN (a command ignored, a gap over
  ``max_hold``, a clock restart, commands lost upstream, a saturated
  drive), ERROR (the plant diverged: back to ``initial_pose``, its clock to
  the next command). ``message`` is the condition, one stable phrase per
  kind (``CONDITIONS``); the numbers are in ``reason`` and the counters;
- ``reset()``: back to ``initial_pose`` at rest, its clock to the next
  command, the counters kept;
- the commands' silences (``silence.CommandSilence``, ``stale_timeout``):
  ``arrived(now)`` before each command, ``check_stale(now)`` before each
  status; commands stopped while the plant was commanded are a WARN
  (``no commands``), now and in the status after a silence shorter than its
  period;
- ``StepTimes``: the histogram of the command callback's duration;
- ``status(level=, message=, reason=, inactive=, lifecycle_state=,
  command_publishers=, subscribers=, node=)`` (keyword-only): (level,
  message, key values) of the status ``<node name>: plant``; the node gives
  the level and texts to show (the worst since its last status) and the
  numbers it reads off its entities.

Noise (``noise.position`` [m], ``noise.velocity`` [m/s], ``noise.effort``
[N m], standard deviations, and ``noise.seed``) is Gaussian, drawn from a
``numpy.random.Generator`` seeded with the seed: the same seed and
commands give the same joint states. It is added to what is published on
``joint_states`` only: the plant's state, the drives and ``tracking_error``
use the true values.
"""

import math

import numpy as np

from .silence import CommandSilence
from .watchdog import ERROR, OK, WARN
from ..core.payload import Payload
from ..core.simulation import Plant, PlantDiverged, PlantIndex, ServoDrives, ServoLoop
from ..core.state import PlatformState
from ..core.units import NS_PER_S, S_PER_NS

#: The status ``message`` of each condition (stable: no numbers; those are in ``reason``).
CONDITIONS = {
    'waiting': 'waiting for the first command',
    'ok': 'ok',
    'saturated': 'drive torque saturated',
    'ignored': 'command ignored',
    'gap': 'command gap',
    'restarted': 'clock restarted',
    'lost': 'commands lost upstream',
    'stale': 'no commands',
    'diverged': 'plant diverged',
    'reset': 'reset to initial_pose',
}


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


def seconds_text(stamp):
    """Return a stamp [ns] (int) as seconds with 9 decimals, exactly (no float rounding)."""
    sec, nsec = divmod(abs(stamp), NS_PER_S)
    return f"{'-' if stamp < 0 else ''}{sec}.{nsec:09d}"


def initial_state(pose):
    """Return the PlatformState at rest of ``initial_pose`` [z, qx, qy, qz, qw]."""
    z, *quat = pose
    return PlatformState(position=(0.0, 0.0, z), orientation=quat)


class Command:
    """
    One actuator command as read from a message, in the order of ``joint_names``.

    ``stamp_ns``: its header.stamp [ns]; ``stamp``: the same as (sec,
    nanosec), as sent (echoed on joint_states); ``q``, ``qd``, ``effort``:
    lists of 4 floats, q_cmd [m], qd_cmd [m/s], feedforward motor torque [N m].
    """

    __slots__ = ('stamp_ns', 'stamp', 'q', 'qd', 'effort')

    def __init__(self, stamp_ns, stamp, q, qd, effort):
        self.stamp_ns, self.stamp = stamp_ns, stamp
        self.q, self.qd, self.effort = q, qd, effort

    def __repr__(self):
        return f'Command({self.stamp_ns} ns, q={self.q}, qd={self.qd}, effort={self.effort})'


class PlantOutcome:
    """
    What to publish after one command.

    ``published``: a joint state (and pose) to publish: ``q``, ``qd``,
    ``effort`` (4 floats each, noise included), ``pose`` (z, qx, qy, qz, qw:
    the plant's, no noise). ``changed``: the level changed (publish the
    status now). ``log``: (severity 'warn' / 'error', text) to log, or None.
    """

    __slots__ = ('published', 'q', 'qd', 'effort', 'pose', 'changed', 'log')

    def __init__(self, changed=False, log=None, q=None, qd=None, effort=None, pose=None):
        self.published = q is not None
        self.q, self.qd, self.effort, self.pose = q, qd, effort, pose
        self.changed = changed
        self.log = log


class PlantServer:
    """
    The simulated robot and its drives (``ServoLoop``), levels, counters and status.

    ``model``: the plant's RobotModel; ``initial_pose``: [z, qx, qy, qz, qw]
    (ValueError if the model refuses it). ``configure(values)`` takes the
    run-time parameters (a name -> value dict of plant_node's table).
    """

    def __init__(self, model, initial_pose, values=None):
        self.model = model
        self.carried = model.payload            # what the plant carries now
        self.initial = initial_state(initial_pose)
        self.loop = ServoLoop(Plant(model, self.initial), ServoDrives(model.transmission))
        self.origin = None                      # stamp [ns] of the clock's zero
        self.stamp = None                       # stamp [ns] of the plant's time
        self.received = self.ignored = self.saturated = self.diverged = 0
        self.parameters_rejected = 0
        self.resets = 0
        self.lost = 0                           # commands lost upstream (sequence gaps)
        self.losses_counted = False             # the node gives sequence numbers
        self.tracking = 0.0                     # max |q - q_cmd| [m] since the last status
        self.level, self.condition, self.reason = OK, 'waiting', CONDITIONS['waiting']
        self.times = StepTimes()
        self.silence = CommandSilence(math.inf)
        self.feedforward = True
        self.noise = (0.0, 0.0, 0.0)
        self.noise_seed = None
        self._rng = None
        self._restarts = 0
        if values is not None:
            self.configure(values)

    # ---------------------------------------------------------------- parameters
    def configure(self, values):
        """
        Take a validated parameter set (drives, gaps, feedforward, noise, payload).

        The payload (``payload.*``, on top of the model file's) takes effect at
        the next step; the platform's state is kept.
        """
        loop = self.loop
        if 'payload.mass' in values:
            carried = self.model.payload + Payload.of(
                values['payload.mass'], values['payload.com'], values['payload.inertia'])
            if carried != self.carried:
                self.carried = carried
                loop.plant.set_model(self.model.with_payload(carried))
        loop.drives = ServoDrives(self.model.transmission, values['drive.kp'],
                                  values['drive.kd'], values['drive.torque_limit'])
        loop.max_gap = values['max_gap']
        loop.max_hold = values['max_hold']
        self.silence.timeout = values.get('stale_timeout', math.inf)
        self.feedforward = bool(values['use_feedforward'])
        noise = tuple(float(values.get(f'noise.{k}', 0.0))
                      for k in ('position', 'velocity', 'effort'))
        seed = int(values.get('noise.seed', 0))
        if seed != self.noise_seed or self._rng is None:
            self._rng = np.random.default_rng(seed)
            self.noise_seed = seed
        self.noise = noise

    # ------------------------------------------------------------ the real-time path
    def command(self, command):
        """Serve one ``Command``; return a ``PlantOutcome``."""
        self.received += 1
        stamp, q_cmd, qd_cmd, effort = command.stamp_ns, command.q, command.qd, command.effort
        if self.origin is None:
            self.origin = stamp
        t = (stamp - self.origin) * S_PER_NS
        loop = self.loop
        if loop.before(t):      # said in nanoseconds, as the stamps were given
            return self.ignore(f'stamp {stamp} ns is before the plant time {self.stamp} ns')
        reason = loop.check(t, q_cmd, qd_cmd, effort)
        if reason is not None:
            return self.ignore(reason)
        if not self.feedforward:
            effort = [0.0, 0.0, 0.0, 0.0]
        try:
            q, qd, tau = loop.command(t, q_cmd, qd_cmd, effort)
        except PlantDiverged as exc:
            return self._diverged(f'plant diverged ({exc}) at stamp {stamp} ns: reset to '
                                  'initial_pose')
        restarted = loop.restarts != self._restarts
        self._restarts = loop.restarts
        previous, self.stamp = self.stamp, stamp
        error = max(abs(q[0] - q_cmd[0]), abs(q[1] - q_cmd[1]), abs(q[2] - q_cmd[2]),
                    abs(q[3] - q_cmd[3]))           # 4 each: ServoLoop.check
        if error > self.tracking:
            self.tracking = error
        saturated = any(loop.saturated)
        self.saturated += saturated
        log = None
        if restarted:
            text = (f'clock restarted: command stamp {stamp} ns is more than max_gap '
                    f'{loop.max_gap:g} s after the plant time {previous} ns (not integrated)')
            changed, log = self._set(WARN, 'restarted', text), ('warn', text)
        elif loop.hold > loop.max_hold:
            text = (f'command gap: {loop.hold * 1e3:.3f} ms since the previous command '
                    f'(> max_hold {loop.max_hold * 1e3:g} ms) integrated under the held '
                    'torque: commands missing upstream')
            changed, log = self._set(WARN, 'gap', text), ('warn', text)
        elif saturated:
            changed = self._set(WARN, 'saturated', CONDITIONS['saturated'])
        else:
            changed = self._set(OK, 'ok', CONDITIONS['ok'])
        y = loop.plant.y
        if self.noise != (0.0, 0.0, 0.0):
            q, qd, tau = self._noisy(q, qd, tau)
        return PlantOutcome(changed, log, q, qd, tau, y[PlantIndex.POSE])

    def arrived(self, now):
        """
        Note a command's arrival at ``now`` [s, monotonic], before serving it.

        After a silence longer than ``stale_timeout``: a WARN (``no commands``)
        that the command's own outcome then follows, and the text to log; else None.
        """
        silence = self.silence.arrived(now)
        if silence is None or self.level == ERROR:
            return None
        text = (f'no commands for {silence:.3f} s (over stale_timeout '
                f'{self.silence.timeout:g} s) before this one, while commanded: the loop '
                'upstream stopped')
        self._set(WARN, 'stale', text)
        return text

    def check_stale(self, now):
        """WARN (``no commands``) while none came for ``stale_timeout``; the text to log, once."""
        first = not self.silence.stale
        if not self.silence.check(now) or self.level == ERROR:
            return None
        self._set(WARN, 'stale', f'no commands for {now - self.silence.last:.3f} s (over '
                  f'stale_timeout {self.silence.timeout:g} s) while commanded: the loop '
                  'upstream stopped')
        return self.reason if first else None

    def _noisy(self, q, qd, tau):
        """Return q, qd, tau with Gaussian noise of the configured deviations (lists)."""
        n = self._rng.standard_normal(12).tolist()
        sp, sv, se = self.noise
        return ([a + sp * e for a, e in zip(q, n[0:4])],
                [a + sv * e for a, e in zip(qd, n[4:8])],
                [a + se * e for a, e in zip(tau, n[8:12])])

    def unreadable(self, reason):
        """Count a message received that is no command (``reason``: why): WARN; PlantOutcome."""
        self.received += 1
        return self.ignore(reason)

    def ignore(self, reason):
        """Count a command not taken (unreadable, before the plant time): WARN."""
        self.ignored += 1
        text = f'command ignored: {reason}'
        return PlantOutcome(self._set(WARN, 'ignored', text), ('warn', text))

    def commands_lost(self, count):
        """Count ``count`` commands lost on the way (sequence gaps): WARN; True on a change."""
        self.lost += count
        return self._set(WARN, 'lost', f'{count} command(s) lost on the way (publication '
                         'sequence gap)')

    def _diverged(self, reason):
        """After a divergence: the plant back at initial_pose, the clock at the next command."""
        self.diverged += 1
        self._rest()
        return PlantOutcome(self._set(ERROR, 'diverged', reason), ('error', reason))

    def _rest(self):
        self.loop.restart(self.initial)

    def reset(self):
        """Back to ``initial_pose`` at rest, the clock at the next command; counters kept."""
        self.resets += 1
        self._rest()
        return self._set(OK, 'reset', CONDITIONS['reset'])

    def step_time(self, seconds):
        """Count one command callback of ``seconds``."""
        self.times.add(seconds)

    def _set(self, level, condition, reason):
        changed = level != self.level
        self.level, self.condition, self.reason = level, condition, reason
        return changed

    # --------------------------------------------------------------- status
    @property
    def message(self):
        """Return the status message: the condition's stable phrase."""
        return CONDITIONS[self.condition]

    def pose(self):
        """Return the plant's pose now: (z, qx, qy, qz, qw)."""
        return self.loop.plant.y[PlantIndex.POSE]

    def key_values(self, reason=None):
        """(key, value string) pairs of the plant's own status; resets ``tracking_error``."""
        loop = self.loop
        stamp = self.stamp
        values = [
            ('time', 'none' if stamp is None else seconds_text(stamp)),
            ('commands_received', str(self.received)),
            ('commands_ignored', str(self.ignored)),
            ('steps', str(loop.steps)),
            ('tracking_error', f'{self.tracking:.6e}'),
            ('saturated', str(self.saturated)),
            ('reason', self.reason if reason is None else reason),
            ('clock_restarts', str(loop.restarts)),
            ('gaps', str(loop.gaps)),
            ('longest_hold_ms', f'{loop.longest_hold * 1e3:.3f}'),
            ('stale', str(self.silence.stale).lower()),
            ('silences', str(self.silence.silences)),
            ('longest_silence_ms', f'{self.silence.longest * 1e3:.1f}'),
            ('commands_lost', str(self.lost) if self.losses_counted
             else 'not counted (sequence numbers need the lean loop)'),
            ('diverged', str(self.diverged)),
            ('resets', str(self.resets)),
            ('parameters_rejected', str(self.parameters_rejected)),
            ('step_time_median_ms', f'{self.times.quantile(0.5) * 1e3:.4f}'),
            ('step_time_p99_ms', f'{self.times.quantile(0.99) * 1e3:.4f}'),
        ]
        self.tracking = 0.0
        return values

    def status(self, *, inactive, lifecycle_state, command_publishers, subscribers, node,
               level=None, message=None, reason=None):
        """
        Return (level, message, key values) of plant_node's status: the server's keys first.

        ``level``, ``message``, ``reason``: what the status shows (the worst
        level since the node's last status, ``status_rate.StatusGate``; None:
        the server's now). The node reads the rest off its entities:
        ``inactive`` (commands while not active), ``command_publishers`` (on
        actuator/command), ``subscribers`` ((status key, subscription count) of
        each output); ``lifecycle_state``, ``node`` (the full name): text.
        """
        values = self.key_values(reason)
        values += [('commands_inactive', str(inactive)), ('lifecycle_state', lifecycle_state),
                   ('command_publishers', str(command_publishers))]
        values += [(key, str(count)) for key, count in subscribers]
        values.append(('node', node))
        return (self.level if level is None else level,
                self.message if message is None else message, values)


__all__ = ['Command', 'CONDITIONS', 'initial_state', 'PlantOutcome', 'PlantServer',
           'seconds_text', 'StepTimes']
