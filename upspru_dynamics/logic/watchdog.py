"""
Singularity watchdog of dynamics_node: pure logic, no ROS (doc/interface.md, Node `dynamics_node`).

Levels (the values of diagnostic_msgs/DiagnosticStatus): ``OK`` 0, ``WARN`` 1,
``ERROR`` 2. The level applies to the setpoint just judged; stale input and
sync drops raise it between setpoints. Thresholds are on the inverse
condition number of the normalised Jacobian (doc/model.md §4, in [0, 1]); joint
values and margins in m; torques in N m; times in s (a monotonic clock).

A setpoint goes through ``screen`` (the node's own input tolerances, before
the core), then either ``reject`` (ERROR, no torque) or ``judge`` (the
solved result: ERROR, WARN or OK). ERROR from the singularity latches until
the inverse condition is back above ``error_threshold * (1 + hysteresis)``.
"""

from dataclasses import dataclass, field, fields, replace
import math

import numpy as np

from .dynamics_node_parameters import DEFAULTS
from ..core.state import Column, field_of_column

OK, WARN, ERROR = 0, 1, 2
LEVEL_NAMES = {OK: 'OK', WARN: 'WARN', ERROR: 'ERROR'}

_QUAT = Column.ORIENTATION
#: (column, label) of the x/y components a setpoint carries and the mechanism cannot
#: have (m, m/s, m/s^2); the jerk columns are never set by a setpoint (they stay 0).
_PLANAR = ((Column.X, 'position.x'), (Column.Y, 'position.y'),
           (Column.VX, 'linear_velocity.x'), (Column.VY, 'linear_velocity.y'),
           (Column.AX, 'linear_acceleration.x'), (Column.AY, 'linear_acceleration.y'))


@dataclass(frozen=True)
class WatchdogConfig:
    """
    Thresholds of the watchdog: the node's parameters of the same names.

    Their defaults and meaning are the parameter table's
    (``dynamics_node_parameters``; ``watchdog.*`` for the first four).
    """

    warn_threshold: float = DEFAULTS['watchdog.warn_threshold']
    error_threshold: float = DEFAULTS['watchdog.error_threshold']   # latched
    hysteresis: float = DEFAULTS['watchdog.hysteresis']
    joint_margin: float = DEFAULTS['watchdog.joint_margin']
    stale_timeout: float = DEFAULTS['stale_timeout']
    effort_limit: float = DEFAULTS['effort_limit']
    position_tolerance: float = DEFAULTS['position_tolerance']
    quaternion_tolerance: float = DEFAULTS['quaternion_tolerance']
    joint_limits: np.ndarray = field(   # (4, 2) [m] min and max of q0..q3
        default_factory=lambda: np.array([[0.32, 0.58]] * 4))

    @classmethod
    def from_parameters(cls, values, joint_limits):
        """Build it from a node's parameter values (name -> value) and the model's limits."""
        names = [f.name for f in fields(cls) if f.name != 'joint_limits']
        return cls(joint_limits=joint_limits, **{
            name: values['watchdog.' + name if 'watchdog.' + name in values else name]
            for name in names})

    @property
    def clear_threshold(self):
        """Inverse condition above which a singularity ERROR clears."""
        return self.error_threshold * (1.0 + self.hysteresis)


def _floats(values):
    """Return a list of floats of (4,) ``values`` (an array or a sequence)."""
    return np.asarray(values, dtype=float).tolist()


class Watchdog:
    """
    Judges setpoints and holds the status the node publishes.

    Counters: ``setpoints_received`` (complete setpoints judged),
    ``commands_published``, ``setpoints_rejected`` (ERROR),
    ``setpoints_dropped`` (partial sets dropped by synchronisation),
    ``setpoints_lost`` (setpoints lost between publisher and node),
    ``trajectories_converted``, ``trajectories_rejected`` (whole trajectories,
    see ``trajectory``). Measured state (``measured``): the last measured
    pose's inverse condition and the tracking error; a problem with it is a
    WARN note on every setpoint until a good measured state clears it.
    """

    def __init__(self, config=None):
        self.config = config or WatchdogConfig()
        self.level = OK
        self.reason = 'no setpoint yet'
        self.inverse_condition = math.nan
        self.det_jacobian = math.nan
        self.q_min = math.nan
        self.q_max = math.nan
        self.singular_latched = False
        self.stale = False
        self.setpoints_received = 0
        self.commands_published = 0
        self.setpoints_rejected = 0
        self.setpoints_dropped = 0
        self.setpoints_lost = 0
        self.trajectories_converted = 0
        self.trajectories_rejected = 0
        self.measured_inverse_condition = math.nan
        self.tracking_error = math.nan
        self.measured_problem = None
        self._drops_pending = 0
        self._lost_pending = 0
        self._last_setpoint_time = None
        self._flowing = False
        self._lower = self._upper = None
        self.configure(self.config)

    def configure(self, config=None, **changes):
        """Replace the thresholds (a run-time parameter change); counters and latch stay."""
        config = replace(config or self.config, **changes)
        limits = np.asarray(config.joint_limits, dtype=float)
        self.config = config
        self._lower = limits[:, 0].tolist()
        self._upper = limits[:, 1].tolist()

    # ---------------------------------------------------------------- setpoints
    def screen(self, data):
        """
        Check a raw state row (31,) against the node's tolerances; fix it in place.

        Returns None if acceptable (then the quaternion is normalised and the
        tolerated x/y offsets are zeroed), else the reason it is rejected.
        """
        values = data.tolist()          # plain floats: cheaper than numpy on a few values
        if not all(map(math.isfinite, values)):
            col = next(c for c, v in enumerate(values) if not math.isfinite(v))
            return f'non-finite input: {field_of_column(col)} = {values[col]}'
        cfg = self.config
        tolerance = cfg.position_tolerance
        for col, label in _PLANAR:
            value = values[col]
            if value:
                if abs(value) > tolerance:
                    return (f'{label} = {value:.6g} off zero by more than '
                            f'position_tolerance {tolerance:g}: the platform cannot '
                            'move in x or y')
                data[col] = 0.0
        qx, qy, qz, qw = values[_QUAT]
        norm = math.sqrt(qx * qx + qy * qy + qz * qz + qw * qw)
        if not abs(norm - 1.0) <= cfg.quaternion_tolerance:
            return (f'orientation quaternion norm {norm:.9g} off 1 by more than '
                    f'quaternion_tolerance {cfg.quaternion_tolerance:g}')
        if norm != 1.0:
            data[_QUAT] /= norm
        return None

    def reject(self, reason, now=None, det_jacobian=math.nan, inverse_condition=math.nan):
        """
        Set ERROR for the setpoint just received (no torque). True on a level change.

        Give the pose's singularity measures when known: a singular pose latches.
        """
        self._arrived(now)
        self.setpoints_rejected += 1
        self.det_jacobian = float(det_jacobian)
        self.inverse_condition = float(inverse_condition)
        self.q_min = self.q_max = math.nan
        if inverse_condition < self.config.error_threshold:
            self.singular_latched = True
        return self._set(ERROR, reason)

    def judge(self, q, qd, tau, det_jacobian, inverse_condition, now=None, notes=()):
        """
        Level of a solved setpoint: q (4,) [m], qd (4,) [m/s], motor torques tau (4,) [N m].

        Each of the three a list of floats (the fast case) or an array.
        ``notes`` are WARN reasons from outside (e.g. a twist counted as zero).
        Returns True when the level changed. Commands may flow unless ERROR.
        """
        self._arrived(now)
        cfg = self.config
        icond = float(inverse_condition)
        if type(q) is not list:         # plain floats: cheaper than numpy on 4 values
            q, qd, tau = _floats(q), _floats(qd), _floats(tau)
        self.det_jacobian = float(det_jacobian)
        self.inverse_condition = icond
        self.q_min = min(q)
        self.q_max = max(q)
        if icond < cfg.error_threshold:
            self.singular_latched = True
        elif self.singular_latched and icond > cfg.clear_threshold:
            self.singular_latched = False
        error = None
        lower, upper = self._lower, self._upper
        if not (all(map(math.isfinite, q)) and all(map(math.isfinite, qd))
                and all(map(math.isfinite, tau)) and math.isfinite(icond)):
            error = 'non-finite result'
        elif self.singular_latched:
            error = (f'singular: inverse condition {icond:.4g} below error_threshold '
                     f'{cfg.error_threshold:g}' if icond < cfg.error_threshold else
                     f'singular (hysteresis): inverse condition {icond:.4g} not yet above '
                     f'{cfg.clear_threshold:.4g}')
        else:
            for i in range(4):
                if not lower[i] <= q[i] <= upper[i]:
                    error = (f'joint {i} q = {q[i]:.6g} m outside its limits '
                             f'[{lower[i]:g}, {upper[i]:g}]')
                    break
            else:
                peak = max(map(abs, tau))
                if peak > cfg.effort_limit:
                    i = [abs(t) for t in tau].index(peak)
                    error = (f'motor torque {i} = {tau[i]:.6g} N m above effort_limit '
                             f'{cfg.effort_limit:g}')
        if error is not None:
            self.setpoints_rejected += 1
            return self._set(ERROR, error)
        margins = [min(q[i] - lower[i], upper[i] - q[i]) for i in range(4)]
        closest = min(margins)
        if not (notes or icond < cfg.warn_threshold or closest <= cfg.joint_margin
                or self._drops_pending or self._lost_pending or self.measured_problem):
            return self._set(OK, 'OK')
        warnings = list(notes)
        if self.measured_problem:
            warnings.append(self.measured_problem)
        if icond < cfg.warn_threshold:
            warnings.append(f'near singular: inverse condition {icond:.4g} below '
                            f'warn_threshold {cfg.warn_threshold:g}')
        if closest <= cfg.joint_margin:
            i = margins.index(closest)
            warnings.append(f'joint {i} q = {q[i]:.6g} m within joint_margin '
                            f'{cfg.joint_margin:g} of its limits')
        if self._drops_pending:
            warnings.append(f'{self._drops_pending} partial setpoint(s) dropped by sync')
            self._drops_pending = 0
        if self._lost_pending:
            warnings.append(self._lost_reason())
            self._lost_pending = 0
        return self._set(WARN, '; '.join(warnings))

    def published(self):
        """Count a published command (commands are flowing)."""
        self.commands_published += 1
        self._flowing = True

    # --------------------------------------------------- trajectories, measured state
    def trajectory(self, error=None, warning=None):
        """
        Status of a whole trajectory just judged: ERROR (``error``), WARN or OK.

        Not a setpoint: the setpoint counters, the singularity latch and the
        stale timer stay. True on a level change.
        """
        if error is not None:
            self.trajectories_rejected += 1
            return self._set(ERROR, f'trajectory rejected: {error}')
        self.trajectories_converted += 1
        if warning is not None:
            return self._set(WARN, f'trajectory converted: {warning}')
        return self._set(OK, 'OK')

    def measured_pose(self, inverse_condition, tracking_error=math.nan):
        """Take a measured pose's measures: a WARN problem while it is below warn_threshold."""
        warn = self.config.warn_threshold
        problem = None if inverse_condition >= warn else (
            f'measured pose near singular: inverse condition {inverse_condition:.4g} below '
            f'warn_threshold {warn:g}')
        return self.measured(problem, inverse_condition, tracking_error)

    def measured(self, problem=None, inverse_condition=math.nan, tracking_error=math.nan):
        """
        Take a measured state: its measures, or ``problem`` (a WARN reason; None: fine).

        The problem shows at once if the level is OK, and as a WARN note with
        every setpoint while it lasts. True on a level change.
        """
        if problem is None and self.measured_problem is None:
            self.measured_inverse_condition = float(inverse_condition)
            self.tracking_error = float(tracking_error)
            return False
        previous, self.measured_problem = self.measured_problem, problem
        if problem is None:
            self.measured_inverse_condition = float(inverse_condition)
            self.tracking_error = float(tracking_error)
            if self.level == WARN and self.reason == previous:
                return self._set(OK, 'OK')
            return False
        if inverse_condition == inverse_condition:      # a pose was found
            self.measured_inverse_condition = float(inverse_condition)
            self.tracking_error = float(tracking_error)
        if self.level == OK or (self.level == WARN and self.reason == previous):
            return self._set(WARN, problem)
        return False

    # ------------------------------------------------------ between setpoints
    def dropped(self, count=1):
        """Partial sets dropped by synchronisation: WARN now if OK. True on a level change."""
        self.setpoints_dropped += count
        self._drops_pending += count
        if self.level == OK:
            return self._set(WARN, f'{self._drops_pending} partial setpoint(s) dropped by sync')
        return False

    def lost(self, count):
        """Setpoints lost on the way to the node: WARN now if OK. True on a level change."""
        self.setpoints_lost += count
        self._lost_pending += count
        if self.level == OK:
            return self._set(WARN, self._lost_reason())
        return False

    def late(self, reason):
        """Take a set refused as too old (``reason``: why): WARN now if OK; True on a change."""
        if self.level == OK:
            return self._set(WARN, reason)
        return False

    def _lost_reason(self):
        return (f'{self._lost_pending} setpoint(s) lost between publisher and node '
                '(publication sequence gaps)')

    def check_stale(self, now):
        """WARN if no setpoint for ``stale_timeout`` while commands flowed; True on change."""
        if (self._flowing and self._last_setpoint_time is not None
                and now - self._last_setpoint_time > self.config.stale_timeout):
            self._flowing = False
            self.stale = True
            age = now - self._last_setpoint_time
            reason = (f'stale input: no setpoint for {age:.3f} s '
                      f'(stale_timeout {self.config.stale_timeout:g} s)')
            if self.level == ERROR:
                reason += '; last setpoint: ' + self.reason
            return self._set(max(self.level, WARN), reason)
        return False

    # ------------------------------------------------------------------ status
    def key_values(self, reason=None):
        """(key, value string) pairs of the status, the keys of doc/interface.md first."""
        return [
            ('inverse_condition', f'{self.inverse_condition:.6g}'),
            ('det_jacobian', f'{self.det_jacobian:.6g}'),
            ('q_min', f'{self.q_min:.6g}'),
            ('q_max', f'{self.q_max:.6g}'),
            ('reason', self.reason if reason is None else reason),
            ('setpoints_received', str(self.setpoints_received)),
            ('commands_published', str(self.commands_published)),
            ('setpoints_rejected', str(self.setpoints_rejected)),
            ('setpoints_dropped', str(self.setpoints_dropped)),
            ('setpoints_lost', str(self.setpoints_lost)),
            ('singular_latched', str(self.singular_latched).lower()),
            ('stale', str(self.stale).lower()),
            ('trajectories_converted', str(self.trajectories_converted)),
            ('trajectories_rejected', str(self.trajectories_rejected)),
            ('measured_inverse_condition', f'{self.measured_inverse_condition:.6g}'),
            ('tracking_error', f'{self.tracking_error:.6g}'),
            ('measured_problem', self.measured_problem or ''),
        ]

    def _arrived(self, now):
        self.setpoints_received += 1
        self.stale = False
        if now is not None:
            self._last_setpoint_time = now

    def _set(self, level, reason):
        changed = level != self.level
        self.level = level
        self.reason = reason
        return changed


__all__ = ['ERROR', 'LEVEL_NAMES', 'OK', 'WARN', 'Watchdog', 'WatchdogConfig']
