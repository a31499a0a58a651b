"""
``identify``: the robot's dynamic parameters from a log of actuator positions and torques.

The estimation is the core's (``core.identification``: filtering,
differentiation, weighted least squares, physical consistency); this module
reads the log, writes the results and reports (doc/identification.md):

1. ``read_log``: a CSV (``t, q0..q3, tau0..tau3``; other columns ignored)
   or a bag (``bags.read_joint_log_bag``), checked by ``check_log``:
   finite values, t strictly increasing, at least ``MIN_SAMPLES`` samples
   over at least ``MIN_DURATION``; every refusal names the line (or the
   message) and the column.
2. ``identify``: ``core.identification.identify`` on the log.
3. ``run_identify``: DIR/robot_identified.yaml (``identified_yaml``),
   DIR/identification.csv, DIR/residuals.png, all or nothing
   (``outdir.staged_directory``); ``format_report`` for stdout.
"""

from contextlib import contextmanager
import csv
from dataclasses import dataclass
import math
from pathlib import Path
import re

import numpy as np

from .bags import is_bag, read_joint_log_bag
from .csv_io import CsvError
from .figures import pyplot
from .outdir import staged_directory
from ..core.checks import MAX_MAGNITUDE
from ..core.csv_table import read_columns, time_axis_problem
from ..core.friction import Friction
from ..core.identification import CUTOFF, estimate_payload, EXPLAINED, filtered_motion, \
    identify as core_identify, LogSampleError, payload_residual, platform_of, POOR_CONDITION, \
    RANK_RTOL, strut_of, VALIDATE
from ..core.model import RobotModel
from ..core.parameters import packaged_robot_yaml
from ..core.payload import NAMES as PAYLOAD_NAMES, Payload
from ..core.regressor import FRICTION, ROTOR
from ..core.units import JOINT_NAMES
from ..core.yaml12 import read_yaml_file

#: Columns a CSV log must have.
LOG_COLUMNS = ('t',) + tuple(f'q{i}' for i in range(4)) + tuple(f'tau{i}' for i in range(4))
MIN_SAMPLES = 200
MIN_DURATION = 1.0          # [s]
#: The identified robot YAML must read back as identified within these (relative, [SI]).
READBACK_RTOL, READBACK_ATOL = 1e-9, 1e-15
#: Most points per curve of residuals.png.
PLOT_POINTS = 1500
#: Columns of payload.csv (``identify --payload``).
PAYLOAD_CSV_COLUMNS = ('parameter', 'value', 'std', 'identifiable')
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
    _, values, lines = read_columns(path, LOG_COLUMNS, error=CsvError)
    return Log(values[:, 0], values[:, 1:5], values[:, 5:9], lines, 'line', str(path))


def check_log(log, max_magnitude=MAX_MAGNITUDE):
    """
    Refuse (``CsvError``) a bad value, time axis or length of log, naming where it is.

    A non-finite value or one beyond ``max_magnitude`` (the core's bound); a
    time axis the readers refuse (``time_axis_problem``: not increasing, an
    absurd t or gap) or too uneven to resample (more than twice its samples
    on its median step); too few samples or seconds.
    """
    names = LOG_COLUMNS
    block = np.column_stack([log.t, log.q, log.tau])
    n = block.shape[0]
    where = log.lines if len(log.lines) else np.array([1])
    bad = ~np.isfinite(block)
    bad[:, 1:] |= ~(np.abs(block[:, 1:]) <= max_magnitude)
    if bad.any():
        row, col = np.argwhere(bad)[0]
        value = float(block[row, col])
        what = f'non-finite value {value!r}' if not math.isfinite(value) else \
            f'value {value!r} is too large (|value| > {max_magnitude:g})'
        raise CsvError(log.source, int(where[row]), names[col], what, unit=log.unit)
    problem = time_axis_problem(log.t, lambda k: f' ({log.unit} {where[k]})')
    if problem is not None:
        raise CsvError(log.source, int(where[problem[0]]), 't', problem[1], unit=log.unit)
    duration = float(log.t[-1] - log.t[0]) if n else 0.0
    if n < MIN_SAMPLES or duration < MIN_DURATION:
        last = int(where[-1]) if n else 1
        raise CsvError(log.source, last, None, f'{n} samples over {duration:g} s: a log '
                       f'needs at least {MIN_SAMPLES} samples and {MIN_DURATION:g} s',
                       unit=log.unit)
    step = float(np.median(np.diff(log.t)))
    if duration / step + 1 > 2 * n:
        raise CsvError(log.source, int(where[-1]), 't', f'{n} samples over {duration:g} s '
                       f'are too uneven: on the median step {step:g} s the log would have '
                       f'{duration / step + 1:,.0f} samples, more than twice as many',
                       unit=log.unit)


# --- the robot YAML of the identified model ------------------------------------------------


def identified_yaml(config_path, pi, params):
    """Return the ``config_path`` robot YAML's text with the values of standard parameters pi."""
    import yaml
    data = read_yaml_file(config_path, 'robot model file')
    carried = data.pop('payload', None)       # the identified platform holds what it carried
    m, com, inertia = platform_of(pi)
    platform = data.setdefault('platform', {})
    platform.pop('solid', None)
    platform.update(mass=float(m), com=[float(v) for v in com],
                    inertia=[[float(v) for v in row] for row in 0.5 * (inertia + inertia.T)])
    for kind in ('platform_strut', 'base_strut'):
        ms, offset, transverse = strut_of(pi, kind)
        axial = float(getattr(params, f'{kind}_inertia')[2])
        node = data.setdefault(kind, {})
        node.pop('solid', None)
        node.update(mass=float(ms), com_offset=float(offset),
                    inertia=[float(transverse), float(transverse), axial])
    actuator = data.setdefault('actuator', {})
    actuator['rotor_inertia'] = float(pi[ROTOR][0])
    actuator['friction'] = Friction.from_values(pi[FRICTION],
                                                params.friction.smoothing).yaml_node()
    head = (f'# Identified by `upspru_dynamics identify` from {config_path}: the masses, '
            'COMs, inertias\n# (about each COM), rotor inertia and friction are the '
            "identified model's; the rest\n# is the configuration's. Inertia tensors "
            'are full 3 x 3 in {P} [kg m^2]. SI units.\n')
    if carried is not None:
        head += ('# The payload of the configuration is part of the identified platform '
                 '(no payload: section).\n')
    return head + yaml.safe_dump(data, sort_keys=False, default_flow_style=None, width=99)


# --- the whole command ---------------------------------------------------------------------


@contextmanager
def located(log):
    """Turn the core's failure at a sample of the filtered ``log`` into a CsvError at its line."""
    try:
        yield
    except LogSampleError as exc:
        if exc.sample is None:
            raise
        column = re.search(r'\b(q[0-3])\b', exc.problem)
        near = '' if exc.near is None else f' (at t = {exc.near:.6g} s, after filtering)'
        raise CsvError(log.source, int(log.lines[exc.sample]), column and column.group(1),
                       exc.problem + near, unit=log.unit) from None


def identify(model, log, validate=VALIDATE, cutoff=CUTOFF, held=True):
    """Identify ``model``'s parameters from ``log`` (a checked ``Log``): ``Identification``."""
    with located(log):
        return core_identify(model, log.t, log.q, log.tau, log.source, validate, cutoff, held)


def identification_rows(ident):
    """Rows of identification.csv (``CSV_COLUMNS``), one per standard parameter."""
    rows = []
    for k, name in enumerate(ident.names):
        value, std = float(ident.identified[k]), float(ident.std[k])
        rel = std / abs(value) if math.isfinite(std) and value != 0.0 else math.nan
        rows.append((name, repr(float(ident.nominal[k])), repr(value), repr(std), repr(rel),
                     'true' if ident.is_identified[k] else 'false'))
    return rows


def residual_figure(path, t, measured, models, t_split, title):
    """
    Per actuator its own axis: the measured (filtered) torque and each model's prediction.

    ``t`` (M,) [s], ``measured`` (M, 4) [N m], ``models``: (label, prediction
    (M, 4), held-out RMS (4,)) each; the time after ``t_split`` is shaded
    (held out for validation).
    """
    plt = pyplot()
    every = max(1, t.shape[0] // PLOT_POINTS)
    styles = (('tab:red', '-'), ('tab:blue', '--'), ('tab:green', ':'))
    fig, axes = plt.subplots(4, 1, figsize=(12.5, 10.0), dpi=100, sharex=True)  # + legends
    try:
        for i, ax in enumerate(axes):
            ax.plot(t[::every], measured[::every, i], color='black', linewidth=1.4,
                    label='measured (filtered)')
            for (label, prediction, rms), (color, style) in zip(models, styles):
                ax.plot(t[::every], prediction[::every, i], color=color, linewidth=0.9,
                        linestyle=style, label=f'{label}: held-out RMS {rms[i]:.3g} N m')
            ax.axvspan(t_split, t[-1], color='grey', alpha=0.15)
            ax.set_ylabel(f'tau{i} [N m]')
            ax.set_title(f'actuator {i}', fontsize=10)
            ax.grid(True, alpha=0.3)
            ax.legend(fontsize=8, loc='upper left', bbox_to_anchor=(1.01, 1.0))  # off the data
        axes[-1].set_xlabel('t [s] (shaded: held out for validation)')
        fig.suptitle(title)
        fig.subplots_adjust(left=0.09, right=0.70, bottom=0.06, top=0.94, hspace=0.3)
        fig.savefig(path)
    finally:
        plt.close(fig)
    return path


def run_identify(log_path, directory, config=None, topic=None, joint_names=JOINT_NAMES,
                 validate=VALIDATE, cutoff=CUTOFF, held=True, force=False):
    """
    Identify from ``log_path`` and write DIR's three files together; return a summary dict.

    ``config``: the robot YAML of the nominal model (default: the packaged
    one), whose other values the identified YAML keeps. A model that
    predicts the held-out part worse than the nominal one by more than the
    noise is refused (``ValueError``, nothing written) unless ``force``.
    Summary: ``result`` (``Identification``), ``paths``, ``yaml`` (the path).
    """
    config_path = Path(config) if config else packaged_robot_yaml()
    model = RobotModel.from_yaml(config_path)
    log = read_log(log_path, topic, joint_names)
    ident = identify(model, log, validate, cutoff, held)
    worse = ident.worse_than_nominal
    if worse.size and not force:
        i = int(worse[0])
        raise ValueError(
            f'{log_path}: ' + ('the nominal model already explains this log within its '
                               'noise (nothing to learn from it), and ' if
                               ident.nothing_to_learn else '')
            + f'the identified model predicts the held-out part worse than the nominal one '
            f'(actuator {i}: {ident.rms_identified[i]:.3g} against '
            f'{ident.rms_nominal[i]:.3g} N m, noise {ident.noise[i]:.3g} N m): not written '
            '(--force writes it anyway)' + (
                '; the log is poorly conditioned: record an excitation motion (excite)'
                if ident.poorly_conditioned else ''))
    text = identified_yaml(config_path, ident.identified, model.parameters)

    def check(path):
        read = RobotModel.from_yaml(path)
        if not np.allclose(read.parameter_vector(), ident.identified, rtol=READBACK_RTOL,
                           atol=READBACK_ATOL):
            raise RuntimeError('the identified robot YAML does not read back as identified')

    motion = ident.motion
    figure = (motion.t, motion.tau, (('nominal', ident.tau_nominal, ident.rms_nominal),
                                     ('identified', ident.tau_identified, ident.rms_identified)),
              motion.t[ident.fit][-1],
              'Motor torque: measured against the nominal and the identified model')
    names = ('robot_identified.yaml', 'identification.csv', 'residuals.png')
    write_outputs(directory, names, text, check, CSV_COLUMNS, identification_rows(ident), figure)
    return {'result': ident, 'paths': [Path(directory) / n for n in names],
            'yaml': Path(directory) / names[0], 'samples': log.t.shape[0]}


def write_outputs(directory, names, text, check, columns, rows, figure):
    """
    Write DIR's three files together or not at all (``outdir.staged_directory``).

    ``names``: the YAML, the CSV and the figure; ``text`` the YAML's, checked
    by ``check(path)`` once written; the CSV's ``columns`` and ``rows``;
    ``figure`` the arguments of ``residual_figure`` after the path.
    """
    with staged_directory(directory) as stage:
        (stage / names[0]).write_text(text)
        check(stage / names[0])
        with open(stage / names[1], 'w', newline='') as out:
            writer = csv.writer(out, lineterminator='\n')
            writer.writerow(columns)
            writer.writerows(rows)
        residual_figure(stage / names[2], *figure)


def format_report(summary):
    """
    Text for stdout: the rank, the condition, the held-out error per actuator, and warnings.

    The rank is the numerical one (``identification.RANK_RTOL``), beside
    the number of base parameters the log excites apart; the noise is the
    torque noise the filter passes (``identification.inband_noise``). A poor
    condition points to ``excite``; a nominal model that explains the log
    within its noise is said to, with no ratio.
    """
    ident = summary['result']
    est = ident.estimate
    lines = [f'rank {ident.numerical_rank} of {len(ident.base)} base parameters '
             f'({len(ident.names)} standard): {est.rank} excited and independent, '
             f'{ident.numerical_rank} with singular values above {RANK_RTOL:g} of the largest',
             f'condition number {est.condition:.4g} (weighted, columns scaled to unit norm)',
             f'held-out RMS torque error, last {ident.validate:g} of the log [N m] (noise: '
             "what the filter passes of the torque's noise):",
             f'{"actuator":>8}  {"nominal":>12}  {"identified":>12}  {"noise":>12}  '
             f'{"ratio":>8}']
    for i in range(4):
        n, d, e = ident.rms_nominal[i], ident.rms_identified[i], ident.noise[i]
        ratio = '       -' if ident.nothing_to_learn else \
            f'{n / d if d > 0 else math.inf:7.1f}x'
        lines.append(f'{i:>8}  {n:12.4e}  {d:12.4e}  {e:12.4e}  {ratio}')
    if ident.nothing_to_learn:
        lines.append(f'the nominal model already explains this log within its noise (held-out '
                     f'error within {EXPLAINED:g} x the noise on every actuator): there is '
                     'nothing to learn from it')
    if ident.poorly_conditioned:
        lines.append(f'warning: the log is poorly conditioned (condition number '
                     f'{est.condition:.3g} > {POOR_CONDITION:g}): its motion does not tell '
                     'the parameters apart; record an excitation motion (upspru_dynamics '
                     'excite, doc/identification.md)')
    if ident.worse_than_nominal.size:
        lines.append('warning: the identified model predicts the held-out part worse than '
                     'the nominal one by more than the noise (written: --force)')
    if ident.unexcited:
        lines.append('not excited by this log (kept nominal, identifiable false): '
                     + ', '.join(ident.unexcited))
    if not ident.consistent_as_estimated:
        lines.append('the estimate was not physically consistent: the nearest consistent '
                     'model was written')
    return '\n'.join(lines)


# --- the payload alone (identify --payload) ------------------------------------------------


@dataclass
class PayloadIdentification:
    """What ``identify --payload`` found: the estimate and its validation."""

    estimate: object            # core.identification.PayloadEstimate
    prior: object               # the declared payload (core.payload.Payload)
    t: np.ndarray               # (M,) the fitted rows' times [s]
    residual: np.ndarray        # (M, 4) measured torque less the robot's own model [N m]
    predicted: np.ndarray       # (M, 4) the estimated payload's torque
    prior_torque: np.ndarray    # (M, 4) the declared payload's torque
    fit: np.ndarray             # bool (M,)
    rms_prior: np.ndarray       # (4,) held-out RMS error of the declared payload [N m]
    rms_estimate: np.ndarray    # (4,) of the estimated one
    validate: float


def identify_payload(model, log, validate=VALIDATE, cutoff=CUTOFF, held=True):
    """
    Estimate the payload of ``log``: ``PayloadIdentification``.

    ``model`` the configured robot: its own parameters give the torque the
    payload adds to; its ``payload`` (if any) is the prior.
    """
    if not 0.0 < validate < 1.0:
        raise ValueError(f'--validate must be in (0, 1), got {validate}')
    robot = model.with_payload(0.0)
    with located(log):
        motion = filtered_motion(robot, log.t, log.q, log.tau, log.source, cutoff, held=held)
    y, residual = payload_residual(robot, motion)
    t_split = motion.t[0] + (1.0 - validate) * (motion.t[-1] - motion.t[0])
    fit = motion.t <= t_split
    _, found = estimate_payload(robot, y[fit], residual[fit], model.payload)
    predicted = y @ found.payload.standard()
    prior_torque = y @ model.payload.standard()
    out = ~fit

    def rms(prediction):
        return np.sqrt(np.mean((residual[out] - prediction[out]) ** 2, axis=0))

    return PayloadIdentification(found, model.payload, motion.t, residual, predicted,
                                 prior_torque, fit, rms(prior_torque), rms(predicted), validate)


def payload_yaml(ident, log_path):
    """Return the text of payload.yaml: a ``payload:`` section for a robot YAML."""
    import yaml
    head = (f'# Identified by `upspru_dynamics identify --payload` from {log_path}: the '
            'payload the\n# platform carries (mass [kg], COM in {P} [m], inertia about the '
            'COM in {P} [kg m^2]).\n# Put this section into a robot YAML, or set it on '
            'dynamics_node as payload.*.\n')
    return head + yaml.safe_dump({'payload': ident.estimate.payload.yaml_node()},
                                 sort_keys=False, default_flow_style=None, width=99)


def payload_rows(ident):
    """Rows of payload.csv (``PAYLOAD_CSV_COLUMNS``): the consistent estimate's parameters."""
    est = ident.estimate
    values = est.payload.standard()
    return [(name, repr(float(values[k])), repr(float(est.std[k])),
             'true' if est.known[k] else 'false') for k, name in enumerate(PAYLOAD_NAMES)]


def run_identify_payload(log_path, directory, config=None, topic=None,
                         joint_names=JOINT_NAMES, validate=VALIDATE, cutoff=CUTOFF, held=True):
    """
    Estimate the payload from ``log_path``; write DIR's three files together: a summary dict.

    ``config``: the robot YAML (default the packaged one), its own parameters
    as configured; a ``payload:`` in it is the prior. Writes payload.yaml,
    payload.csv, residuals.png. Summary: ``result``, ``paths``, ``yaml``.
    """
    config_path = Path(config) if config else packaged_robot_yaml()
    model = RobotModel.from_yaml(config_path)
    log = read_log(log_path, topic, joint_names)
    ident = identify_payload(model, log, validate, cutoff, held)

    def check(path):
        data = read_yaml_file(path, 'payload file')
        payload = data['payload']
        Payload.of(payload['mass'], payload['com'], payload['inertia'])

    figure = (ident.t, ident.residual,
              (('declared payload', ident.prior_torque, ident.rms_prior),
               ('estimated payload', ident.predicted, ident.rms_estimate)),
              ident.t[ident.fit][-1], "The payload's torque: measured less the robot's own model")
    names = ('payload.yaml', 'payload.csv', 'residuals.png')
    write_outputs(directory, names, payload_yaml(ident, log_path), check, PAYLOAD_CSV_COLUMNS,
                  payload_rows(ident), figure)
    return {'result': ident, 'paths': [Path(directory) / n for n in names],
            'yaml': Path(directory) / names[0], 'samples': log.t.shape[0]}


def format_payload_report(summary):
    """Text for stdout: mass, COM and their std, what stayed at the prior, validation."""
    ident = summary['result']
    est = ident.estimate
    load = est.payload
    mass_std = est.std[0]
    com_std = est.com_std
    lines = [f'mass {load.mass:.6g} kg (std {mass_std:.3g} kg)',
             'COM in {P} [m]: ' + ', '.join(f'{v:.6g}' for v in load.com)
             + ' (std ' + ', '.join(f'{v:.3g}' for v in com_std) + ')',
             f'rank {est.rank} of {len(PAYLOAD_NAMES)}, condition number {est.condition:.4g}',
             f'held-out RMS torque error, last {ident.validate:g} of the log [N m]:',
             f'{"actuator":>8}  {"declared":>12}  {"estimated":>12}']
    for i in range(4):
        lines.append(f'{i:>8}  {ident.rms_prior[i]:12.4e}  {ident.rms_estimate[i]:12.4e}')
    prior = [name for name, ok in zip(PAYLOAD_NAMES, est.known) if not ok]
    if prior:
        lines.append('not excited by this log (kept at the declared payload): '
                     + ', '.join(prior))
    if not est.as_estimated:
        lines.append('the estimate was not a rigid body: the nearest one was written')
    return '\n'.join(lines)
