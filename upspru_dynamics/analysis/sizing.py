"""
Motor sizing over one or more motions (``size``, doc/interface.md "Command line").

Per actuator i, over every row of every setpoint file (model's rotor inertia):
``peak_torque`` max |tau_i| [N m], ``rms_torque`` sqrt(sum of int tau_i^2 dt
/ sum of durations) [N m], ``peak_speed`` max |motor speed| [rpm],
``peak_power`` max |P_i| [W], ``required_work`` sum of int |P_i| dt [J],
``regenerative_work`` sum of int max(-P_i, 0) dt [J]; each integral by the
trapezoid rule over the file's rows (each file its own time axis).

A catalog motor replaces the model's rotor inertia J_model with its own
J_motor: the rotor's torque is J G qdd, so that motor's torque is exactly
tau + (J_motor - J_model) G qdd (qdd: actuator acceleration [m/s^2], G
[rad/m]). Margins are (rating - need) / rating for the peak torque
(``peak_torque``), the RMS torque (``rated_torque``) and the speed
(``max_speed``); a motor fits an actuator when all three are >= 0.
"""

import csv
from dataclasses import dataclass
import io
import math
from pathlib import Path

import numpy as np

from .analyze import solve_blocks
from .bags import is_bag, load_setpoints
from .csv_io import CsvError
from .figures import pyplot
from .outdir import staged_directory
from .progress import Progress
from ..logic.watchdog import WatchdogConfig

RPM_PER_RAD_S = 60.0 / (2.0 * math.pi)
SIZING_COLUMNS = ('actuator', 'peak_torque', 'rms_torque', 'peak_speed', 'peak_power',
                  'required_work', 'regenerative_work')
MOTOR_COLUMNS = ('actuator', 'motor', 'fits', 'peak_torque_margin', 'rms_torque_margin',
                 'speed_margin')
MARGINS = ('peak_torque_margin', 'rms_torque_margin', 'speed_margin')
FIGSIZE = (13.0, 10.0)
DPI = 100
#: Most decades of the torque axis of torque_speed.png below its top.
LOG_DECADES = 6


@dataclass
class Motion:
    """
    One solved setpoint file: rows (N,), arrays (N, 4) per actuator.

    ``t`` [s]; ``tau`` motor torque [N m] with the model's rotor inertia;
    ``speed`` motor speed [rad/s]; ``rotor_acceleration`` G qdd [rad/s^2]
    (a rotor inertia J adds J times it to tau); ``warnings``: rows the node
    would refuse (a joint outside its limits, inverse condition below the
    watchdog's error threshold), one text each, counted with the first line.
    """

    path: str
    t: np.ndarray
    tau: np.ndarray
    speed: np.ndarray
    rotor_acceleration: np.ndarray
    warnings: list


@dataclass
class Needs:
    """What the motions ask of each actuator: arrays (4,), units of ``SIZING_COLUMNS``."""

    peak_torque: np.ndarray        # [N m]
    torque_squared: np.ndarray     # sum of int tau^2 dt [N^2 m^2 s]
    duration: float                # sum of the motions' durations [s]
    peak_speed: np.ndarray         # [rpm]
    peak_power: np.ndarray         # [W]
    required_work: np.ndarray      # [J]
    regenerative_work: np.ndarray  # [J]

    @property
    def rms_torque(self):
        """RMS torque [N m] over all motions (time-weighted)."""
        return np.sqrt(self.torque_squared / self.duration)


def trapezoid_weights(t):
    """Weights w (N,) with sum(w * f) the trapezoid rule of f over the samples t [s]."""
    h = np.diff(t)
    w = np.zeros(t.shape[0])
    w[:-1] += 0.5 * h
    w[1:] += 0.5 * h
    return w


def motion_needs(motion, tau=None):
    """``Needs`` of one motion; ``tau`` (N, 4) [N m] replaces the motion's torque if given."""
    tau = motion.tau if tau is None else tau
    w = trapezoid_weights(motion.t)
    power = tau * motion.speed
    return Needs(peak_torque=np.abs(tau).max(0), torque_squared=w @ (tau * tau),
                 duration=float(motion.t[-1] - motion.t[0]),
                 peak_speed=np.abs(motion.speed).max(0) * RPM_PER_RAD_S,
                 peak_power=np.abs(power).max(0), required_work=w @ np.abs(power),
                 regenerative_work=w @ np.maximum(-power, 0.0))


def combine(needs):
    """``Needs`` of several motions: peaks are maxima, integrals and durations add."""
    peaks = ('peak_torque', 'peak_speed', 'peak_power')
    sums = ('torque_squared', 'duration', 'required_work', 'regenerative_work')
    values = {name: np.max([getattr(n, name) for n in needs], axis=0) for name in peaks}
    values.update({name: np.sum([getattr(n, name) for n in needs], axis=0) for name in sums})
    values['duration'] = float(values['duration'])
    return Needs(**values)


def read_motion(model, path, stream=None, topic=None):
    """Read and solve one setpoint file or bag (``CsvError`` at the file's line if bad)."""
    t, states, lines, unit = load_setpoints(path, topic)
    if t.shape[0] < 2:
        raise CsvError(path, int(lines[0]), None, 'a motion needs at least 2 rows (a duration) '
                       'for the RMS torque and the work', unit=unit)
    n = t.shape[0]
    tau, speed, qdd = (np.empty((n, 4)) for _ in range(3))
    oor, icond = np.zeros(n, dtype=bool), np.empty(n)
    with Progress(f'solving {Path(path).name}', n, stream=stream) as bar:
        for start, stop, sol in solve_blocks(model, states, lines, path, parts=False,
                                             progress=bar.update, unit=unit):
            tau[start:stop] = sol.tau
            speed[start:stop] = sol.motor_speed
            qdd[start:stop] = sol.qdd
            oor[start:stop] = ~sol.within_limits
            icond[start:stop] = sol.inverse_condition
    threshold = WatchdogConfig().error_threshold
    warnings = [f'{int(rows.sum())} row(s) {what} (first at {unit} {lines[np.argmax(rows)]} of '
                f'{path})' for rows, what in (
                    (oor, 'with a joint outside its limits'),
                    (icond < threshold, "with inverse condition below the watchdog's error "
                     f'threshold {threshold:g}: near-singular, the node refuses them'))
                if rows.any()]
    return Motion(path=str(path), t=t, tau=tau, speed=speed,
                  rotor_acceleration=model.transmission * qdd, warnings=warnings)


def motor_torque(motion, motor, model_inertia):
    """Torque (N, 4) [N m] of ``motion`` driven by ``motor``: tau + (J_motor - J_model) G qdd."""
    return motion.tau + (motor.rotor_inertia - model_inertia) * motion.rotor_acceleration


def torque_needs(motions, torques):
    """
    (peak |tau|, RMS tau), each (4,) [N m], of the motions driven with ``torques`` ((N, 4) each).

    The same numbers as ``combine([motion_needs(m, tau) ...])``'s, without its powers.
    """
    peak = np.max([np.abs(tau).max(0) for tau in torques], axis=0)
    squared = np.sum([trapezoid_weights(m.t) @ (tau * tau) for m, tau in zip(motions, torques)],
                     axis=0)
    duration = float(np.sum([float(m.t[-1] - m.t[0]) for m in motions], axis=0))
    return peak, np.sqrt(squared / duration)


def motor_margins(motions, motor, model_inertia):
    """Return the ``MARGINS`` (each (4,)) and ``fits`` (bool (4,)) of one motor, as a dict."""
    peak, rms = torque_needs(motions, [motor_torque(m, motor, model_inertia) for m in motions])
    speed = np.max([np.abs(m.speed).max(0) * RPM_PER_RAD_S for m in motions], axis=0)
    margins = {
        'peak_torque_margin': (motor.peak_torque - peak) / motor.peak_torque,
        'rms_torque_margin': (motor.rated_torque - rms) / motor.rated_torque,
        'speed_margin': (motor.max_speed - speed) / motor.max_speed,
    }
    margins['fits'] = np.all([margins[k] >= 0 for k in MARGINS], axis=0)
    return margins


def recommend(motors, margins):
    """
    Per actuator: (chosen motor index or None, closest motor index).

    Chosen: the fitting motor of least rated torque (then peak torque, then
    catalog order), i.e. the smallest that does the job. Closest: the motor
    whose worst margin is largest (what to look at when none fits).
    """
    out = []
    for i in range(4):
        fitting = [k for k, m in enumerate(margins) if m['fits'][i]]
        chosen = min(fitting, key=lambda k: (motors[k].rated_torque, motors[k].peak_torque, k)) \
            if fitting else None
        closest = max(range(len(motors)), key=lambda k: min(margins[k][x][i] for x in MARGINS))
        out.append((chosen, closest))
    return out


def _csv_text(header, rows):
    text = io.StringIO()
    writer = csv.writer(text, lineterminator='\n')
    writer.writerow(header)
    writer.writerows(rows)
    return text.getvalue()


def sizing_rows(needs):
    """Rows of sizing.csv (``SIZING_COLUMNS``), values as ``repr``."""
    columns = [needs.peak_torque, needs.rms_torque, needs.peak_speed, needs.peak_power,
               needs.required_work, needs.regenerative_work]
    return [[str(i)] + [repr(float(c[i])) for c in columns] for i in range(4)]


def motor_rows(motors, margins):
    """Rows of motors.csv (``MOTOR_COLUMNS``): actuator outer, motors in catalog order."""
    return [[str(i), motor.name, 'true' if m['fits'][i] else 'false']
            + [repr(float(m[k][i])) for k in MARGINS]
            for i in range(4) for motor, m in zip(motors, margins)]


def _rating(margin):
    """Words for a margin's name: 'peak_torque_margin' -> 'peak torque'."""
    return margin.replace('_margin', '').replace('_', ' ')


def _verdict(motor, margins, i):
    """Legend text of one motor for actuator i: a tick if it fits, else what falls short."""
    if margins['fits'][i]:
        return f'\u2713 {motor.name}'
    short = [_rating(x) for x in MARGINS if margins[x][i] < 0]
    return f'\u2717 {motor.name} (short: {", ".join(short)})'


def torque_speed_figure(path, motions, needs, motors=(), margins=(), choice=()):
    """
    Write torque_speed.png: one panel per actuator, |motor speed| [rpm] vs |torque| [N m].

    Black: the path of every motion (model's rotor inertia), its RMS need
    dotted; per motor (one colour) the rated torque (solid) and the peak
    torque and max speed (dashed); the recommended motor thick. Log torque
    axis: the outer actuators need orders of magnitude less than the central one.
    Its bottom is below the path's smallest |torque| (at most ``LOG_DECADES``
    under the top); a torque that passes through zero below it is drawn on
    the bottom edge, never cut off.
    """
    plt = pyplot()
    fig, axes = plt.subplots(2, 2, figsize=FIGSIZE, dpi=DPI)
    colours = plt.get_cmap('tab10').colors
    try:
        for i, ax in enumerate(axes.flat):
            top = max([needs.peak_torque[i]] + [m.peak_torque for m in motors])
            least = min(float(np.abs(motion.tau[:, i]).min()) for motion in motions)
            floor = max(top * 10.0 ** -LOG_DECADES, min([needs.rms_torque[i] / 5.0, least / 1.5]
                                                        + [m.rated_torque / 20.0 for m in motors]))
            right = max([needs.peak_speed[i], 1.0] + [m.max_speed for m in motors]) * 1.08
            for motion in motions:
                ax.plot(np.abs(motion.speed[:, i]) * RPM_PER_RAD_S,
                        np.maximum(np.abs(motion.tau[:, i]), floor), color='black',
                        linewidth=1.0)                     # near zero: on the bottom edge
            ax.axhline(needs.rms_torque[i], color='black', linestyle=':', linewidth=1.5)
            ax.text(right * 0.55, needs.rms_torque[i] * 1.08, 'RMS need', ha='center',
                    va='bottom', fontsize=8)
            handles = []
            for k, (motor, m) in enumerate(zip(motors, margins)):
                colour = colours[k % len(colours)]
                width = 3.2 if choice[i] == k else 1.5
                ax.plot([0, motor.max_speed, motor.max_speed], [motor.peak_torque] * 2 + [floor],
                        color=colour, linestyle='--', linewidth=width)
                handles += ax.plot([0, motor.max_speed], [motor.rated_torque] * 2, color=colour,
                                   linewidth=width, label=_verdict(motor, m, i))
            ax.set_yscale('log')
            ax.set_ylim(floor, top * 1.6)
            ax.set_xlim(0, right)
            ax.grid(True, which='both', alpha=0.25)
            verdict = '' if not motors else ('  \u2192  no motor fits' if choice[i] is None
                                             else f'  \u2192  {motors[choice[i]].name}')
            ax.set_title(f'actuator {i}{verdict}\nneeds: peak {needs.peak_torque[i]:.3g} N m, '
                         f'RMS {needs.rms_torque[i]:.3g} N m, {needs.peak_speed[i]:.0f} rpm',
                         fontsize=10)
            ax.set_xlabel('|motor speed| [rpm]')
            ax.set_ylabel('|motor torque| [N m] (log)')
            if handles:
                ax.legend(handles=handles, fontsize=7.5, loc='lower right', framealpha=0.9)
        keys = [plt.Line2D([], [], color='black', linewidth=1.0,
                           label="motion path (model's rotor inertia)"),
                plt.Line2D([], [], color='black', linestyle=':', linewidth=1.5,
                           label='RMS torque need (compare: rated torque)')]
        if motors:
            keys += [plt.Line2D([], [], color='grey', linewidth=1.5,
                                label='rated (continuous) torque'),
                     plt.Line2D([], [], color='grey', linestyle='--', linewidth=1.5,
                                label='peak torque and max speed (the path must stay inside)'),
                     plt.Line2D([], [], color='grey', linewidth=3.2,
                                label='recommended (smallest that fits; verdicts with each '
                                "motor's own rotor inertia)")]
        fig.legend(handles=keys, loc='lower center', ncol=3 if motors else 2, fontsize=8.5,
                   frameon=False)
        fig.suptitle("Torque-speed needs of the actuators against the motors' limits")
        fig.tight_layout(rect=(0, 0.07, 1, 0.98))
        fig.savefig(path, dpi=DPI)
    finally:
        plt.close(fig)
    return Path(path)


def run_size(setpoints, directory, model, motors=None, stream=None, topic=None):
    """
    Size the motors over the setpoint files; write DIR/sizing.csv, motors.csv, torque_speed.png.

    ``motors``: a list of ``motors.Motor`` (None: no motors.csv, paths only
    in the figure). ``setpoints``: CSV files or bags (``topic``: a bag's
    setpoint topic). All files appear in DIR together or none (a bad file:
    ``CsvError`` naming it and its line). Returns a summary dict: ``needs``,
    ``motions``, ``motors``, ``margins``, ``recommendation``, ``paths``.
    """
    if topic is not None and not any(map(is_bag, setpoints)):
        raise ValueError(f'--topic {topic} applies to a bag, and none of the files is one')
    motions = [read_motion(model, path, stream, topic if is_bag(path) else None)
               for path in setpoints]
    needs = combine([motion_needs(m) for m in motions])
    margins, choice = [], []
    if motors:
        margins = [motor_margins(motions, motor, model.parameters.rotor_inertia)
                   for motor in motors]
        choice = recommend(motors, margins)
    with staged_directory(directory) as stage:
        (stage / 'sizing.csv').write_text(_csv_text(SIZING_COLUMNS, sizing_rows(needs)))
        names = ['sizing.csv']
        if motors:
            rows = motor_rows(motors, margins)
            (stage / 'motors.csv').write_text(_csv_text(MOTOR_COLUMNS, rows))
            names.append('motors.csv')
        torque_speed_figure(stage / 'torque_speed.png', motions, needs, motors or (), margins,
                            [c for c, _ in choice] or [None] * 4)
        names.append('torque_speed.png')
    return {'needs': needs, 'motions': motions, 'motors': motors or [], 'margins': margins,
            'recommendation': choice, 'paths': [Path(directory) / n for n in names]}


def format_report(summary, catalog_name='the catalog'):
    """Text for stdout: the needs table, then one recommendation line per actuator."""
    needs, motors = summary['needs'], summary['motors']
    rows = sum(m.t.shape[0] for m in summary['motions'])
    out = [f'needs over {len(summary["motions"])} motion(s), {rows} rows, '
           f'{needs.duration:g} s (model rotor inertia):',
           f'{"actuator":>8} {"peak [N m]":>11} {"RMS [N m]":>10} {"speed [rpm]":>11} '
           f'{"power [W]":>10} {"work [J]":>10} {"regen [J]":>10}']
    for i in range(4):
        out.append(f'{i:>8} {needs.peak_torque[i]:11.4g} {needs.rms_torque[i]:10.4g} '
                   f'{needs.peak_speed[i]:11.4g} {needs.peak_power[i]:10.4g} '
                   f'{needs.required_work[i]:10.4g} {needs.regenerative_work[i]:10.4g}')
    if motors:
        out.append(f'recommendation from {catalog_name} (smallest fitting rated torque; each '
                   'motor with its own rotor inertia; margins = (rating - need) / rating):')
        for i, (chosen, closest) in enumerate(summary['recommendation']):
            k = closest if chosen is None else chosen
            m = summary['margins'][k]
            text = ', '.join(f'{_rating(x)} {m[x][i]:+.0%}' for x in MARGINS)
            if chosen is None:
                out.append(f'actuator {i}: NO motor fits; closest {motors[k].name} ({text})')
            else:
                others = [motors[j].name for j, mj in enumerate(summary['margins'])
                          if mj['fits'][i] and j != k]
                also = f'; also fit: {", ".join(others)}' if others else ''
                out.append(f'actuator {i}: {motors[k].name} ({text}){also}')
    return '\n'.join(out)
