"""
``excite``: an excitation motion for identification, written as a setpoint CSV.

Each coordinate c of (z, roll, pitch, yaw) is a periodic Fourier series
about a centre c0 (``FourierMotion``):

    c(t) = c0 + sum_l [a_l sin(l w t) + b_l (cos(l w t) - 1)],  l = 1..HARMONICS,

with w = 2 pi / period and the period dividing the duration. Velocity,
acceleration and jerk at t = 0 are linear in (a, b); the coefficients are
kept in the null space of those three conditions, so the motion starts at
rest at c0 and, being periodic, ends there at rest too. Twist, acceleration
and jerk are the analytic derivatives (``core.trajectory.euler_motion_state``).

The free coefficients and the centre are chosen by ``scipy.optimize``
(L-BFGS-B from a seeded random start, ``MAX_EVALUATIONS`` cost evaluations at
most) to minimise the condition number of
the stacked base-parameter regressor over one period (``condition_number``:
rows of actuator i weighted by 1 / the RMS of its nominal torque, columns
scaled to unit norm), with penalties that keep every joint inside its
limits by the watchdog's ``joint_margin`` and the inverse condition above
``2 x`` the watchdog's ``error_threshold``. The sampled motion is then
checked at every row; amplitudes shrink toward the centre until it passes.
"""

from dataclasses import dataclass
import math

import numpy as np

from .csv_io import write_setpoints
from ..core.least_squares import scaled_condition
from ..core.regressor import base_parameters, PLATFORM
from ..core.trajectory import euler_motion_state, sample_count
from ..logic.dynamics_node_parameters import DEFAULTS

HARMONICS = 5
#: Longest period [s]: the duration is split into whole periods no longer than this.
MAX_PERIOD = 10.0
#: Points per period where the optimiser evaluates the regressor and the constraints.
SAMPLES = 120
#: Cost evaluations the optimiser may spend (each is one regressor of ``SAMPLES`` states).
MAX_EVALUATIONS = 2500
#: Default duration of the motion [s]: for the robot's parameters, and for a payload's.
DURATION = 30.0
PAYLOAD_DURATION = 10.0
#: Bounds of the centre: z between the joint limits; roll, pitch [rad]; yaw [rad] (off 0).
CENTRE_BOUNDS = ((None, None), (-0.1, 0.1), (-0.1, 0.1), (0.15, 0.45))
#: Safety factor on the limits used while optimising (the final check uses the exact ones).
MARGIN_FACTOR = 1.25


@dataclass
class FourierMotion:
    """A periodic motion of (z, roll, pitch, yaw): centre (4,), sin and cos coefficients (4, H)."""

    centre: np.ndarray
    a: np.ndarray
    b: np.ndarray
    period: float

    def coordinates(self, t):
        """(c, c', c'', c''') each (N, 4) at times t (N,) [s]."""
        t = np.asarray(t, dtype=float)
        h = np.arange(1, self.a.shape[1] + 1)
        w = 2.0 * math.pi / self.period * h                     # (H,)
        phase = np.outer(t, w)                                  # (N, H)
        s, c = np.sin(phase), np.cos(phase)
        out = [self.centre + s @ self.a.T + (c - 1.0) @ self.b.T]
        out.append((c * w) @ self.a.T - (s * w) @ self.b.T)
        out.append(-(s * w ** 2) @ self.a.T - (c * w ** 2) @ self.b.T)
        out.append(-(c * w ** 3) @ self.a.T + (s * w ** 3) @ self.b.T)
        return out

    def __call__(self, t):
        """Batch ``PlatformState`` at times t (N,) [s]: pose, twist, acceleration, jerk."""
        return euler_motion_state(*self.coordinates(t))


def rest_basis(harmonics, period):
    """(2H, 2H - 3) orthonormal basis of (a, b) with zero velocity, acceleration, jerk at t = 0."""
    w = 2.0 * math.pi / period * np.arange(1, harmonics + 1)
    zeros = np.zeros(harmonics)
    conditions = np.array([np.concatenate([w, zeros]),              # velocity: sum a w
                           np.concatenate([zeros, w ** 2]),         # acceleration: sum b w^2
                           np.concatenate([w ** 3, zeros])])        # jerk: sum a w^3
    _, _, vt = np.linalg.svd(conditions)
    return vt[3:].T


class Columns:
    """
    The regressor columns a motion is conditioned for, and a torque to weight their rows.

    ``payload`` False: the robot's base parameters (``base_parameters``)
    weighted by the nominal model's torque; True: the platform's ten columns
    that carry a payload (``RobotModel.payload_regressor``), weighted by the
    torque of a payload like the platform itself (the platform's own
    parameters).
    """

    def __init__(self, model, payload=False):
        self.model = model
        self.payload = payload
        if payload:
            self.nominal = model.parameter_vector()[PLATFORM]
        else:
            self.base = base_parameters(model)
            self.nominal = self.base.values(model.parameter_vector())

    def __call__(self, states):
        """Return the columns (N, 4, b) at ``states``."""
        if self.payload:
            return self.model.payload_regressor(states)[0]
        return self.base.reduce(self.model.regressor(states)[0])


def condition_number(model, states, columns=None):
    """
    Return the condition number of the stacked regressor (rows weighted, columns scaled).

    ``columns`` (``Columns``; default the robot's base parameters). Rows of
    actuator i are divided by the RMS of the weighting torque of actuator i
    over the states; each column is scaled to unit norm. The singular
    values come from the eigenvalues of the scaled Gram matrix (fine for the
    condition numbers of interest, far below 1e7).
    """
    columns = columns or Columns(model)
    y = columns(states)
    tau = y @ columns.nominal
    return scaled_condition(y, np.sqrt(np.mean(tau ** 2, axis=0)))


class Problem:
    """The optimiser's view: a vector x (centre, free coefficients) -> motion, cost."""

    def __init__(self, model, period, harmonics, margin, min_icond, payload=False):
        self.model = model
        self.period = period
        self.harmonics = harmonics
        self.basis = rest_basis(harmonics, period)
        self.free = self.basis.shape[1]
        limits = np.asarray(model.joint_limits, dtype=float)
        self.lo = limits[:, 0] + margin
        self.hi = limits[:, 1] - margin
        self.min_icond = min_icond
        self.columns = Columns(model, payload)
        self.t = np.arange(SAMPLES) * (period / SAMPLES)

    def motion(self, x, shrink=1.0):
        centre = x[:4]
        coeffs = (self.basis @ x[4:].reshape(4, self.free).T).T * shrink      # (4, 2H)
        return FourierMotion(centre, coeffs[:, :self.harmonics], coeffs[:, self.harmonics:],
                             self.period)

    def violation(self, states, factor=1.0):
        """Sum of squared constraint violations (joint limits [m], inverse condition)."""
        q, _, icond = self.model.inverse_kinematics(states.position, states.orientation)
        span = self.hi - self.lo
        slack = (factor - 1.0) * 0.02 * span
        low = np.minimum(q - (self.lo + slack), 0.0) / span
        high = np.minimum((self.hi - slack) - q, 0.0) / span
        cond = np.minimum(icond - factor * self.min_icond, 0.0) / self.min_icond
        return float(np.sum(low ** 2) + np.sum(high ** 2) + np.sum(cond ** 2)) / len(icond)

    def cost(self, x):
        states = self.motion(x)(self.t)
        penalty = self.violation(states, MARGIN_FACTOR)
        if penalty > 0.05:
            return 10.0 + 1e3 * penalty
        try:
            kappa = condition_number(self.model, states, self.columns)
        except ValueError:                  # a singular pose on the way
            return 10.0 + 1e3 * penalty + 1e3
        return math.log(min(kappa, 1e12)) + 1e3 * penalty


class _Budget(Exception):
    """The optimiser spent ``MAX_EVALUATIONS``: stop with the best point seen."""


def design(model, duration, seed=0, harmonics=HARMONICS, evaluations=None, payload=False):
    """
    Optimise the motion for ``duration`` [s]: (``Problem``, best x, its cost).

    L-BFGS-B (finite-difference gradients) from a seeded random start, stopped
    after ``evaluations`` (default ``MAX_EVALUATIONS``) cost evaluations with
    the best point seen.
    """
    evaluations = MAX_EVALUATIONS if evaluations is None else evaluations
    from scipy.optimize import minimize
    margin = float(DEFAULTS['watchdog.joint_margin'])
    min_icond = 2.0 * float(DEFAULTS['watchdog.error_threshold'])
    periods = max(1, int(math.ceil(duration / MAX_PERIOD - 1e-9)))
    problem = Problem(model, duration / periods, harmonics, margin, min_icond, payload)
    limits = np.asarray(model.joint_limits, dtype=float)
    z_mid = 0.5 * (limits[0, 0] + limits[0, 1])
    rng = np.random.default_rng(seed)
    centre = np.array([z_mid, 0.0, 0.0, math.radians(18.0)])
    scale = np.array([0.012, 0.04, 0.04, 0.04])                   # per axis [m, rad]
    coeffs = rng.normal(size=(4, problem.free)) * scale[:, None]
    x0 = np.concatenate([centre, coeffs.reshape(-1)])
    bounds = [(limits[0, 0] + 0.05, limits[0, 1] - 0.05)] + list(CENTRE_BOUNDS[1:])
    bounds += [(None, None)] * (4 * problem.free)
    # a feasible start: shrink the random amplitudes until the constraints hold
    for _ in range(20):
        if problem.violation(problem.motion(x0)(problem.t), MARGIN_FACTOR) == 0.0:
            break
        x0[4:] *= 0.7
    best = [problem.cost(x0), x0.copy(), 0]

    def cost(x):
        value = problem.cost(x)
        best[2] += 1
        if value < best[0]:
            best[0], best[1] = value, x.copy()
        if best[2] >= evaluations:
            raise _Budget
        return value

    try:
        minimize(cost, x0, method='L-BFGS-B', bounds=bounds, options={'maxiter': 1000})
    except _Budget:
        pass
    return problem, best[1], best[0]


def run_excite(output, model, duration=DURATION, rate=1000.0, seed=0, evaluations=None,
               payload=False):
    """
    Write the excitation motion's setpoint CSV; return a summary dict.

    ``payload``: conditioned for the payload's ten columns (``Columns``)
    instead of the robot's base parameters.

    ``evaluations``: the optimiser's budget of cost evaluations (default
    ``MAX_EVALUATIONS``; fewer: a quicker, less well-conditioned motion).

    Summary: ``condition`` (of the whole sampled motion), ``rows``,
    ``min_inverse_condition``, ``q_min``, ``q_max``, ``motion``
    (``FourierMotion``). ``ValueError`` if no motion passes the checks.
    """
    if not (math.isfinite(duration) and duration >= 1.0):
        raise ValueError(f'--duration must be at least 1 s, got {duration:g}')
    if evaluations is not None and not (isinstance(evaluations, int) and evaluations >= 1):
        raise ValueError(f'--evaluations must be a whole number >= 1, got {evaluations!r}')
    n = sample_count(duration, rate, ('--duration', '--rate'))
    t = np.arange(n) / rate
    problem, x, _ = design(model, float(t[-1]), seed, evaluations=evaluations,
                           payload=payload)
    shrink = 1.0
    for _ in range(30):
        motion = problem.motion(x, shrink)
        states = motion(t)
        q, _, icond = model.inverse_kinematics(states.position, states.orientation)
        ok = (np.all(q >= problem.lo) and np.all(q <= problem.hi)
              and icond.min() >= problem.min_icond)
        if ok:
            break
        shrink *= 0.95
    else:
        raise ValueError('excite: no motion inside the joint limits and away from the '
                         'singularity was found (try another --seed)')
    end = motion.coordinates(np.array([0.0, t[-1]]))
    rest = max(float(np.abs(end[k]).max()) for k in (1, 2, 3))
    if rest > 1e-9:                                             # pragma: no cover
        raise RuntimeError(f'excite: the motion is not at rest at its ends ({rest:g})')
    stride = max(1, n // 3000)
    condition = condition_number(model, states[::stride], problem.columns)
    write_setpoints(output, t, states)
    return {'condition': condition, 'rows': n, 'min_inverse_condition': float(icond.min()),
            'q_min': float(q.min()), 'q_max': float(q.max()), 'motion': motion,
            'shrink': shrink}
