"""
The robot's dynamic parameters from a measured motion (doc/identification.md).

A log of actuator positions q(t) and motor torques tau(t) (what servo drives
report) becomes parameters in four steps:

1. ``filtered_motion``: q and tau through the same zero-phase low-pass filter
   (``signals.lowpass``); q's derivatives by 5-point central differences; a
   torque held by the drive over its sample interval is taken at the middle
   of that interval (``signals.held_to_sampled``); the filter's edges are
   dropped and the rest thinned to about ``FIT_RATE``. The platform's pose
   and twist by forward kinematics, its acceleration from J xdd = qdd -
   qdd_vel(x, xd). The friction's regressor columns change faster than the
   filter passes: they are computed at every sample and filtered as the
   torque is (``Motion.friction``).
2. ``estimate``: the regressor reduced to the base parameters
   (``regressor.base_parameters``) and solved by ``least_squares``, each
   actuator weighted by its residual; what the log does not determine stays
   nominal.
3. ``consistent_parameters``: the physically consistent standard parameters
   nearest the estimate (``consistency``, the robot's ``robot_form``).
4. ``identify``: all of it, with a held-out part of the log for validation.

A payload (doc/model.md §12) is the same regression on fewer unknowns: the
residual of the measured torque against the robot's own model is the
platform's ten columns times the payload's ten parameters
(``payload_residual``); ``estimate_payload`` solves it with the declared
payload as the prior and ``consistent_payload`` keeps it a rigid body. The
online estimate (``logic.payload_estimate``) runs the same two functions on
its forgetting normal equations.

Reading the log and writing the results is ``analysis.identify``'s.
"""

from dataclasses import dataclass
import math
import re

import numpy as np

from . import friction
from . import least_squares
from . import payload as carried
from .consistency import (about_com, AxialBody, Form, MOMENT_FLOOR, nearest_consistent,
                          NonNegative, RigidBody, standard)
from .forward import first_unreachable
from .regressor import (base_parameters, BASE_STRUT, FRICTION, PLATFORM,
                        PLATFORM_STRUT, ROTOR)
from .signals import central_differences, held_to_sampled, lowpass, uniform
from .state import Column, PlatformState

#: Cut-off of the zero-phase low-pass filter [Hz] and its order (Butterworth, run twice).
CUTOFF = 15.0
ORDER = 4
#: Rows per second kept for the fit after filtering (the filtered signals are band limited).
FIT_RATE = 250.0
#: Dropped at each end after filtering [s] (the filter's start-up transients).
EDGE = 0.2
#: Fewest samples dropped at each end (the 5-point differences' edges).
MIN_EDGE_SAMPLES = 3
#: Fewest rows the fit (and the filter) must keep.
MIN_FIT_ROWS = 10
#: Default fraction of the log (its end) held out for validation.
VALIDATE = 0.2
#: A base parameter's std is floored at this fraction of the largest estimate's magnitude
#: when the consistent model is sought (an exact log would weigh it infinitely).
STD_FLOOR = 1e-9
#: The distance to the start counts each standard parameter relative to at least this
#: fraction of the largest nominal one (a parameter nominally zero still has a scale) ...
START_SCALE = 1e-3
#: ... and every coefficient (rotor inertia, friction) relative to at least this [SI].
COEFFICIENT_SCALE = 1e-4
#: Numerical rank: singular values of the weighted, column-scaled regressor at least this
#: fraction of the largest (a relative error amplified at most 1 / RANK_RTOL times).
RANK_RTOL = 1e-4
#: A condition number above this: the log's motion does not tell the parameters apart.
POOR_CONDITION = 1e4
#: The nominal model explains a log when its held-out error is within this times the noise.
EXPLAINED = 2.0
#: The least noise counted, relative to the torque's RMS: the filter's and the differences'
#: own error on a noise-free log (about 1e-8 of it at 15 Hz, doc/identification.md).
NUMERICAL_FLOOR = 1e-6
#: A payload parameter whose std exceeds this times its typical size stays at the prior.
UNDETERMINED = 0.25


class LogSampleError(ValueError):
    """
    A log the core cannot use, located at one of its samples.

    ``problem``: what is wrong; ``sample``: the index in the log as given
    (None: not located); ``near``: the time [s] of the filtered row where
    it showed, when it showed only after filtering.
    """

    def __init__(self, source, problem, sample=None, near=None):
        self.problem, self.sample, self.near = problem, sample, near
        where = f' (filtered, near t = {near:.6g} s)' if near is not None else \
            f' (log row {sample})' if sample is not None else ''
        super().__init__(f'{source}: {problem}{where}')


_ROW = re.compile(r'\s*\(row (\d+)\)')


def _fitted_row_error(source, stage, exc, logged, fitted_t):
    """Make the ``LogSampleError`` of the core's error ``(row k)`` at a fitted row."""
    text = str(exc)
    match = _ROW.search(text)
    if not match:
        return LogSampleError(source, f'{stage}: {text}')
    near = float(fitted_t[int(match.group(1))])
    k = int(np.clip(np.searchsorted(logged, near), 1, len(logged) - 1))
    sample = k if logged[k] - near < near - logged[k - 1] else k - 1
    return LogSampleError(source, f'{stage}: {_ROW.sub("", text)}', sample, near)


@dataclass
class Motion:
    """
    The filtered motion at the fitted rows.

    ``t`` (M,) [s], ``states`` (M), ``tau`` (M, 4) the filtered torque [N m],
    ``friction`` (M, 4, 8) the friction's regressor block
    (``friction.regressor``) computed at every logged sample and passed
    through the same filter as the torque; ``rows`` the log's rows,
    ``rate`` its sampling rate [Hz]; ``noise`` (4,) [N m] the torque's noise
    that the filter passes (``inband_noise``).
    """

    t: np.ndarray
    states: PlatformState
    tau: np.ndarray
    friction: np.ndarray
    rows: np.ndarray
    rate: float
    noise: np.ndarray


def inband_noise(tau, tau_filtered, rate, cutoff):
    """
    Return the torque noise (4,) [N m] that passes the filter, from what the filter removed.

    For noise white over the band: a fraction 2 fc / fs of its variance is
    below the cut-off fc, the rest removed; so the removed part's RMS times
    sqrt(2 fc / (fs - 2 fc)) estimates what stays in the filtered torque. A
    smooth noise-free log gives (nearly) zero.
    """
    removed = np.sqrt(np.mean((tau - tau_filtered) ** 2, axis=0))
    share = 2.0 * cutoff / rate
    return removed * math.sqrt(share / max(1.0 - share, 1e-12))


def filtered_motion(model, t, q, tau, source, cutoff=CUTOFF, fit_rate=FIT_RATE, edge=EDGE,
                    held=True):
    """
    Make the log's motion at the fitted rows (``Motion``): filtered, differentiated, solved.

    ``t`` (N,) [s], ``q`` (N, 4) [m], ``tau`` (N, 4) [N m] a checked log;
    ``source`` names it in errors. ``held`` (a drive's log): torque sample k
    is held from t_k to t_k+1 and is taken at its interval's middle (False:
    the instantaneous torque at its sample, as an inverse-dynamics log has
    it). ``ValueError`` when the log is too short for the filter or forward
    kinematics fails on a row.
    """
    logged = np.asarray(t, dtype=float)
    unreachable = first_unreachable(model, q)
    if unreachable is not None:
        raise LogSampleError(source, unreachable[1], unreachable[0])
    t, q, tau, dt = uniform(t, q, tau)
    rate = 1.0 / dt
    qf = lowpass(q, rate, cutoff, ORDER)
    if held:
        tau = held_to_sampled(tau)
    tauf = lowpass(tau, rate, cutoff, ORDER)
    qd, qdd = central_differences(qf, dt)
    block = friction.regressor(model.transmission * qd, model.parameters.friction.smoothing)
    block = lowpass(block, rate, cutoff, ORDER)
    skip = max(int(math.ceil(edge * rate)), MIN_EDGE_SAMPLES)
    step = max(int(round(rate / fit_rate)), 1)
    rows = np.arange(skip, t.shape[0] - skip, step)
    if rows.size < MIN_FIT_ROWS:
        raise ValueError(f'{source}: too short for the filter ({t.shape[0]} samples, '
                         f'{2 * skip} dropped at the edges)')
    try:
        states = model.forward_kinematics(qf[rows], qd=qd[rows])
    except ValueError as exc:
        raise _fitted_row_error(source, 'forward kinematics of the filtered positions', exc,
                                logged, t[rows]) from None
    sol = model.solve_batch(states, parts=True)
    qdd_vel = sol.qdd_parts['velocity']
    xdd = np.linalg.solve(sol.jacobian, (qdd[rows] - qdd_vel)[..., None])[..., 0]
    data = states.data
    data[:, [Column.AZ, Column.DWX, Column.DWY, Column.DWZ]] = xdd
    inner = slice(skip, t.shape[0] - skip)
    noise = inband_noise(tau[inner], tauf[inner], rate, cutoff)
    return Motion(t[rows], PlatformState.from_array(data), tauf[rows], block[rows], rows,
                  rate, noise)


def motion_regressor(model, motion):
    """
    Return Y (M, 4, 25) and the names at the fitted rows (the friction block filtered).

    The friction's columns are ``motion.friction`` (the same columns,
    computed at every sample and filtered like the torque).
    """
    y, names = model.regressor(motion.states)
    y[..., FRICTION] = motion.friction
    return y, names


def magnitudes(model, base, torque_rms):
    """
    Return each base parameter's typical size: |nominal|, or a friction's if zero.

    ``torque_rms`` (4,) [N m] the log's RMS torque per actuator. A parameter
    nominally zero (friction absent from the nominal model, or a product of
    inertia of a symmetric platform) is excited when it could carry a
    friction's 0.1 % of the torque.
    """
    magnitude = np.abs(base.values(model.parameter_vector()))
    for k, name in enumerate(base.standard_names):
        if magnitude[k] == 0.0:
            magnitude[k] = friction.typical_magnitude(name, float(torque_rms.max()),
                                                      model.parameters.friction.smoothing)
    return magnitude


def estimate(model, y_base, tau, base):
    """
    Solve tau (M, 4) = y_base (M, 4, b) @ pi_base: ``least_squares.Estimate``.

    ``least_squares.weighted_estimate`` with the nominal base parameters as
    the prior (what the rows do not excite or determine keeps its nominal
    value, std nan).
    """
    nominal = base.values(model.parameter_vector())
    rms = np.sqrt(np.mean(tau ** 2, axis=0))
    return least_squares.weighted_estimate(y_base, tau, nominal, magnitudes(model, base, rms))


def robot_form(params):
    """Return the consistency ``Form`` of the robot's standard parameters."""
    blocks = (RigidBody(MOMENT_FLOOR * params.platform_mass,
                        float(np.abs(params.platform_inertia).max())),
              AxialBody(params.platform_strut_mass, params.platform_strut_inertia),
              AxialBody(params.base_strut_mass, params.base_strut_inertia),
              NonNegative(1), friction.consistency_block())
    form = Form(blocks)
    assert form.slices == (PLATFORM, PLATFORM_STRUT, BASE_STRUT, ROTOR, FRICTION)
    return form


def constraint_values(pi, params, margins=True):
    """
    Physical-consistency margins of standard parameters pi: all >= 0 means consistent.

    Masses, the platform's principal moments about its COM and their three
    triangle inequalities, each strut's COM offset, its transverse moment
    about its COM and 2 I_t - I_axial, the rotor inertia and the friction
    coefficients; in kg, kg m^2, m, N m, N m s/rad, each against a small
    margin, so that ``>= 0`` leaves the robot YAML's strict checks satisfied
    (``margins`` False: against zero, the strict conditions themselves).
    """
    return robot_form(params).margins(pi, margins)


def consistent_parameters(est, base, nominal_pi, params):
    """
    Return (pi (25,), whether the estimate was consistent as it came).

    Start: each identified base parameter's own standard parameter takes its
    estimate, every other standard parameter stays nominal
    (``BaseParameters.standard``). If that is consistent it is the answer;
    else ``consistency.nearest_consistent`` over the robot's form: nearest
    both the estimates (each base value weighed by 1 / its std) and the
    start (each standard parameter relative to its nominal magnitude), so
    that what the log leaves free stays near nominal.
    """
    values = np.where(est.identified, est.values, base.values(nominal_pi))
    start = base.standard(values, nominal_pi)
    form = robot_form(params)
    if form.margins(start).min() >= 0.0:
        return start, True
    rows = base.combination[est.identified]
    target = values[est.identified]
    std = np.where(np.isfinite(est.std[est.identified]), est.std[est.identified], np.inf)
    std = np.maximum(std, STD_FLOOR * np.abs(target).max())
    scale = np.maximum(np.abs(nominal_pi), START_SCALE * np.abs(nominal_pi).max())
    coefficients = slice(ROTOR.start, FRICTION.stop)
    scale[coefficients] = np.maximum(scale[coefficients], COEFFICIENT_SCALE)
    pi, _ = nearest_consistent(form, rows, target, std, start, scale)
    if form.margins(pi, floors=False).min() <= 0.0 and not form.strictly_consistent(pi):
        raise ValueError('no physically consistent model near the identified base parameters '
                         'was found (positive masses, inertia positive definite)')
    return pi, False


def platform_of(pi):
    """Return (mass [kg], COM (3,) [m], inertia about the COM (3, 3)) of standard pi."""
    return about_com(pi[PLATFORM])


def strut_of(pi, kind):
    """Return (mass, COM offset from the joint end, transverse inertia) of a strut kind."""
    return AxialBody.split(pi[{'platform_strut': PLATFORM_STRUT, 'base_strut': BASE_STRUT}[kind]])


@dataclass
class Identification:
    """What ``identify`` found."""

    names: tuple
    base: object                # regressor.BaseParameters
    nominal: np.ndarray         # (25,) standard parameters of the nominal model
    identified: np.ndarray      # (25,) the consistent identified model's
    std: np.ndarray             # (25,) nan where not identified
    is_identified: np.ndarray   # bool (25,)
    estimate: least_squares.Estimate
    consistent_as_estimated: bool
    motion: Motion
    fit: np.ndarray             # bool (M,): rows used for the fit (the rest held out)
    tau_nominal: np.ndarray     # (M, 4)
    tau_identified: np.ndarray  # (M, 4)
    rms_nominal: np.ndarray     # (4,) on the held-out rows
    rms_identified: np.ndarray  # (4,)
    unexcited: tuple            # base parameters the log does not determine (names)
    validate: float
    numerical_rank: int         # singular values above RANK_RTOL of the largest

    @property
    def noise(self):
        """
        Return the filtered torque's noise per actuator (4,) [N m] (``inband_noise``).

        At least ``NUMERICAL_FLOOR`` of the torque's RMS: what filtering and
        differentiation leave on a noise-free log.
        """
        rms = np.sqrt(np.mean(self.motion.tau ** 2, axis=0))
        return np.maximum(self.motion.noise, NUMERICAL_FLOOR * rms)

    @property
    def nothing_to_learn(self):
        """Whether the nominal model explains the held-out torque within its noise."""
        return bool(np.all(self.rms_nominal <= EXPLAINED * np.maximum(self.noise, 1e-300)))

    @property
    def worse_than_nominal(self):
        """Return the actuators whose held-out error is worse than nominal by more than noise."""
        return np.flatnonzero(self.rms_identified > self.rms_nominal + self.noise)

    @property
    def poorly_conditioned(self):
        """Whether the condition number passes ``POOR_CONDITION``."""
        return not self.estimate.condition <= POOR_CONDITION


def identify(model, t, q, tau, source, validate=VALIDATE, cutoff=CUTOFF, held=True):
    """
    Identify ``model``'s parameters from a checked log (t, q, tau): ``Identification``.

    The last ``validate`` fraction of the fitted rows is held out; ``cutoff``
    [Hz] and ``held`` as ``filtered_motion``. ``ValueError`` naming
    ``source`` when the log cannot be used.
    """
    if not 0.0 < validate < 1.0:
        raise ValueError(f'--validate must be in (0, 1), got {validate}')
    motion = filtered_motion(model, t, q, tau, source, cutoff, held=held)
    y, names = motion_regressor(model, motion)
    base = base_parameters(model)
    y_base = base.reduce(y)
    t_split = motion.t[0] + (1.0 - validate) * (motion.t[-1] - motion.t[0])
    fit = motion.t <= t_split
    if fit.sum() < MIN_FIT_ROWS or (~fit).sum() < 1:
        raise ValueError(f'{source}: too few rows to fit and to validate on')
    est = estimate(model, y_base[fit], motion.tau[fit], base)
    nominal = model.parameter_vector()
    pi, as_estimated = consistent_parameters(est, base, nominal, model.parameters)
    std = np.full(len(names), np.nan)
    std[base.columns] = est.std
    is_identified = np.zeros(len(names), dtype=bool)
    is_identified[base.columns] = est.identified
    tau_nominal = y @ nominal
    tau_identified = y @ pi
    out = ~fit

    def rms(pred):
        return np.sqrt(np.mean((pred[out] - motion.tau[out]) ** 2, axis=0))

    unexcited = tuple(name for name, ok in zip(base.names, est.identified) if not ok)
    return Identification(tuple(names), base, nominal, pi, std, is_identified, est,
                          as_estimated, motion, fit, tau_nominal, tau_identified,
                          rms(tau_nominal), rms(tau_identified), unexcited, validate,
                          est.fit.numerical_rank(RANK_RTOL))


# --- the payload -------------------------------------------------------------------------


def payload_magnitudes(params):
    """
    Return the typical size of each payload parameter (``payload.NAMES``): the platform's.

    m_p [kg], m_p L [kg m] and m_p L^2 [kg m^2] with L = |a_1| (the
    platform's radius): a payload of the platform's size is far above the
    excitation threshold.
    """
    m = params.platform_mass
    length = float(np.linalg.norm(params.platform_points[1]))
    return np.array([m] + [m * length] * 3 + [m * length * length] * 6)


def payload_residual(model, motion):
    """
    Return (Y_platform (M, 4, 10), r (M, 4)): r = tau - the robot's own model, at the rows.

    ``model`` the robot without a payload; the friction as ``motion_regressor``.
    """
    y, _ = motion_regressor(model, motion)
    own = y @ model.parameter_vector()
    return np.ascontiguousarray(y[..., PLATFORM]), motion.tau - own


@dataclass(frozen=True)
class PayloadEstimate:
    """
    A payload estimate: ``payload`` (consistent), the raw ``values`` (10,), ``std`` (10,).

    ``known`` (10,) bool: estimated (the rest stayed at the prior), ``rank``,
    ``condition``, ``as_estimated``: whether the raw values were already a
    rigid body (else ``payload`` is the nearest one), ``covariance`` (10, 10)
    of the raw values (nan where not estimated), ``z`` the projection's
    unconstrained parameters (None when it did not run; ``consistent_payload``).
    """

    payload: object
    values: np.ndarray
    std: np.ndarray
    known: np.ndarray
    rank: int
    condition: float
    as_estimated: bool
    covariance: np.ndarray
    z: np.ndarray = None

    @property
    def com_std(self):
        """
        Return the COM's standard deviations (3,) [m]: c = h / m to first order.

        nan when neither the mass nor that first moment was estimated.
        """
        m, h = self.values[0], self.values[1:4]
        if not m > 0.0:
            return np.full(3, np.nan)
        jac = np.zeros((3, 4))
        jac[:, 0] = -h / (m * m)
        jac[:, 1:] = np.eye(3) / m
        cov = self.covariance[:4, :4]
        known = self.known[:4]
        if not known.any():
            return np.full(3, np.nan)
        part = jac[:, known] @ cov[np.ix_(known, known)] @ jac[:, known].T
        out = np.sqrt(np.maximum(np.diag(part), 0.0))
        return np.where(known[0] | known[1:], out, np.nan)


def consistent_payload(fit, covariance, prior, params, last=None, max_nfev=200):
    """
    Return the ``PayloadEstimate`` of a ``least_squares.Fit`` (prior where not estimated).

    ``covariance`` (10, 10) of its values (``Fit.covariance``; nan where not
    estimated), ``prior`` (10,) the declared payload's standard parameters.
    Consistent as estimated: that payload. Else the prior's inertia about its
    own COM, carried to the estimated COM, stands in for the inertia not
    estimated, then (if the estimated tensor is no rigid body's) for the
    whole tensor; failing that, ``consistency.nearest_consistent`` (nearest
    the estimates by their std and the prior by ``payload_magnitudes``;
    from the ``z`` of ``last``, the previous ``PayloadEstimate`` of a
    sequence, when nearer; ``max_nfev`` its budget of evaluations).
    """
    std = np.sqrt(np.diag(covariance))
    start = np.where(fit.known, fit.values, prior)
    as_estimated = carried.is_consistent(start)
    if not as_estimated and fit.known[0] and start[0] > 0.0:
        # the prior's inertia about its own COM, carried to the estimated COM: for what was
        # not estimated (the prior about A0 belongs to the prior's mass and COM), then, if
        # the estimated inertia is no rigid body's, for the whole tensor
        _, _, own = about_com(prior)
        carried_prior = standard(start[0], start[1:4] / start[0], own)
        start = np.where(fit.known, fit.values, carried_prior)
        if not carried.is_consistent(start):
            known = fit.known.copy()
            known[4:] = False
            start = np.where(known, fit.values, carried_prior)
    z = None
    if carried.is_consistent(start):
        pi = start
    else:
        form = Form([carried.consistency_block()])
        magnitude = payload_magnitudes(params)
        target = fit.values[fit.known]
        spread = np.where(np.isfinite(std[fit.known]), std[fit.known], np.inf)
        spread = np.maximum(spread, STD_FLOOR * magnitude[fit.known])
        pi, z = nearest_consistent(form, np.eye(len(start))[fit.known], target, spread, start,
                                   magnitude, None if last is None else last.z, max_nfev)
    return PayloadEstimate(carried.Payload.from_standard(pi), fit.values, std, fit.known,
                           fit.rank, fit.condition, as_estimated, covariance, z)


def determined_payload_fit(equations, prior, magnitude, sigma, variance):
    """
    Solve a payload's normal equations, leaving at the prior what the rows barely determine.

    A parameter the rows excite so weakly that its standard deviation
    exceeds ``UNDETERMINED`` times its typical ``magnitude`` is not
    estimated (it would carry noise only); the others are solved again
    without it, until none is loose. The inertia tensor is estimated whole or not at all (part of
    a tensor beside the prior's is seldom a rigid body). ``sigma`` (4,) the
    actuators' weights' inverse [N m], ``variance`` the weighted residual
    variance per row. Returns (``least_squares.Fit``, its covariance).
    """
    excluded = np.zeros(len(prior), dtype=bool)
    inertia = slice(4, 10)
    for _ in range(len(prior)):           # each pass leaves more at the prior, or stops
        fit = equations.solve(prior, magnitude, sigma, exclude=excluded)
        cov = fit.covariance(variance)
        loose = fit.known & (np.sqrt(np.abs(np.diag(cov))) > UNDETERMINED * magnitude)
        if (loose | ~fit.known)[inertia].any():   # the tensor whole, or not at all
            loose[inertia] |= fit.known[inertia]
        if not loose.any():
            return fit, cov
        excluded |= loose
    return fit, cov


def estimate_payload(model, y_platform, residual, prior):
    """
    Solve residual (M, 4) = y_platform (M, 4, 10) @ pi_L: (``least_squares.Estimate``, payload).

    ``model`` the robot without payload, ``prior`` a ``Payload`` (what was
    declared); each actuator weighted by its residual
    (``least_squares.weighted_estimate``).
    """
    params = model.parameters
    magnitude = payload_magnitudes(params)
    est = least_squares.weighted_estimate(y_platform, residual, prior.standard(), magnitude)
    equations = least_squares.NormalEquations.of(y_platform, residual)
    fit, cov = determined_payload_fit(equations, prior.standard(), magnitude, est.sigma,
                                      est.variance)
    return est, consistent_payload(fit, cov, prior.standard(), params)
