"""
The payload estimated online from the drives' torques (doc/payload.md), without ROS.

dynamics_node hands over every command it serves (``served``: its stamp and
setpoint state) and every joint state it receives (``measured``: stamp and
efforts); ``update`` runs at the estimate's own period.

- **Samples** (``measured``): a joint state is used only when it carries a
  finite effort for every joint, no drive is near its limit, it is stamped
  like a served command (that setpoint gives the state: the tracking error
  is far below what changes the regressor), it is not stale, that
  setpoint has no external wrench, and it is not within ``SETTLE_TIME`` of
  a jump of the served or the measured stamps over ``HOLD_GAP`` (the drives
  held a torque across it, and their loop's recovery is no payload's
  torque; learned before the first trust, it ruined the estimate for the
  whole forgetting time), nor, with positions, further than
  ``TRACKING_LIMIT`` from its setpoint (``tracking``, at the update). The
  others are counted by reason
  (``EXCLUDED``), never used; so are the samples of a batch that cannot be
  solved (``unsolved``: the state says so; the estimate is never NaN).
- **Rows** (``update``, vectorised over the samples since the last update):
  ``Y_platform`` at the setpoint states and the residual of the measured
  torque against the robot's own model, r = tau - Y pi_robot (doc/model.md
  §12). When the joint states carry positions, each state's acceleration
  is moved to the measured one (``core.forward.moved_states``: the pose by
  the tracking error, the twist and acceleration by its derivatives;
  the error q - q(setpoint) zero-phase filtered at ``RATE_CUTOFF`` and
  differentiated twice, ``core.signals``): the drives' efforts carry the
  acceleration of their own position loop's transient, which a load put
  on (or taken off) drives for seconds. A sample becomes a row
  ``RATE_DELAY`` samples later (the filter's right-hand context;
  ``RATE_CONTEXT`` are kept on its left).
- **Stages** (``update_steps``): the update cut where its parts end (the
  tracking error's kinematics, its filter, the moved states, the
  regressor, the fit, the projection), so that dynamics_node runs one
  part after each command it serves, never the whole update at once.
- **Estimate**: ``core.least_squares.NormalEquations`` with exponential
  forgetting (time constant ``memory``), solved with the declared payload as
  the prior (what the motion does not excite stays declared), then made a
  rigid body by ``core.identification.consistent_payload``: the same least
  squares and projection as ``identify --payload`` (the projection bounded to
  ``PROJECTION_EVALUATIONS`` an update, going on from the last update's).
- **Trust**: converged (mass std below ``MASS_STD_RELATIVE`` of the mass or
  ``MASS_STD_ABSOLUTE``, and the COM's std, where it is estimated, below
  ``COM_STD``) and explaining the torque. The residual after the
  estimate is a fault signal: a batch whose RMS residual of any actuator is
  above ``FAULT_FACTOR`` times the noise seen when the estimate was first
  trusted is not learned; the estimate is held. If that lasts
  ``CONFIRM_TIME`` and a rigid payload explains those batches, the load
  changed (put on, taken off): the estimate restarts from them. If not (a
  jam, a collision that persists), it stays held.

States (``state``): ``estimating``, ``trusted``, ``held``; the node adds
``declared`` (no estimate) and ``applied`` (trusted and fed forward).
"""

from collections import deque
import math

import numpy as np

from ..core.consistency import import_solver
from ..core.forward import actuator_kinematics, moved_states
from ..core.identification import consistent_payload, determined_payload_fit, \
    payload_magnitudes, UNDETERMINED
from ..core.least_squares import NormalEquations, residual as fit_residual
from ..core.payload import NONE
from ..core.regressor import PLATFORM
from ..core.signals import import_filter, smooth_derivatives, UNIFORM_TOLERANCE
from ..core.state import Column, PlatformState, WIDTH
from ..core.units import NS_PER_S

#: Why a joint state was not used, in the order the checks run.
EXCLUDED = ('no_effort', 'not_finite', 'saturated', 'unmatched', 'stale', 'wrench', 'settling',
            'tracking', 'fault', 'unsolved')
#: A drive at this fraction of ``effort_limit`` or more is near it (its torque may be clipped).
SATURATION = 0.95
#: A joint state stamped this long [s] before the newest served command is stale.
STALE_AGE = 0.5
#: Served commands (or joint states) further apart than this [s]: the drives held a torque
#: over the gap (the stamps jumped, commands were lost), and the platform moved under it ...
HOLD_GAP = 0.02
#: ... so the samples of this long [s] after it are excluded: the drives' loop recovering.
SETTLE_TIME = 1.0
#: A joint state whose position is further than this [m] from its setpoint's (on some
#: actuator) is not near that setpoint state (a fall, a collision, positions of another
#: robot or unit): excluded at the update (``tracking``); the rows move the state by e.
TRACKING_LIMIT = 0.005
#: A row whose state, moved to the measured positions, accelerates in rotation more than
#: this [rad/s^2] (on some axis) beyond its setpoint is not near it either (``tracking``,
#: then settling as after a far sample): the move is first order in the actuators' errors,
#: and the yaw, weakly seen by them, rings after a fall (47 rad/s^2), where moved rows left
#: up to 0.7 N m that no payload explains. Measured offline: at most 2.3 rad/s^2 in the
#: motion with 1.5 kg not fed forward, 2.6 after 0.8 kg put on, both at the noise; over 5
#: after a fall, 7e-3 to 0.17 N m RMS left.
MOVED_ANGULAR_LIMIT = 4.0
#: Served commands remembered (their setpoint states) to match joint states with [count].
SERVED_CAPACITY = 4096
#: Converged: the mass's std below this fraction of the mass, or below the absolute [kg].
MASS_STD_RELATIVE = 0.02
MASS_STD_ABSOLUTE = 0.02
#: ... and the COM's std, where estimated, below this [m] on every axis; an estimate
#: lighter than ``COM_MASS_FLOOR`` [kg] counts as that heavy (its first moments' std over
#: it: an empty platform's COM is undefined, and its estimate converges too).
COM_STD = 0.002
COM_MASS_FLOOR = 0.25
#: A batch's RMS residual above this times the noise seen at first trust: unexplained.
FAULT_FACTOR = 2.0
#: ... and is a new payload when a rigid body explains it to within twice the noise, or
#: leaves at most this share of its RMS unexplained on every actuator.
NEW_LOAD_SHARE = 0.1
#: An unexplained torque lasting this long [s] is tested as a new payload.
CONFIRM_TIME = 1.0
#: Accepted samples before the estimate may first be trusted (a second at 1 kHz).
MIN_SAMPLES = 1000
#: Time constant [s] of the noise's estimate (the residual after the fit, per actuator).
NOISE_TIME = 1.0
#: The tracking error's filter (for its acceleration): cut-off [Hz], the samples kept on
#: its left (of rows already made) and held back on its right before a sample becomes a
#: row [count].
RATE_CUTOFF = 20.0
RATE_CONTEXT = 200
RATE_DELAY = 100
#: The first batch's rows at least (the samples wait till then): its post-fit residual is
#: the noise's first estimate, and a few rows (an update just after the first samples)
#: leave far more, which weighted the estimate as uncertain for the forgetting time.
FIRST_ROWS = 100
#: A joint state without positions: its rows are made at the setpoint's rates.
_NO_POSITION = (math.nan,) * 4
_ANGULAR = Column.ANGULAR_ACCELERATION
#: The consistency projection's budget of evaluations per update (it goes on from the last
#: update's result: a mass of about zero, an optimum on the boundary, is approached slowly).
PROJECTION_EVALUATIONS = 8
#: The least an actuator's weight sigma may be, relative to the largest [N m / N m].
SIGMA_FLOOR = 1e-3


def finish(steps):
    """Run a generator of stages (``update_steps``) to its end; return what it returns."""
    while True:
        try:
            next(steps)
        except StopIteration as done:
            return done.value


class ServedSetpoints:
    """The setpoint states of the last ``capacity`` served commands, by stamp [ns]."""

    def __init__(self, capacity=SERVED_CAPACITY):
        self.rows = {}
        self.order = deque()
        self.capacity = capacity
        self.newest = None

    def add(self, stamp_ns, row):
        """Remember the setpoint state ``row`` (``PlatformState.data``) served at ``stamp_ns``."""
        if stamp_ns not in self.rows:
            self.order.append(stamp_ns)
            if len(self.order) > self.capacity:
                del self.rows[self.order.popleft()]
        self.rows[stamp_ns] = row
        if self.newest is None or stamp_ns > self.newest:
            self.newest = stamp_ns

    def clear(self):
        """Forget every command."""
        self.rows.clear()
        self.order.clear()
        self.newest = None


class PayloadEstimator:
    """
    The online payload estimate; see the module docstring.

    ``robot``: the ``RobotModel`` without payload; ``declared``: the
    ``Payload`` declared (the prior); ``memory`` [s]: the forgetting time;
    ``effort_limit`` [N m]: the drives' limit.
    """

    def __init__(self, robot, declared, memory, effort_limit):
        self.robot = robot
        self.pi_robot = robot.parameter_vector()
        self.magnitude = payload_magnitudes(robot.parameters)
        self.memory = float(memory)
        self.effort_limit = float(effort_limit)
        self.served_setpoints = ServedSetpoints()
        self.excluded = dict.fromkeys(EXCLUDED, 0)
        self.used = 0
        self.settle_until = 0              # samples stamped before this [ns]: settling
        self.last_measured = None          # the newest joint state's stamp [ns]
        import_solver()                    # now, not at the first projection in the loop
        import_filter()
        self.reset(declared)

    def reset(self, declared=None):
        """Restart from the declared payload (``declared``: a new one); counters kept."""
        if declared is not None:
            self.declared = declared
        self.prior = self.declared.standard()
        self.equations = NormalEquations(len(self.prior), 4)
        self.noise = None                  # (4,) post-fit residual RMS, forgetting [N m]
        self.reference = None              # (4,) the noise at the last batch explained
        self.variance = None               # weighted post-fit residual per row, forgetting
        self.estimate = None               # core.identification.PayloadEstimate
        self.trusted = None                # the last trusted Payload
        self.state = 'estimating'
        self.reason = 'not converged yet'
        self.residual_rms = math.nan
        self.fault_since = None
        self.fault_batches = deque()
        self.pending = []
        self.context = None                # (last stamp [ns], errors (k, 4)) made rows
        self.last_stamp = None
        self._open, self._held = 0, ()         # of the update running (``update_steps``)

    # ------------------------------------------------------------------ samples
    def served(self, stamp_ns, row):
        """Remember a served command's setpoint state (``PlatformState.data``, copied)."""
        self._gap(self.served_setpoints.newest, stamp_ns)
        self.served_setpoints.add(stamp_ns, np.array(row[:WIDTH], dtype=float))

    def _gap(self, last_ns, stamp_ns):
        """Settle for ``SETTLE_TIME`` after a gap over ``HOLD_GAP`` from ``last_ns``."""
        if last_ns is not None and stamp_ns - last_ns > HOLD_GAP * NS_PER_S:
            self._settle_after(stamp_ns)

    def _settle_after(self, stamp_ns):
        """Count the samples stamped up to ``SETTLE_TIME`` after ``stamp_ns`` [ns] as settling."""
        self.settle_until = max(self.settle_until, stamp_ns + int(SETTLE_TIME * NS_PER_S))

    def measured(self, stamp_ns, effort, position=None):
        """
        Offer one joint state: stamp [ns], efforts [N m], positions [m] (4 floats or None).

        Returns the reason it is excluded (``EXCLUDED``), or None when taken.
        """
        reason = self._gate(stamp_ns, effort)
        if reason != 'unmatched':
            self._gap(self.last_measured, stamp_ns)
            self.last_measured = stamp_ns if self.last_measured is None else max(
                self.last_measured, stamp_ns)
            if reason is None and stamp_ns < self.settle_until:
                reason = 'settling'        # kept pending (not a row): the positions' grid
        if reason is None or reason == 'settling':
            self.pending.append((stamp_ns, self.served_setpoints.rows[stamp_ns],
                                 [float(v) for v in effort],
                                 _NO_POSITION if position is None or len(position) != 4
                                 else [float(v) for v in position], reason is None))
        if reason is not None:
            self.excluded[reason] += 1
        return reason

    def _gate(self, stamp_ns, effort):
        if effort is None or len(effort) != 4:
            return 'no_effort'
        if not all(math.isfinite(v) for v in effort):
            return 'not_finite'
        if max(abs(v) for v in effort) >= SATURATION * self.effort_limit:
            return 'saturated'
        row = self.served_setpoints.rows.get(stamp_ns)
        if row is None:
            return 'unmatched'
        if (self.served_setpoints.newest - stamp_ns) > STALE_AGE * NS_PER_S:
            return 'stale'
        if row[Column.WRENCH].any():
            return 'wrench'
        return None

    @property
    def excluded_total(self):
        """Return how many joint states were excluded, all reasons together."""
        return sum(self.excluded.values())

    # ------------------------------------------------------------------ the estimate
    def update(self):
        """
        Turn the samples taken since the last update into rows and update the estimate.

        Returns True when the estimate or the state changed.
        """
        return finish(self.update_steps())

    def update_steps(self):
        """
        ``update`` in stages: a generator that yields between them and returns its result.

        Six stages at most, each a millisecond or a few (the projection the
        longest, ``PROJECTION_EVALUATIONS`` bounding it): a real-time caller
        runs one at a time between its commands instead of stalling for the
        whole update. The samples taken are those pending at the start;
        joint states measured meanwhile wait for the next update. A
        ``reset`` meanwhile: close the generator first.
        """
        if not self.pending:
            return False
        taken, self.pending = self.pending, []
        self._open = sum(p[4] for p in taken)   # usable, neither used nor excluded yet
        used = self.used
        self._held = ()                        # the samples held back (pending again)
        try:
            return (yield from self._update(taken))
        except (ValueError, np.linalg.LinAlgError) as exc:      # never a crash, never NaN
            self.excluded['unsolved'] += self._open
            held = set(map(id, self._held))    # dropped with the context; newer ones stay
            self.pending = [p for p in self.pending if id(p) not in held]
            self.context = None
            learned = self.used > used
            self._set('held' if self.trusted is not None else 'estimating',
                      f'a batch could not be solved ({exc}): '
                      + ('its rows learned, the estimate kept' if learned else 'not used'))
            return True

    def _update(self, pending):
        position = np.array([p[3] for p in pending])
        measured = bool(np.isfinite(position).all())
        rows = len(pending) - (RATE_DELAY if measured else 0)   # the filter's right context
        if rows < (FIRST_ROWS if self.noise is None else 1):
            self.pending = pending + self.pending
            return False
        stamps = np.array([p[0] for p in pending], dtype=np.int64)
        states = PlatformState.from_array(np.array([p[1] for p in pending]))
        effort = np.array([p[2] for p in pending])
        usable = np.array([p[4] for p in pending])
        if measured:
            states, use, far = yield from self._moved(states, stamps, position)
            if far.any():
                usable = self._far(stamps, far, usable)
                self._open = int(usable.sum())
            self._held = [p[:4] + (bool(ok),) for p, ok in zip(pending[use:], usable[use:])]
            self.pending = self._held + self.pending
            stamps, effort, usable = stamps[:use], effort[:use], usable[:use]
        else:
            self.context = None
        if not usable.all():               # settling (counted when found so)
            left = int(usable.sum())
            if self.noise is None and left < FIRST_ROWS:
                # the first rows learned set the noise's first estimate: a few left between
                # settling ones would make it degenerate (an estimate stuck, its std NaN)
                self.excluded['settling'] += left
                self._open -= left
                return False
            if not left:
                return False
            states = PlatformState.from_array(states.data[usable])
            stamps, effort = stamps[usable], effort[usable]
        yield
        full, _ = self.robot.regressor(states)
        y = np.ascontiguousarray(full[..., PLATFORM])
        r = effort - full @ self.pi_robot
        span = (stamps.max() - (self.last_stamp if self.last_stamp is not None
                                else stamps.min())) / NS_PER_S
        self.last_stamp = int(stamps.max())
        forget = math.exp(-max(span, 0.0) / self.memory)
        innovation = self._innovation(y, r)
        yield
        if self.reference is not None and np.any(innovation > FAULT_FACTOR):
            return (yield from self._unexplained(y, r, stamps, innovation))
        self.fault_since = None
        self.fault_batches.clear()
        self.equations.forget(forget)
        self.equations.add(y, r)
        self.used += y.shape[0]
        self._open -= y.shape[0]               # learned: a failing solve leaves them used
        yield from self._solve(forget, y, r, innovation, span)
        return True

    def _far(self, stamps, far, usable):
        """
        Return which pending samples stay usable when those ``far`` are far from their setpoints.

        A far sample is excluded (``tracking``), and the drives recover for
        ``SETTLE_TIME`` after the last (``_moved`` moved ``settle_until`` on
        at once): the samples from ``RATE_DELAY`` before the first on (the
        zero-phase filter spreads the jump that far) are ``settling``, and the
        filter's context starts again. Each is counted once, when it stops
        being usable.
        """
        self.context = None
        since = np.arange(len(stamps)) >= int(np.argmax(far)) - RATE_DELAY   # the filter's reach
        settling = usable & ~far & since & (stamps < self.settle_until)
        self.excluded['tracking'] += int((usable & far).sum())
        self.excluded['settling'] += int(settling.sum())
        return usable & ~far & ~settling

    def _moved(self, states, stamps, position):
        """
        Return (the states but the last ``RATE_DELAY``'s, moved; their count; which are far).

        A generator of ``update_steps``'s stages (returns the tuple).

        Far (of every sample): over ``TRACKING_LIMIT`` from the setpoint; and of
        the rows, a moved angular acceleration over ``MOVED_ANGULAR_LIMIT``
        beyond the setpoint's (settling after it, as after a far one). Unmoved,
        and every sample, when the stamps are not on a uniform grid continuing
        the context (a gap: the context starts again).
        """
        q, jacobian, qd, qdd = actuator_kinematics(self.robot, states)
        error = position - q
        far = np.abs(error).max(axis=1) > TRACKING_LIMIT
        if far.any():                      # now: joint states measured during the stages
            self._settle_after(int(stamps[far].max()))               # are settling too
        step = np.diff(stamps)
        dt = float(np.median(step)) if step.size else 0.0
        context = self.context
        if context is not None and abs(stamps[0] - context[0] - dt) <= UNIFORM_TOLERANCE * dt:
            window = np.concatenate([context[1], error])
        else:
            window = error
        if not (dt > 0 and np.all(np.abs(step - dt) <= UNIFORM_TOLERANCE * dt)):
            self.context = None
            return states, len(stamps), far
        yield
        rate, acceleration = smooth_derivatives(window, NS_PER_S / dt, RATE_CUTOFF)
        yield
        use = len(stamps) - RATE_DELAY
        rows = slice(window.shape[0] - len(stamps), window.shape[0] - RATE_DELAY)
        self.context = (int(stamps[use - 1]), window[:rows.stop][-RATE_CONTEXT:])
        moved = moved_states(self.robot, states[:use], jacobian[:use], qd[:use], qdd[:use],
                             error[:use], rate[rows], acceleration[rows])
        wild = np.abs(moved.data[:, _ANGULAR] - states.data[:use, _ANGULAR]).max(axis=1) \
            > MOVED_ANGULAR_LIMIT
        if wild.any():                     # as far as a fall: not near the setpoint state
            far[:use] |= wild
            self._settle_after(int(stamps[:use][wild].max()))
        return moved, use, far

    def _innovation(self, y, r):
        """
        Return the batch's RMS innovation per actuator, in units of what is expected (4,).

        The residual of the current estimate on rows it has not seen, each
        divided by its expected deviation: the noise (the reference once
        trusted) and the estimate's own uncertainty along that row (y P y^T,
        P its covariance; a parameter still at the prior counts with the
        deviation at which it would be estimated,
        ``identification.UNDETERMINED`` times its typical magnitude). About 1
        when the estimate explains the torque.
        """
        loose = (UNDETERMINED * self.magnitude) ** 2
        if self.estimate is None:
            values, cov = self.prior, np.diag(loose)
        else:
            values = np.where(self.estimate.known, self.estimate.values, self.prior)
            cov = np.where(np.isfinite(self.estimate.covariance), self.estimate.covariance, 0.0)
            unknown = ~self.estimate.known
            cov[unknown, unknown] = loose[unknown]
        noise = self.reference if self.reference is not None else self.noise
        if noise is None:
            noise = np.sqrt(np.mean(r * r, axis=0))
        spread = noise ** 2 + np.einsum('mib,bc,mic->mi', y, cov, y)
        return np.sqrt(np.mean(fit_residual(y, r, values) ** 2 / spread, axis=0))

    def _solve(self, forget, y, r, innovation, span):
        """
        Solve the normal equations and judge the estimate (stages of ``update_steps``).

        ``innovation``: this batch's (``_innovation``, before it was learned);
        ``span`` [s] the time it covers.
        """
        first = self.noise is None
        if first:                          # the first weights: the residual's own size
            rms = np.sqrt(np.mean(r * r, axis=0))
            self.noise = np.maximum(rms, SIGMA_FLOOR * max(float(rms.max()), 1e-12))
        sigma = self.noise
        fit = self.equations.solve(self.prior, self.magnitude, sigma)
        post = fit_residual(y, r, fit.values)
        batch = np.mean(post * post, axis=0)
        weighted = float(np.mean(batch / (sigma * sigma)))
        keep = 0.0 if first else math.exp(-span / NOISE_TIME)
        noise = np.sqrt(keep * sigma ** 2 + (1.0 - keep) * batch)
        self.noise = np.maximum(noise, SIGMA_FLOOR * float(noise.max()))
        self.variance = weighted if self.variance is None else (
            forget * self.variance + (1.0 - forget) * weighted)
        self.residual_rms = float(np.sqrt(np.mean(batch)))
        fit, cov = determined_payload_fit(self.equations, self.prior, self.magnitude, sigma,
                                          self.variance)
        yield
        self.estimate = consistent_payload(fit, cov, self.prior, self.robot.parameters,
                                           self.estimate, PROJECTION_EVALUATIONS)
        mass = self.estimate.payload.mass
        mass_std = self.estimate.std[0]
        com_std = self.estimate.com_std
        if mass < COM_MASS_FLOOR:          # light (or nothing: its COM undefined): the first
            com_std = self.estimate.std[1:4] / COM_MASS_FLOOR        # moments tell the torque
        converged = bool(fit.known[0]) and mass_std < max(MASS_STD_RELATIVE * mass,
                                                          MASS_STD_ABSOLUTE) and \
            not np.any(com_std[np.isfinite(com_std)] > COM_STD)
        worst = int(np.argmax(innovation))
        if not converged:
            why = f'not converged (mass std {mass_std:.3g} kg, COM std {_mm(com_std)} mm)'
        elif self.used < MIN_SAMPLES:
            why = f'{self.used} samples of the {MIN_SAMPLES} needed'
        elif innovation[worst] > FAULT_FACTOR:
            why = (f'not explaining the torque yet (actuator {worst}: residual '
                   f'{innovation[worst]:.1f} x what is expected)')
        else:               # the noise while the estimate explains the torque: the reference
            self.reference = np.maximum(self.noise, SIGMA_FLOOR * float(self.noise.max()))
            self.trusted = self.estimate.payload
            self._set('trusted', 'converged and explaining the torque')
            return
        self._set('estimating' if self.trusted is None else 'held', why)

    def _unexplained(self, y, r, stamps, innovation):
        """
        Hold on a batch the estimate does not explain; after ``CONFIRM_TIME``, test a load.

        Stages of ``update_steps``; returns True.
        """
        self.excluded['fault'] += y.shape[0]
        self._open -= y.shape[0]
        now = int(stamps.max())
        if self.fault_since is None:
            self.fault_since = int(stamps.min())
        self.fault_batches.append((now, y, r))
        while self.fault_batches and now - self.fault_batches[0][0] > CONFIRM_TIME * NS_PER_S:
            self.fault_batches.popleft()
        worst = int(np.argmax(innovation))
        self._set('held', f'unexplained torque on actuator {worst}: residual '
                  f'{innovation[worst]:.1f} x what is expected')
        if now - self.fault_since < CONFIRM_TIME * NS_PER_S:
            return True
        window = NormalEquations(len(self.prior), 4)
        for _, wy, wr in self.fault_batches:
            window.add(wy, wr)
        fit = window.solve(self.prior, self.magnitude, self.reference)
        before = np.sqrt(np.mean(np.concatenate(
            [fit_residual(wy, wr, self.estimate.values) for _, wy, wr in self.fault_batches])
            ** 2, axis=0))
        after = np.sqrt(np.mean(np.concatenate(
            [fit_residual(wy, wr, fit.values) for _, wy, wr in self.fault_batches]) ** 2,
            axis=0))
        explained = after / self.reference
        # a rigid payload explains the window: within the noise, or all but a small share of
        # what the estimate left unexplained on every actuator (a jam's torque is not)
        if np.all((explained <= FAULT_FACTOR) | (after <= NEW_LOAD_SHARE * before)):
            self.equations = window       # the load changed: restart from what it shows
            self.used += sum(wy.shape[0] for _, wy, _ in self.fault_batches)
            self.fault_since = None
            self.fault_batches.clear()
            yield from self._solve(1.0, y, r, explained, 0.0)
            if self.state != 'trusted':
                self._set('estimating', 'the load changed: estimating it')
        else:
            self.reason += (f'; no rigid payload explains it (it would leave '
                            f'{float((after / np.maximum(before, 1e-300)).max()):.0%})')
        return True

    def torque_change(self, old, new):
        """
        Return the RMS change of torque (4,) [N m] from payload ``old`` to ``new``.

        Over the rows the estimate remembers (its forgetting included): what
        feeding ``new`` forward instead of ``old`` changes on this motion.
        """
        return self.equations.rms_of(new.standard() - old.standard())

    def _set(self, state, reason):
        self.state, self.reason = state, reason

    def summary(self):
        """Return the estimate's figures: mass [kg], mass std, COM (3,) [m] (nan before any)."""
        if self.estimate is None:
            return math.nan, math.nan, (math.nan,) * 3
        load = self.estimate.payload or NONE
        return load.mass, float(self.estimate.std[0]), tuple(float(v) for v in load.com)


def _mm(values):
    return '[' + ', '.join('-' if not math.isfinite(v) else f'{1e3 * v:.2g}' for v in values) + ']'
