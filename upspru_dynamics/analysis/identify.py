"""
``identify``: the robot's dynamic parameters from a log of actuator positions and torques.

The pipeline (doc/identification.md says why each step is as it is):

1. ``read_log``: a CSV (``t, q0..q3, tau0..tau3``; other columns ignored)
   or a bag (``bags.read_joint_log_bag``), checked by ``check_log``:
   finite values, t strictly increasing, at least ``MIN_SAMPLES`` samples
   over at least ``MIN_DURATION``; every refusal names the line (or the
   message) and the column.
2. ``filtered_motion``: q and tau through the same zero-phase low-pass
   filter (Butterworth, ``sosfiltfilt``); q's derivatives by 5-point central
   differences of the filtered q; the torque sample k, held by the drive
   from t_k to t_(k+1), is taken at the middle of its interval (half a
   sample later); the edges (the filter's transients) are dropped, and the
   rest thinned to about ``FIT_RATE``. The platform's pose and twist by
   ``RobotModel.forward_kinematics`` (each row from the previous one), its
   acceleration from J xdd = qdd - qdd_vel(x, xd).
3. ``estimate``: the regressor Y (``RobotModel.regressor``) reduced to the
   base parameters (``core.regressor.base_parameters``), every actuator's
   rows weighted by 1 / its residual's standard deviation (three passes:
   the first with its torque's RMS), columns scaled to unit norm; the base
   parameters the log excites and determines (``_independent_columns``) by
   least squares, the others at their nominal values; standard deviations
   from the residuals.
4. ``consistent_parameters``: the physically consistent standard parameters
   nearest those estimates (positive masses, inertia tensors positive
   definite and obeying the triangle inequalities, non-negative friction),
   by ``scipy.optimize`` when the plain estimate is not consistent.
5. ``run_identify``: DIR/robot_identified.yaml, DIR/identification.csv,
   DIR/residuals.png, all or nothing (``outdir.staged_directory``).
"""

import csv
from dataclasses import dataclass
import math
from pathlib import Path

import numpy as np

from .bags import is_bag, JOINT_NAMES, read_joint_log_bag
from .csv_io import CsvError
from .figures import pyplot
from .outdir import staged_directory
from ..core.csv_table import read_table
from ..core.model import RobotModel
from ..core.parameters import packaged_robot_yaml
from ..core.regressor import base_parameters, INDEX
from ..core.state import Column, PlatformState
from ..core.yaml12 import read_yaml_file
from ..logic.motion_file import first_not_increasing

#: Columns a CSV log must have.
LOG_COLUMNS = ('t',) + tuple(f'q{i}' for i in range(4)) + tuple(f'tau{i}' for i in range(4))
MIN_SAMPLES = 200
MIN_DURATION = 1.0          # [s]
#: Cut-off of the zero-phase low-pass filter [Hz] and its order (Butterworth, run twice).
CUTOFF = 15.0
ORDER = 4
#: Rows per second kept for the fit after filtering (the filtered signals are band limited).
FIT_RATE = 250.0
#: Dropped at each end after filtering [s] (the filter's start-up transients).
EDGE = 0.2
#: Distance (columns scaled to unit norm) below which a column of the weighted regressor
#: lies in the span of the columns already chosen: it is not identified.
RANK_TOLERANCE = 1e-5
#: A column whose weighted torque (parameter at its nominal magnitude) is below this
#: fraction of the weighted torque's norm is not excited (round-off of a motion at rest).
EXCITATION = 1e-6
#: Most points per curve of residuals.png.
PLOT_POINTS = 1500
#: Columns of identification.csv.
CSV_COLUMNS = ('parameter', 'nominal', 'identified', 'std', 'relative_std', 'identifiable')


@dataclass
class Log:
    """A measured log: t (N,) [s], q (N, 4) [m], tau (N, 4) [N m], where each row came from."""

    t: np.ndarray
    q: np.ndarray
    tau: np.ndarray
    lines: np.ndarray           # line of the CSV, or message number of the bag's topic
    unit: str                   # what ``lines`` count (``csv_io.CsvError``)
    source: str


def read_log(path, topic=None, joint_names=JOINT_NAMES):
    """Read a log (CSV or bag) and check it (``check_log``); ``ValueError`` naming the place."""
    if is_bag(path):
        t, q, tau, numbers, name = read_joint_log_bag(path, topic, joint_names)
        log = Log(t, q, tau, numbers, f'topic {name!r}, message', str(path))
    else:
        if topic is not None:
            raise ValueError(f'{path}: --topic applies to a bag, not to a CSV file')
        log = _read_log_csv(path)
    check_log(log)
    return log


def _read_log_csv(path):
    path = Path(path)
    header, header_line, rows, lines = read_table(path)
    if header is None:
        raise CsvError(path, 1, None, 'empty file: a header row is required with columns '
                       + ', '.join(LOG_COLUMNS))
    for name in LOG_COLUMNS:
        if name not in header:
            raise CsvError(path, header_line, name, f'missing required column {name!r} (a log '
                           'has ' + ', '.join(LOG_COLUMNS) + ')')
    index = [header.index(name) for name in LOG_COLUMNS]
    for row, line in zip(rows, lines):
        if len(row) != len(header):
            raise CsvError(path, line, None, f'{len(row)} fields, expected {len(header)} (as '
                           'the header)')
    values = np.empty((len(rows), len(index)))
    for r, (row, line) in enumerate(zip(rows, lines)):
        try:
            values[r] = [float(row[k]) for k in index]
        except ValueError:
            for name, k in zip(LOG_COLUMNS, index):
                try:
                    float(row[k])
                except ValueError:
                    raise CsvError(path, line, name,
                                   f'non-numeric value {row[k]!r}') from None
    return Log(values[:, 0], values[:, 1:5], values[:, 5:9], np.array(lines, dtype=int), 'line',
               str(path))


def check_log(log):
    """Refuse (``CsvError``) a non-finite value, a t not increasing, too few samples or seconds."""
    names = LOG_COLUMNS
    block = np.column_stack([log.t, log.q, log.tau])
    n = block.shape[0]
    where = log.lines if len(log.lines) else np.array([1])
    bad = ~np.isfinite(block)
    if bad.any():
        row, col = np.argwhere(bad)[0]
        raise CsvError(log.source, int(where[row]), names[col],
                       f'non-finite value {block[row, col]!r}', unit=log.unit)
    k = first_not_increasing(log.t)
    if k is not None:
        raise CsvError(log.source, int(where[k]), 't', f't = {log.t[k]!r} is not greater than '
                       f'the previous t = {log.t[k - 1]!r}: the time axis must be strictly '
                       'increasing', unit=log.unit)
    duration = float(log.t[-1] - log.t[0]) if n else 0.0
    if n < MIN_SAMPLES or duration < MIN_DURATION:
        last = int(where[-1]) if n else 1
        raise CsvError(log.source, last, None, f'{n} samples over {duration:g} s: a log '
                       f'needs at least {MIN_SAMPLES} samples and {MIN_DURATION:g} s',
                       unit=log.unit)


# --- filtering, differentiation, kinematics ------------------------------------------------


@dataclass
class Motion:
    """
    The filtered motion at the fitted rows.

    ``t`` (M,), ``states`` (M), ``tau`` (M, 4) the filtered torque,
    ``friction`` (M, 4, 2): per actuator the Coulomb and viscous regressor
    columns (tanh(G qd / w_s), G qd) computed at every logged sample and
    passed through the same filter as the torque; ``rows`` the log's rows,
    ``rate`` its sampling rate [Hz].
    """

    t: np.ndarray
    states: PlatformState
    tau: np.ndarray
    friction: np.ndarray
    rows: np.ndarray
    rate: float


def _uniform(log):
    """Return (t, q, tau, dt) on a uniform grid (resampled where the spacing varies > 1 %)."""
    t, q, tau = log.t, log.q, log.tau
    step = np.diff(t)
    dt = float(np.median(step))
    if np.all(np.abs(step - dt) <= 0.01 * dt):
        return t, q, tau, dt
    grid = t[0] + dt * np.arange(int(math.floor((t[-1] - t[0]) / dt)) + 1)
    q = np.column_stack([np.interp(grid, t, q[:, i]) for i in range(4)])
    tau = np.column_stack([np.interp(grid, t, tau[:, i]) for i in range(4)])
    return grid, q, tau, dt


def _central(x, dt):
    """First and second derivatives along axis 0: 5-point central differences (edges 3-point)."""
    d1 = np.gradient(x, dt, axis=0, edge_order=2)
    d2 = np.empty_like(x)
    d2[1:-1] = (x[2:] - 2.0 * x[1:-1] + x[:-2]) / dt ** 2
    d2[0], d2[-1] = d2[1], d2[-2]
    d1[2:-2] = (x[:-4] - 8.0 * x[1:-3] + 8.0 * x[3:-1] - x[4:]) / (12.0 * dt)
    d2[2:-2] = (-x[:-4] + 16.0 * x[1:-3] - 30.0 * x[2:-2] + 16.0 * x[3:-1] - x[4:]) \
        / (12.0 * dt ** 2)
    return d1, d2


def lowpass(x, rate, cutoff=CUTOFF, order=ORDER):
    """
    Zero-phase Butterworth low-pass of ``x`` (N, k) sampled at ``rate`` [Hz].

    ``scipy.signal.sosfiltfilt`` (second-order sections, forward and back;
    odd extension at the ends, whose transients ``filtered_motion`` drops).
    """
    from scipy.signal import butter, sosfiltfilt
    nyquist = 0.5 * rate
    if not 0.0 < cutoff < nyquist:
        raise ValueError(f'filter cut-off {cutoff:g} Hz must be below half the sampling rate '
                         f'({nyquist:g} Hz)')
    sos = butter(order, cutoff / nyquist, output='sos')
    return sosfiltfilt(sos, x, axis=0)


def filtered_motion(model, log, cutoff=CUTOFF, fit_rate=FIT_RATE, edge=EDGE, held=True):
    """
    Make the log's motion at the fitted rows (``Motion``): filtered, differentiated, solved.

    The torque sample k, held from t_k to t_(k+1), is shifted half a sample
    later (its mean with sample k - 1 at t_k) to sit with the derivatives of
    the sampled q (``held`` False: the torque is the instantaneous value at
    its sample, as an inverse-dynamics log has it, and is not shifted). The
    friction's regressor columns change fast where a motor reverses (the
    tanh's width is the smoothing speed), faster than
    the filter passes: they are computed at every sample and filtered as the
    torque is, so that both sides of tau = Y pi see the same filter. The
    rigid-body columns are smooth in the state and taken at the fitted rows.
    ``ValueError`` when forward kinematics fails on a row.
    """
    t, q, tau, dt = _uniform(log)
    rate = 1.0 / dt
    qf = lowpass(q, rate, cutoff)
    if held:
        tau = tau.copy()
        tau[1:] = 0.5 * (tau[1:] + tau[:-1])
    tauf = lowpass(tau, rate, cutoff)
    qd, qdd = _central(qf, dt)
    speed = model.transmission * qd
    friction = np.stack([np.tanh(speed / model.parameters.friction_smoothing), speed], axis=-1)
    friction = lowpass(friction.reshape(-1, 8), rate, cutoff).reshape(-1, 4, 2)
    skip = max(int(math.ceil(edge * rate)), 3)
    step = max(int(round(rate / fit_rate)), 1)
    rows = np.arange(skip, t.shape[0] - skip, step)
    if rows.size < 10:
        raise ValueError(f'{log.source}: too short for the filter ({t.shape[0]} samples, '
                         f'{2 * skip} dropped at the edges)')
    try:
        states = model.forward_kinematics(qf[rows], qd=qd[rows])
    except ValueError as exc:
        raise ValueError(f'{log.source}: forward kinematics of the logged positions: {exc}') \
            from None
    sol = model.solve_batch(states, parts=True)
    qdd_vel = sol.qdd_parts['velocity']
    xdd = np.linalg.solve(sol.jacobian, (qdd[rows] - qdd_vel)[..., None])[..., 0]
    data = states.data
    data[:, [Column.AZ, Column.DWX, Column.DWY, Column.DWZ]] = xdd
    return Motion(t[rows], PlatformState.from_array(data), tauf[rows], friction[rows], rows,
                  rate)


# --- estimation ----------------------------------------------------------------------------


@dataclass
class Estimate:
    """Base-parameter estimate: values (b,), std (b,), which are identified, the fit's figures."""

    base: object                # core.regressor.BaseParameters
    values: np.ndarray
    std: np.ndarray
    identified: np.ndarray      # bool (b,)
    rank: int
    condition: float
    sigma: np.ndarray           # (4,) residual std per actuator [N m] (the weights' inverse)


def estimate(model, y_base, tau, base):
    """
    Solve tau (M, 4) = y_base (M, 4, b) @ pi_base by weighted least squares: ``Estimate``.

    Rows of actuator i weigh 1 / sigma_i: first its torque's RMS, then its
    residual's standard deviation (three passes). Columns are scaled to unit
    norm. The base parameters estimated are those the rows excite
    (``EXCITATION``) and that are independent (``_independent_columns``: a
    column within ``RANK_TOLERANCE`` of the span of the others taken is
    not); the others keep their nominal values, and their std is nan. The solve uses the
    scaled normal equations (b x b; their condition is the square of the
    scaled regressor's, a few 1e5 for a good excitation).
    """
    nominal = base.values(model.parameter_vector())
    b = len(base)
    rms = np.sqrt(np.mean(tau ** 2, axis=0))
    floor = 1e-9 * max(float(rms.max()), 1e-300)
    sigma = np.maximum(rms, floor)
    magnitude = np.abs(nominal)
    for k, name in enumerate(base.standard_names):
        if magnitude[k] == 0.0:     # friction absent from the nominal model: 0.1 % of the torque
            magnitude[k] = 1e-3 * float(rms.max()) / (
                1.0 if 'coulomb' in name else model.parameters.friction_smoothing)
    values = nominal.copy()
    for _ in range(3):
        fit = _weighted_fit(y_base, tau, sigma, nominal, magnitude)
        values, known, rank = fit[0], fit[1], fit[2]
        residual = tau - np.einsum('mib,b->mi', y_base, values)
        sigma = np.maximum(np.sqrt(np.mean(residual ** 2, axis=0)), floor)
    values, known, rank, gram, norms, a, rhs = _weighted_fit(y_base, tau, sigma, nominal,
                                                             magnitude)
    std = np.full(b, np.nan)
    condition = math.inf
    if known.any():
        g = gram[np.ix_(known, known)]
        weighted = rhs - a @ values
        dof = max(a.shape[0] - int(known.sum()), 1)
        s2 = float(weighted @ weighted) / dof
        std[known] = np.sqrt(np.diag(np.linalg.inv(g)) * s2) / norms[known]
        eig = np.linalg.eigvalsh(g)
        condition = math.sqrt(eig[-1] / eig[0]) if eig[0] > 0 else math.inf
    return Estimate(base, values, std, known, rank, condition, sigma)


def _independent_columns(gram, candidates):
    """
    Choose independent columns greedily (Cholesky with pivoting of the scaled Gram matrix).

    Each step takes the candidate farthest from the span of those taken (its
    remaining diagonal: the squared distance, columns of unit norm) and stops
    when that distance is below ``RANK_TOLERANCE``: the same choice as a QR
    factorisation with column pivoting. Returns the chosen columns (bool).
    """
    g = np.where(np.outer(candidates, candidates), gram, 0.0)
    b = g.shape[0]
    chosen = np.zeros(b, dtype=bool)
    lower = np.zeros((b, b))
    remaining = np.where(candidates, np.diag(g).copy(), 0.0)
    for step in range(b):
        k = int(np.argmax(np.where(chosen, -np.inf, remaining)))
        if chosen[k] or remaining[k] < RANK_TOLERANCE ** 2:
            break
        chosen[k] = True
        pivot = math.sqrt(remaining[k])
        column = (g[:, k] - lower[:, :step] @ lower[k, :step]) / pivot
        column[chosen] = np.where(np.arange(b)[chosen] == k, pivot, column[chosen])
        lower[:, step] = np.where(chosen & (np.arange(b) != k), 0.0, column)
        remaining = np.where(chosen, 0.0, remaining - lower[:, step] ** 2)
    return chosen


def _weighted_fit(y_base, tau, sigma, nominal, magnitude):
    """
    One weighted, column-scaled least-squares solve: (values, known, rank, ...).

    A column is excited when its weighted norm times the parameter's
    ``magnitude`` reaches ``EXCITATION`` times the weighted torque's norm
    (at rest the velocity and acceleration columns hold only round-off).
    """
    b = y_base.shape[-1]
    a = (y_base / sigma[None, :, None]).reshape(-1, b)
    rhs = (tau / sigma).reshape(-1)
    norms = np.linalg.norm(a, axis=0)
    excited = norms * magnitude >= EXCITATION * max(float(np.linalg.norm(rhs)), 1e-300)
    safe = np.where(excited, norms, 1.0)
    scaled = np.where(excited, a / safe, 0.0)
    gram = scaled.T @ scaled
    known = _independent_columns(gram, excited)
    rank = int(known.sum())
    values = nominal.copy()
    if known.any():
        rest = rhs - a[:, ~known] @ nominal[~known]
        g = gram[np.ix_(known, known)]
        theta = np.linalg.solve(g, scaled[:, known].T @ rest)
        values[known] = theta / safe[known]
    return values, known, rank, gram, safe, a, rhs


# --- physical consistency ------------------------------------------------------------------


def _platform(pi):
    """(mass, COM (3,), inertia about the COM (3, 3)) of standard parameters."""
    m = pi[INDEX['platform.mass']]
    first = pi[[INDEX['platform.mx'], INDEX['platform.my'], INDEX['platform.mz']]]
    ixx, ixy, ixz, iyy, iyz, izz = (pi[INDEX[f'platform.{k}']]
                                    for k in ('ixx', 'ixy', 'ixz', 'iyy', 'iyz', 'izz'))
    about_a0 = np.array([[ixx, ixy, ixz], [ixy, iyy, iyz], [ixz, iyz, izz]])
    com = first / m if m > 0 else np.zeros(3)
    return m, com, about_a0 - m * ((com @ com) * np.eye(3) - np.outer(com, com))


def _strut(pi, kind):
    """(mass, COM offset from its joint end, transverse inertia about the COM) of a strut kind."""
    m = pi[INDEX[f'{kind}.mass']]
    first = pi[INDEX[f'{kind}.first_moment']]
    offset = first / m if m > 0 else 0.0
    return m, offset, pi[INDEX[f'{kind}.inertia']] - m * offset * offset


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
    m, _, inertia = _platform(pi)
    moments = np.linalg.eigvalsh(0.5 * (inertia + inertia.T))
    scale = max(float(np.abs(params.platform_inertia).max()), 1e-12) * (1.0 if margins else 0.0)
    out = [m - 1e-6 * params.platform_mass]
    out += list(moments - 1e-6 * scale)
    a, b, c = moments
    out += [a + b - c - 1e-9 * scale, a + c - b - 1e-9 * scale, b + c - a - 1e-9 * scale]
    for kind, nominal in (('platform_strut', params.platform_strut_inertia),
                          ('base_strut', params.base_strut_inertia)):
        ms, offset, transverse = _strut(pi, kind)
        nominal_mass = getattr(params, f'{kind}_mass') * (1.0 if margins else 0.0)
        small = nominal[0] * (1.0 if margins else 0.0)
        out += [ms - 1e-6 * nominal_mass, offset, transverse - 1e-6 * small,
                2.0 * transverse - nominal[2] - 1e-9 * small]
    out.append(pi[INDEX['rotor_inertia']])
    out += list(pi[INDEX['friction.coulomb0']:INDEX['friction.viscous3'] + 1])
    return np.array(out, dtype=float)


def consistent_parameters(est, nominal_pi, params):
    """
    Return standard parameters (25,), physically consistent, near the identified base values.

    Start: each identified base parameter's own standard parameter takes its
    estimate, every other standard parameter stays nominal
    (``BaseParameters.standard``). If that is consistent it is the answer.
    Else the parameters are written in a form that is consistent by
    construction (``_Consistent``: the platform's pseudo-inertia matrix as
    L L^T, the struts' mass, COM offset and inertia margins, the rotor
    inertia and the friction as squares) and ``scipy.optimize.least_squares``
    finds the point nearest both the estimates (each base value weighed by
    1 / its std) and the start (each standard parameter relative to its
    nominal magnitude), so that what the log leaves free stays near nominal.
    Returns (pi, whether the start was consistent).
    """
    from scipy.optimize import least_squares
    base = est.base
    values = np.where(est.identified, est.values, base.values(nominal_pi))
    start = base.standard(values, nominal_pi)
    if constraint_values(start, params).min() >= 0.0:
        return start, True
    form = _Consistent(params)
    rows = base.combination[est.identified]
    target = values[est.identified]
    std = np.where(np.isfinite(est.std[est.identified]), est.std[est.identified], np.inf)
    std = np.maximum(std, 1e-9 * np.abs(target).max())
    scale = np.maximum(np.abs(nominal_pi), 1e-3 * np.abs(nominal_pi).max())
    scale[INDEX['friction.coulomb0']:] = np.maximum(scale[INDEX['friction.coulomb0']:], 1e-4)

    def residual(z):
        pi = form.pi(z)
        return np.concatenate([(rows @ pi - target) / std, (pi - start) / scale])

    result = least_squares(residual, form.z(start), method='trf', x_scale='jac',
                           xtol=1e-10, ftol=1e-10, gtol=1e-10, max_nfev=200)
    pi = form.pi(result.x)
    if constraint_values(pi, params, margins=False).min() <= 0.0 and \
            not _strictly_consistent(pi, params):
        raise ValueError('no physically consistent model near the identified base parameters '
                         'was found (positive masses, inertia positive definite)')
    return pi, False


def _strictly_consistent(pi, params):
    """Masses and moments > 0, triangle inequalities and the rest >= 0 (to round-off)."""
    values = constraint_values(pi, params, margins=False)
    m, _, inertia = _platform(pi)
    moments = np.linalg.eigvalsh(0.5 * (inertia + inertia.T))
    positive = [m, *moments] + [pi[INDEX[f'{k}.mass']] for k in ('platform_strut', 'base_strut')]
    return min(positive) > 0.0 and values.min() >= -1e-12 * max(float(moments.max()), 1e-12)


class _Consistent:
    """
    Standard parameters from unconstrained z, physically consistent for every z.

    Platform: the pseudo-inertia matrix [[Sigma, h], [h^T, m]] = L L^T (L lower
    triangular, 10 values; Sigma = tr(I)/2 E - I about A0, h the first moments):
    positive definite exactly when the mass is positive and the inertia about
    the COM is positive definite and obeys the triangle inequalities. Struts:
    m = u^2, COM offset = v^2, transverse inertia about the COM = I_axial / 2 +
    w^2 (so 2 I_t >= I_axial). Rotor inertia and friction: squares.
    """

    _TRI = np.tril_indices(4)

    def __init__(self, params):
        self.params = params
        self.eps = 1e-9

    def pi(self, z):
        p = self.params
        out = np.zeros(len(INDEX))
        lower = np.zeros((4, 4))
        lower[self._TRI] = z[:10]
        j = lower @ lower.T
        sigma, h, m = j[:3, :3], j[:3, 3], j[3, 3]
        inertia = np.trace(sigma) * np.eye(3) - sigma
        out[INDEX['platform.mass']] = m
        out[[INDEX['platform.mx'], INDEX['platform.my'], INDEX['platform.mz']]] = h
        for (r, c), name in zip(((0, 0), (0, 1), (0, 2), (1, 1), (1, 2), (2, 2)),
                                ('ixx', 'ixy', 'ixz', 'iyy', 'iyz', 'izz')):
            out[INDEX[f'platform.{name}']] = inertia[r, c]
        k = 10
        for kind, nominal in (('platform_strut', p.platform_strut_inertia),
                              ('base_strut', p.base_strut_inertia)):
            u, v, w = z[k:k + 3]
            mass, offset = u * u + self.eps, v * v
            transverse = 0.5 * nominal[2] * (1.0 + 1e-6) + w * w
            out[INDEX[f'{kind}.mass']] = mass
            out[INDEX[f'{kind}.first_moment']] = mass * offset
            out[INDEX[f'{kind}.inertia']] = transverse + mass * offset * offset
            k += 3
        rest = slice(INDEX['rotor_inertia'], INDEX['friction.viscous3'] + 1)
        out[rest] = z[k:] ** 2
        return out

    def z(self, pi):
        """Return a z whose parameters are near pi (pi projected onto the consistent set)."""
        p = self.params
        m, com, _ = _platform(pi)
        about_a0 = np.array([[pi[INDEX['platform.ixx']], pi[INDEX['platform.ixy']],
                              pi[INDEX['platform.ixz']]],
                             [pi[INDEX['platform.ixy']], pi[INDEX['platform.iyy']],
                              pi[INDEX['platform.iyz']]],
                             [pi[INDEX['platform.ixz']], pi[INDEX['platform.iyz']],
                              pi[INDEX['platform.izz']]]])
        sigma = 0.5 * np.trace(about_a0) * np.eye(3) - about_a0
        h = pi[[INDEX['platform.mx'], INDEX['platform.my'], INDEX['platform.mz']]]
        j = np.zeros((4, 4))
        j[:3, :3], j[:3, 3], j[3, :3], j[3, 3] = sigma, h, h, max(m, 1e-6)
        eig, vec = np.linalg.eigh(j)
        floor = 1e-6 * max(float(eig.max()), 1e-12)
        j = (vec * np.maximum(eig, floor)) @ vec.T
        z = list(np.linalg.cholesky(j)[self._TRI])
        for kind, nominal in (('platform_strut', p.platform_strut_inertia),
                              ('base_strut', p.base_strut_inertia)):
            mass, offset, transverse = _strut(pi, kind)
            mass = max(mass, 1e-6 * getattr(p, f'{kind}_mass'))
            z += [math.sqrt(mass), math.sqrt(max(offset, 0.0)),
                  math.sqrt(max(transverse - 0.5 * nominal[2] * (1.0 + 1e-6), 0.0))]
        rest = pi[INDEX['rotor_inertia']:INDEX['friction.viscous3'] + 1]
        z += list(np.sqrt(np.maximum(rest, 0.0)))
        return np.array(z)


# --- the robot YAML of the identified model ------------------------------------------------


def identified_yaml(config_path, pi, params):
    """Return the ``config_path`` robot YAML's text with the values of standard parameters pi."""
    import yaml
    data = read_yaml_file(config_path, 'robot model file')
    m, com, inertia = _platform(pi)
    platform = data.setdefault('platform', {})
    platform.pop('solid', None)
    platform.update(mass=float(m), com=[float(v) for v in com],
                    inertia=[[float(v) for v in row] for row in 0.5 * (inertia + inertia.T)])
    for kind in ('platform_strut', 'base_strut'):
        ms, offset, transverse = _strut(pi, kind)
        axial = float(getattr(params, f'{kind}_inertia')[2])
        node = data.setdefault(kind, {})
        node.pop('solid', None)
        node.update(mass=float(ms), com_offset=float(offset),
                    inertia=[float(transverse), float(transverse), axial])
    actuator = data.setdefault('actuator', {})
    actuator['rotor_inertia'] = float(pi[INDEX['rotor_inertia']])
    coulomb = [float(pi[INDEX[f'friction.coulomb{i}']]) for i in range(4)]
    viscous = [float(pi[INDEX[f'friction.viscous{i}']]) for i in range(4)]
    actuator['friction'] = {'coulomb': coulomb, 'viscous': viscous,
                            'smoothing': float(params.friction_smoothing)}
    head = (f'# Identified by `upspru_dynamics identify` from {config_path}: the masses, '
            'COMs, inertias\n# (about each COM), rotor inertia and friction are the '
            "identified model's; the rest\n# is the configuration's. Inertia tensors "
            'are full 3 x 3 in {P} [kg m^2]. SI units.\n')
    return head + yaml.safe_dump(data, sort_keys=False, default_flow_style=None, width=99)


# --- the whole command ---------------------------------------------------------------------


@dataclass
class Identification:
    """What ``identify`` found (see ``run_identify``)."""

    names: tuple
    nominal: np.ndarray         # (25,) standard parameters of the --config model
    identified: np.ndarray      # (25,) the consistent identified model's
    std: np.ndarray             # (25,) nan where not identified
    is_identified: np.ndarray   # bool (25,)
    estimate: Estimate
    consistent_as_estimated: bool
    motion: Motion
    fit: np.ndarray             # bool (M,): rows used for the fit (the rest held out)
    tau_nominal: np.ndarray     # (M, 4)
    tau_identified: np.ndarray  # (M, 4)
    rms_nominal: np.ndarray     # (4,) on the held-out rows
    rms_identified: np.ndarray  # (4,)
    unexcited: tuple            # base parameters the log does not determine (names)
    validate: float


def motion_regressor(model, motion):
    """
    Return Y (M, 4, 25) and the names at the fitted rows (the friction columns filtered).

    The friction columns are replaced by ``motion.friction`` (the same
    columns, computed at every sample and filtered like the torque).
    """
    y, names = model.regressor(motion.states)
    for i in range(4):
        y[:, i, INDEX[f'friction.coulomb{i}']] = motion.friction[:, i, 0]
        y[:, i, INDEX[f'friction.viscous{i}']] = motion.friction[:, i, 1]
    return y, names


def identify(model, log, validate=0.2, cutoff=CUTOFF, held=True):
    """Identify ``model``'s parameters from ``log`` (a checked ``Log``): ``Identification``."""
    if not 0.0 < validate < 1.0:
        raise ValueError(f'--validate must be in (0, 1), got {validate}')
    motion = filtered_motion(model, log, cutoff, held=held)
    y, names = motion_regressor(model, motion)
    base = base_parameters(model)
    y_base = base.reduce(y)
    t_split = motion.t[0] + (1.0 - validate) * (motion.t[-1] - motion.t[0])
    fit = motion.t <= t_split
    if fit.sum() < 10 or (~fit).sum() < 1:
        raise ValueError(f'{log.source}: too few rows to fit and to validate on')
    est = estimate(model, y_base[fit], motion.tau[fit], base)
    nominal = model.parameter_vector()
    pi, as_estimated = consistent_parameters(est, nominal, model.parameters)
    std = np.full(len(names), np.nan)
    std[base.columns] = est.std
    is_identified = np.zeros(len(names), dtype=bool)
    is_identified[base.columns] = est.identified
    tau_nominal = y @ nominal
    tau_identified = y @ pi
    held = ~fit

    def rms(pred):
        return np.sqrt(np.mean((pred[held] - motion.tau[held]) ** 2, axis=0))

    unexcited = tuple(name for name, ok in zip(base.names, est.identified) if not ok)
    return Identification(tuple(names), nominal, pi, std, is_identified, est, as_estimated,
                          motion, fit, tau_nominal, tau_identified, rms(tau_nominal),
                          rms(tau_identified), unexcited, validate)


def identification_rows(ident):
    """Rows of identification.csv (``CSV_COLUMNS``), one per standard parameter."""
    rows = []
    for k, name in enumerate(ident.names):
        value, std = float(ident.identified[k]), float(ident.std[k])
        rel = std / abs(value) if math.isfinite(std) and value != 0.0 else math.nan
        rows.append((name, repr(float(ident.nominal[k])), repr(value), repr(std), repr(rel),
                     'true' if ident.is_identified[k] else 'false'))
    return rows


def residual_figure(path, ident):
    """Per actuator its own axis: measured (filtered) torque, nominal and identified model's."""
    plt = pyplot()
    motion = ident.motion
    every = max(1, motion.t.shape[0] // PLOT_POINTS)
    t = motion.t[::every]
    fig, axes = plt.subplots(4, 1, figsize=(10.0, 10.0), dpi=100, sharex=True)
    try:
        t_split = motion.t[ident.fit][-1]
        for i, ax in enumerate(axes):
            ax.plot(t, motion.tau[::every, i], color='black', linewidth=1.4,
                    label='measured (filtered)')
            ax.plot(t, ident.tau_nominal[::every, i], color='tab:red', linewidth=0.9,
                    label=f'nominal: held-out RMS {ident.rms_nominal[i]:.3g} N m')
            ax.plot(t, ident.tau_identified[::every, i], color='tab:blue', linewidth=0.9,
                    linestyle='--',
                    label=f'identified: held-out RMS {ident.rms_identified[i]:.3g} N m')
            ax.axvspan(t_split, motion.t[-1], color='grey', alpha=0.15)
            ax.set_ylabel(f'tau{i} [N m]')
            ax.set_title(f'actuator {i}', fontsize=10)
            ax.grid(True, alpha=0.3)
            ax.legend(fontsize=8, loc='upper right')
        axes[-1].set_xlabel('t [s] (shaded: held out for validation)')
        fig.suptitle('Motor torque: measured against the nominal and the identified model')
        fig.subplots_adjust(left=0.09, right=0.98, bottom=0.06, top=0.94, hspace=0.3)
        fig.savefig(path)
    finally:
        plt.close(fig)
    return path


def run_identify(log_path, directory, config=None, topic=None, joint_names=JOINT_NAMES,
                 validate=0.2, cutoff=CUTOFF, held=True):
    """
    Identify from ``log_path`` and write DIR's three files together; return a summary dict.

    ``config``: the robot YAML of the nominal model (default: the packaged
    one), whose other values the identified YAML keeps. Summary: ``result``
    (``Identification``), ``paths``, ``yaml`` (the path).
    """
    config_path = Path(config) if config else packaged_robot_yaml()
    model = RobotModel.from_yaml(config_path)
    log = read_log(log_path, topic, joint_names)
    ident = identify(model, log, validate, cutoff, held)
    text = identified_yaml(config_path, ident.identified, model.parameters)
    names = ('robot_identified.yaml', 'identification.csv', 'residuals.png')
    with staged_directory(directory) as stage:
        (stage / names[0]).write_text(text)
        check = RobotModel.from_yaml(stage / names[0])
        if not np.allclose(check.parameter_vector(), ident.identified, rtol=1e-9,
                           atol=1e-15):
            raise RuntimeError('the identified robot YAML does not read back as identified')
        with open(stage / names[1], 'w', newline='') as out:
            writer = csv.writer(out, lineterminator='\n')
            writer.writerow(CSV_COLUMNS)
            writer.writerows(identification_rows(ident))
        residual_figure(stage / names[2], ident)
    return {'result': ident, 'paths': [Path(directory) / n for n in names],
            'yaml': Path(directory) / names[0], 'samples': log.t.shape[0]}


def format_report(summary):
    """Text for stdout: rank, condition number, held-out RMS per actuator, unexcited ones."""
    ident = summary['result']
    est = ident.estimate
    lines = [f'rank {est.rank} of {len(est.base)} base parameters ({len(ident.names)} '
             'standard)',
             f'condition number {est.condition:.4g} (weighted, columns scaled to unit norm)',
             f'held-out RMS torque error, last {ident.validate:g} of the log [N m]:',
             f'{"actuator":>8}  {"nominal":>12}  {"identified":>12}  {"ratio":>8}']
    for i in range(4):
        n, d = ident.rms_nominal[i], ident.rms_identified[i]
        lines.append(f'{i:>8}  {n:12.4e}  {d:12.4e}  {n / d if d > 0 else math.inf:7.1f}x')
    if ident.unexcited:
        lines.append('not excited by this log (kept nominal, identifiable false): '
                     + ', '.join(ident.unexcited))
    if not ident.consistent_as_estimated:
        lines.append('the estimate was not physically consistent: the nearest consistent '
                     'model was written')
    return '\n'.join(lines)
