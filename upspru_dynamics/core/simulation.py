"""
Closed loop in the core (doc/model.md §9, doc/interface.md ``simulate``): plant, drives, loop.

- ``Plant``: a ``RobotModel`` (possibly not the controller's) integrated
  by classical 4th-order Runge-Kutta on y = (z, quaternion, v_z, w) under
  motor torques held over the step; xdd from ``forward.task_acceleration``
  (well defined even where J is singular: the bodies' inertia is positive
  definite), the quaternion following qdot = (w, 0) * q / 2 and
  renormalised after every step. Steps of at most ``max_step`` [s].
- ``ServoDrives``: one drive per motor, cyclic synchronous position with
  torque feedforward, tau = clamp(tau_ff + KP (G q_cmd - G q) + KD (G qd_cmd
  - G qd), +-T) on the motor angle.
- ``ServoLoop``: the time rule shared by ``simulate`` and ``plant_node``:
  a command stamped t advances the plant from its time to t under the held
  torque, then the drives take the new command at the plant's q, qd at t.
- ``simulate``: a setpoint motion through the controller model (q_ref,
  qd_ref, tau_ff) and the loop, one command per row.

Pure numpy and floats; no ROS.
"""

import math

import numpy as np

from .forward import task_acceleration
from .kinematics import Pose
from .state import Column, PlatformState, WIDTH

#: Default drive gains on the motor angle: stable at 1 kHz on the packaged robot (doc/model.md §9).
KP = 0.09           # [N m / rad]
KD = 6.6e-4         # [N m s / rad]
#: Default torque limit of a drive [N m].
TORQUE_LIMIT = 1.0
#: Default largest integration step [s] (one step per sample at 1 kHz).
MAX_STEP = 1e-3
#: Default longest command interval [s] the drives are meant to hold a torque over: the
#: gains are tuned for 1 kHz; a longer interval (commands missing) is integrated but counted.
MAX_HOLD = 1.5e-3
#: |q - q_ref| [m] beyond which ``simulate`` reports the loop as diverged.
DIVERGENCE_ERROR = 0.05
#: Most RK4 steps ``simulate`` takes over a motion (``integration_steps``): about 40 minutes.
MAX_STEPS = 10_000_000
#: Columns of the plant state y: z, quaternion (x, y, z, w), v_z, angular velocity.
PLANT_COLUMNS = (Column.Z, Column.QX, Column.QY, Column.QZ, Column.QW, Column.VZ,
                 Column.WX, Column.WY, Column.WZ)


class PlantIndex:
    """Where each quantity sits in the plant state y (9 floats): read y by these names."""

    Z = 0                       # height of A0 [m]
    QUAT = slice(1, 5)          # orientation (x, y, z, w)
    POSE = slice(0, 5)          # z and the orientation
    VZ = 5                      # [m/s]
    OMEGA = slice(6, 9)         # angular velocity in {B} [rad/s]


class PlantDiverged(ValueError):
    """The plant's state left the finite numbers (or the loop its error bound)."""


class Plant:
    """
    A simulated 3UPS-PRU: pose and twist of a ``RobotModel`` integrated under held torques.

    ``state``: a ``PlatformState`` (one) whose pose, twist and external
    wrench are taken (its accelerations are ignored; the wrench acts until
    ``set_wrench``). ``max_step`` [s]: the largest RK4 step.
    """

    __slots__ = ('model', 'max_step', 'y', 'wrench', '_geo')

    def __init__(self, model, state, max_step=MAX_STEP):
        if not (isinstance(max_step, (int, float)) and math.isfinite(max_step) and max_step > 0):
            raise ValueError(f'max_step must be a positive number of seconds, got {max_step!r}')
        self.model = model
        self.max_step = float(max_step)
        self._geo = model.geometry
        self.reset(state)

    def reset(self, state):
        """Take the pose, twist and external wrench of ``state`` (validated as ``solve`` does)."""
        data = state.data
        if data.ndim != 1:
            raise ValueError('Plant takes one state, not a batch')
        values = data.tolist()
        self.model.checks.one(values, data)
        y = [values[c] for c in PLANT_COLUMNS]
        qx, qy, qz, qw = y[PlantIndex.QUAT]
        k = 1.0 / math.sqrt(qx * qx + qy * qy + qz * qz + qw * qw)
        y[PlantIndex.QUAT] = [qx * k, qy * k, qz * k, qw * k]
        self.y = y
        self.set_wrench(values[Column.FX:Column.FZ + 1], values[Column.MX:Column.MZ + 1])

    def set_model(self, model):
        """Integrate with ``model`` from the next step on (a payload put on or taken off)."""
        self.model = model
        self._geo = model.geometry

    def set_wrench(self, force, moment):
        """External force [N] and moment [N m] at the platform COM, held from now on."""
        force, moment = tuple(map(float, force)), tuple(map(float, moment))
        if not all(map(math.isfinite, force + moment)):
            raise ValueError('external wrench must be finite')
        self.wrench = (force, moment) if any(force + moment) else None

    @property
    def state(self):
        """Pose and twist of the plant as a ``PlatformState`` (accelerations zero)."""
        data = np.zeros(WIDTH)
        data[list(PLANT_COLUMNS)] = self.y
        return PlatformState.from_array(data)

    def joints(self):
        """(q, qd): the actuators' positions [m] and rates [m/s] (4 floats each)."""
        z, qx, qy, qz, qw, vz, wx, wy, wz = self.y
        l1, l2, l3 = Pose(self._geo, z, (qx, qy, qz, qw)).limbs
        return ((z, l1.q, l2.q, l3.q),
                (vz, l1.s[2] * vz + l1.c[0] * wx + l1.c[1] * wy + l1.c[2] * wz,
                 l2.s[2] * vz + l2.c[0] * wx + l2.c[1] * wy + l2.c[2] * wz,
                 l3.s[2] * vz + l3.c[0] * wx + l3.c[1] * wy + l3.c[2] * wz))

    def rate(self, y, tau):
        """dy/dt at y (9 floats) under motor torques tau (4 floats) [N m]."""
        z, qx, qy, qz, qw, vz, wx, wy, wz = y
        k = 1.0 / math.sqrt(qx * qx + qy * qy + qz * qz + qw * qw)
        pose = Pose(self._geo, z, (qx * k, qy * k, qz * k, qw * k))
        az, ax, ay, azz = task_acceleration(self._geo, pose, vz, (wx, wy, wz), tau, self.wrench)
        return (vz, 0.5 * (qw * wx + wy * qz - wz * qy), 0.5 * (qw * wy + wz * qx - wx * qz),
                0.5 * (qw * wz + wx * qy - wy * qx), -0.5 * (wx * qx + wy * qy + wz * qz),
                az, ax, ay, azz)

    def advance(self, tau, duration):
        """
        Integrate ``duration`` [s] under motor torques ``tau`` (4) [N m] held constant.

        RK4 in ceil(duration / max_step) equal steps; the quaternion is
        renormalised after each. Raises ``PlantDiverged`` on a non-finite state
        (or a stage the dynamics cannot be evaluated at, e.g. a zero quaternion).
        """
        if duration <= 0.0:
            return
        steps = max(1, math.ceil(duration / self.max_step - 1e-9))
        h = duration / steps
        half, sixth = 0.5 * h, h / 6.0
        y = self.y
        rate = self.rate
        for _ in range(steps):
            try:
                k1 = rate(y, tau)
                k2 = rate([a + half * b for a, b in zip(y, k1)], tau)
                k3 = rate([a + half * b for a, b in zip(y, k2)], tau)
                k4 = rate([a + h * b for a, b in zip(y, k3)], tau)
            except (ArithmeticError, ValueError) as exc:
                # A stage of a wild state (e.g. a zero quaternion between renormalisations):
                # diverged, as a non-finite state is, not an error that ends the caller.
                raise PlantDiverged(f'plant state left the physical states ({exc})') from None
            y = [a + sixth * (b + 2.0 * (c + d) + e) for a, b, c, d, e in zip(y, k1, k2, k3, k4)]
            z, qx, qy, qz, qw, vz, wx, wy, wz = y
            n = math.sqrt(qx * qx + qy * qy + qz * qz + qw * qw)
            if not (math.isfinite(sum(y)) and n > 0.0):
                raise PlantDiverged('plant state is no longer finite')
            y = [z, qx / n, qy / n, qz / n, qw / n, vz, wx, wy, wz]
        self.y = y


class ServoDrives:
    """
    Four servo drives: position on the motor angle with torque feedforward, saturated.

    tau = clamp(tau_ff + kp (G q_cmd - G q) + kd (G qd_cmd - G qd), +-torque_limit);
    ``kp`` [N m/rad], ``kd`` [N m s/rad], ``torque_limit`` [N m], G [rad/m].
    """

    __slots__ = ('transmission', 'kp', 'kd', 'torque_limit', '_kp_g', '_kd_g')

    def __init__(self, transmission, kp=KP, kd=KD, torque_limit=TORQUE_LIMIT):
        for name, value, low in (('kp', kp, 0.0), ('kd', kd, 0.0)):
            if not (math.isfinite(value) and value >= low):
                raise ValueError(f'drive gain {name} must be finite and >= 0, got {value!r}')
        if not (math.isfinite(torque_limit) and torque_limit > 0):
            raise ValueError(f'drive torque_limit must be finite and > 0, got {torque_limit!r}')
        self.transmission = float(transmission)
        self.kp, self.kd, self.torque_limit = float(kp), float(kd), float(torque_limit)
        self._kp_g, self._kd_g = self.kp * self.transmission, self.kd * self.transmission

    def torque(self, q_cmd, qd_cmd, tau_ff, q, qd):
        """(tau (4 floats) [N m], saturated (4 bools)) for commands and the measured q, qd."""
        limit, kp, kd = self.torque_limit, self._kp_g, self._kd_g
        raw = [f + kp * (qc - qm) + kd * (vc - vm)
               for f, qc, qm, vc, vm in zip(tau_ff, q_cmd, q, qd_cmd, qd)]
        return [min(max(t, -limit), limit) for t in raw], [abs(t) > limit for t in raw]


class ServoLoop:
    """
    The time rule of ``plant_node`` (doc/interface.md) on a ``Plant`` and its ``ServoDrives``.

    ``command(t, ...)``: the first command starts the clock; later ones
    advance the plant from its time to t under the torque held since the
    previous command; a gap over ``max_gap`` [s] restarts the clock at t
    without integrating it. Then the drives compute the new torque from the
    command and the plant's q, qd at t.

    An interval over ``max_hold`` [s] (but not over ``max_gap``) is
    integrated, yet counted in ``gaps`` (``longest_hold``: the longest
    interval integrated [s]): commands went missing, and the drives held
    a torque longer than their gains are tuned for (a long hold can be
    violently unstable without the state leaving the finite numbers).
    ``hold``: the interval the last command closed [s] (0 for the first
    command and after a restart).
    """

    __slots__ = ('plant', 'drives', 'max_gap', 'max_hold', 'time', 'torque', 'saturated',
                 'steps', 'restarts', 'gaps', 'hold', 'longest_hold')

    def __init__(self, plant, drives, max_gap=math.inf, max_hold=math.inf):
        if not (max_gap > 0):
            raise ValueError(f'max_gap must be > 0, got {max_gap!r}')
        if not (max_hold > 0):
            raise ValueError(f'max_hold must be > 0, got {max_hold!r}')
        self.plant, self.drives, self.max_gap = plant, drives, float(max_gap)
        self.max_hold = float(max_hold)
        self.time = None        # the plant time [s]; None: the next command starts the clock
        self.torque = [0.0, 0.0, 0.0, 0.0]
        self.saturated = [False] * 4
        self.steps = 0          # commands served
        self.restarts = 0       # clock restarts after a gap over max_gap
        self.gaps = 0           # intervals over max_hold integrated (commands missing)
        self.hold = 0.0         # the interval the last command closed [s]
        self.longest_hold = 0.0

    def restart(self, state):
        """Put the plant at ``state`` (a PlatformState) and start the clock at the next command."""
        self.plant.reset(state)
        self.time = None
        self.torque = [0.0, 0.0, 0.0, 0.0]
        self.saturated = [False] * 4

    def before(self, t):
        """Tell whether ``t`` [s] is before the plant time (a command there is refused)."""
        return self.time is not None and t < self.time

    def check(self, t, q_cmd, qd_cmd, tau_ff):
        """Reason (str) the command would be refused, or None: time backwards, non-finite."""
        if not math.isfinite(t):
            return f'non-finite stamp {float(t)!r}'
        if self.before(t):
            return f'stamp {float(t)!r} s is before the plant time {float(self.time)!r} s'
        for name, values in (('position', q_cmd), ('velocity', qd_cmd), ('effort', tau_ff)):
            if len(values) != 4:
                return f'{name} has {len(values)} values, expected 4'
            if not all(map(math.isfinite, values)):
                return f'non-finite {name} {[float(v) for v in values]!r}'
        return None

    def command(self, t, q_cmd, qd_cmd, tau_ff):
        """
        Serve a command stamped t [s]: returns (q, qd, tau) of the plant at t and the new torque.

        ``q_cmd`` [m], ``qd_cmd`` [m/s], ``tau_ff`` [N m] (4 each). Raises
        ``ValueError`` for a command ``check`` refuses, ``PlantDiverged``.
        """
        reason = self.check(t, q_cmd, qd_cmd, tau_ff)
        if reason is not None:
            raise ValueError(reason)
        self.hold = 0.0
        if self.time is not None:
            gap = t - self.time
            if gap > self.max_gap:
                self.restarts += 1
            else:
                self.plant.advance(self.torque, gap)
                self.hold = gap
                if gap > self.max_hold:
                    self.gaps += 1
                if gap > self.longest_hold:
                    self.longest_hold = gap
        self.time = t
        q, qd = self.plant.joints()
        self.torque, self.saturated = self.drives.torque(q_cmd, qd_cmd, tau_ff, q, qd)
        self.steps += 1
        return q, qd, self.torque


class SimulationResult:
    """
    What ``simulate`` recorded, one row per setpoint row k (all at t_k).

    ``t`` (N,) [s]; ``plant`` (N, 9): z, qx, qy, qz, qw, vz, wx, wy, wz of the
    plant; ``q_ref``, ``q``, ``error`` (= q - q_ref) [m], ``tau`` (applied
    from t_k), ``tau_ff`` [N m], ``saturated`` (bool), each (N, 4).
    """

    def __init__(self, n):
        self.t = np.empty(n)
        self.plant = np.empty((n, 9))
        self.q_ref, self.q, self.error = np.empty((n, 4)), np.empty((n, 4)), np.empty((n, 4))
        self.tau, self.tau_ff = np.empty((n, 4)), np.empty((n, 4))
        self.saturated = np.zeros((n, 4), dtype=bool)

    @property
    def rms_error(self):
        """RMS of the error per actuator over the rows [m], (4,)."""
        return np.sqrt(np.mean(self.error ** 2, axis=0))

    @property
    def max_error(self):
        """Max |error| per actuator over the rows [m], (4,)."""
        return np.abs(self.error).max(axis=0)

    def matrix(self):
        """Rows of the result CSV (``RESULT_COLUMNS``)."""
        per = np.stack([self.q_ref, self.q, self.error, self.tau, self.tau_ff], axis=-1)
        return np.column_stack([self.t, self.plant, per.reshape(len(self.t), 20)])


#: The result CSV columns of ``simulate`` (doc/interface.md).
RESULT_COLUMNS = (('t', 'z', 'qx', 'qy', 'qz', 'qw', 'vz', 'wx', 'wy', 'wz')
                  + tuple(f'{name}{i}' for i in range(4)
                          for name in ('q_ref', 'q', 'error', 'tau', 'tau_ff')))


def simulate(model, t, states, plant_model=None, kp=KP, kd=KD, feedforward=True,
             torque_limit=TORQUE_LIMIT, max_step=MAX_STEP, divergence_error=DIVERGENCE_ERROR,
             progress=None):
    """
    Run the closed loop over a setpoint motion: ``t`` (N,) [s] strictly increasing, ``states`` (N).

    q_ref, qd_ref and tau_ff (zero without ``feedforward``) are ``model``'s
    for each row; the plant is ``plant_model`` (default ``model``) starting
    at row 0's pose and twist, under each row's external wrench held with the
    torque. Returns a ``SimulationResult``. Raises ``ValueError`` for a row
    the controller model refuses (``(row k)``) and ``PlantDiverged``
    ("diverged at t = ...") when the plant's state stops being finite or an
    error exceeds ``divergence_error`` [m]. ``progress(k)``: rows done.
    """
    t = np.asarray(t, dtype=float)
    n = t.shape[0]
    if t.ndim != 1 or n == 0 or states.batch_size != n:
        raise ValueError('simulate: t must be (N,) with N >= 1 and states a batch of N')
    if n > 1 and not np.all(np.diff(t) > 0):
        raise ValueError('simulate: t must be strictly increasing')
    ref = model.solve_batch(states, parts=False)
    q_ref, qd_ref = ref.q, ref.qd
    tau_ff = ref.tau if feedforward else np.zeros((n, 4))
    plant = Plant(plant_model or model, states[0], max_step=max_step)
    loop = ServoLoop(plant, ServoDrives(plant.model.transmission, kp, kd, torque_limit))
    out = SimulationResult(n)
    out.t[:] = t
    out.q_ref[:], out.tau_ff[:] = q_ref, tau_ff
    rows = zip(t.tolist(), q_ref.tolist(), qd_ref.tolist(), tau_ff.tolist(),
               states.data[:, Column.FX:Column.MZ + 1].tolist())
    q_all, tau_all, y_all, sat_all = [], [], [], []
    for k, (tk, qr, vr, ff, wrench) in enumerate(rows):
        try:
            q, _, tau = loop.command(tk, qr, vr, ff)
        except PlantDiverged:
            raise PlantDiverged(_diverged(tk, 'the plant state is no longer finite', kp, kd)) \
                from None
        worst = max(abs(a - b) for a, b in zip(q, qr))
        if not worst <= divergence_error:
            raise PlantDiverged(_diverged(tk, f'|q - q_ref| = {worst:.3g} m > '
                                          f'{divergence_error:g} m', kp, kd))
        plant.set_wrench(wrench[:3], wrench[3:])
        q_all.append(q)
        tau_all.append(tau)
        y_all.append(plant.y)
        sat_all.append(loop.saturated)
        if progress is not None and k % 200 == 0:
            progress(k)
    out.q[:], out.tau[:], out.plant[:], out.saturated[:] = q_all, tau_all, y_all, sat_all
    out.error[:] = out.q - out.q_ref
    if progress is not None:
        progress(n)
    return out


def integration_steps(t, max_step=MAX_STEP):
    """Return the RK4 steps ``simulate`` takes over times ``t`` (N,) [s]: a float (may be huge)."""
    step = np.diff(np.asarray(t, dtype=float))
    return float(np.ceil(step / max_step - 1e-9).clip(min=1.0).sum())


def _diverged(t, why, kp, kd):
    return (f'diverged at t = {t:.6g} s: {why} (drive gains kp = {kp:g} N m/rad, '
            f'kd = {kd:g} N m s/rad; try smaller gains)')
