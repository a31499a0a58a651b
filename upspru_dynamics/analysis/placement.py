"""
``place``: the rigid offset of a task that minimises its torques or energy (doc/design.md).

An offset is (dz [m], roll, pitch, yaw [deg]); its rotation is
R_c = Rz(yaw) Ry(pitch) Rx(roll). The placed task has, at every row,
z' = z + dz and R' = R_c R (the platform's orientation turned by R_c in the
base frame about A0), angular velocity, acceleration and jerk R_c w,
R_c dw, R_c ddw, the external wrench R_c f, R_c m; vz, az, jz and t are
unchanged. A rotation about any axis but z would move the motion of A0 off
the robot's axis, so the offset turns the platform about its pivot.

Objectives (``OBJECTIVES``), the mean over the four actuators of the
placed task's value relative to the task's own, so that each actuator
counts alike (the central one's torque is about 100 times the outer
ones'): ``peak`` (peak |motor torque|), ``rms`` (RMS motor torque),
``energy`` (required work, the integral of |P|), in ``size``'s sense
(``sizing.motion_needs``). Every placed row must be reachable
(``reach``: joints inside their limits by the watchdog's margin, inverse
condition >= twice its error threshold).

The search: ``scipy.optimize.differential_evolution`` (seeded, the
unplaced task in its first population, each generation's placements
solved as one stacked ``solve_batch``, then polished by L-BFGS-B) over dz
keeping every row's z inside q0's limits by the margin, and angles within
+-``MAX_ANGLE``. An unreachable placement scores ``PENALTY`` plus how far
it is from reachable.
"""

import math
from pathlib import Path

import numpy as np

from . import reach
from .analyze import solve_blocks
from .bags import is_bag, load_setpoints
from .csv_io import write_csv_atomic
from .figures import pyplot
from .outdir import staged_directory
from .sizing import Motion, motion_needs
from ..core.csv_table import read_table, SETPOINT_COLUMNS as SETPOINT, \
    SETPOINT_OPTIONAL as OPTIONAL, STATE_COLUMN
from ..core.geometry import rotation_matrix
from ..core.state import Column, PlatformState
from ..core.trajectory import euler_to_quaternion

OBJECTIVES = {'peak': 'peak_torque', 'rms': 'rms_torque', 'energy': 'required_work'}
COLUMNS = ('task', 'actuator', 'peak_torque', 'rms_torque', 'peak_speed', 'energy')
MAX_ANGLE = 20.0            # [deg] bound of the offset's roll, pitch and yaw
PENALTY = 10.0              # score of an unreachable placement (plus its distance to reach)
POPSIZE = 10                # differential evolution: members per variable
MAXITER = 40
TOLERANCE = 1e-3
MAX_ROWS = 120_000          # placements stacked per solve_batch
#: The vector columns turned by R_c (angular rates and the wrench).
ROTATED = (Column.ANGULAR_VELOCITY, Column.ANGULAR_ACCELERATION, Column.ANGULAR_JERK,
           Column.EXTERNAL_FORCE, Column.EXTERNAL_MOMENT)


def quaternion_product(a, b):
    """Return a b (Hamilton) of quaternions (x, y, z, w), a (4,), b (n, 4): rotations R_a R_b."""
    ax, ay, az, aw = a
    bx, by, bz, bw = b.T
    return np.column_stack([aw * bx + ax * bw + ay * bz - az * by,
                            aw * by - ax * bz + ay * bw + az * bx,
                            aw * bz + ax * by - ay * bx + az * bw,
                            aw * bw - ax * bx - ay * by - az * bz])


def euler_angles(quat):
    """(roll, pitch, yaw) [deg] of quaternions (n, 4), R = Rz(yaw) Ry(pitch) Rx(roll)."""
    x, y, z, w = quat.T
    roll = np.arctan2(2.0 * (w * x + y * z), 1.0 - 2.0 * (x * x + y * y))
    pitch = np.arcsin(np.clip(2.0 * (w * y - z * x), -1.0, 1.0))
    yaw = np.arctan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))
    return np.degrees(roll), np.degrees(pitch), np.degrees(yaw)


def placed(states, offset):
    """Return the task moved by ``offset`` (dz [m], roll, pitch, yaw [deg]), a new state."""
    dz, roll, pitch, yaw = (float(v) for v in offset)
    quat = euler_to_quaternion(math.radians(roll), math.radians(pitch), math.radians(yaw))
    rot = rotation_matrix(quat)
    data = states.data.copy()
    data[:, Column.Z] += dz
    data[:, Column.ORIENTATION] = quaternion_product(quat, states.data[:, Column.ORIENTATION])
    for columns in ROTATED:
        data[:, columns] = states.data[:, columns] @ rot.T
    return PlatformState.from_array(data)


class Placement:
    """One task and robot: scores of offsets (``score``) and their numbers (``needs``)."""

    def __init__(self, model, t, states, objective='peak', path='<task>', lines=None,
                 unit='line'):
        if objective not in OBJECTIVES:
            raise ValueError(f'--objective must be one of {", ".join(OBJECTIVES)}, got '
                             f'{objective!r}')
        self.model, self.t, self.states, self.objective = model, t, states, objective
        self.path, self.unit = path, unit
        self.lines = np.arange(2, t.shape[0] + 2) if lines is None else lines
        self.limits = model.joint_limits
        self.evaluations = 0          # placements scored
        self.before = self.needs(states)
        self.reference = getattr(self.before, OBJECTIVES[objective])

    def needs(self, states):
        """``sizing.Needs`` of the task given as ``states`` (its own t), solved in blocks."""
        n = states.data.shape[0]
        tau, speed = np.empty((n, 4)), np.empty((n, 4))
        for start, stop, sol in solve_blocks(self.model, states, self.lines, self.path,
                                             parts=False, unit=self.unit):
            tau[start:stop], speed[start:stop] = sol.tau, sol.motor_speed
        return motion_needs(Motion(path=self.path, t=self.t, tau=tau, speed=speed,
                                   rotor_acceleration=None, warnings=[]))

    def bounds(self):
        """Bounds of (dz [m], roll, pitch, yaw [deg]): z stays in q0's limits by the margin."""
        z = self.states.data[:, Column.Z]
        lo, hi = self.limits[0]
        return [(lo + reach.MARGIN - z.min(), hi - reach.MARGIN - z.max())] \
            + [(-MAX_ANGLE, MAX_ANGLE)] * 3

    def distance(self, states):
        """How far the rows are from reachable (0: every row reachable)."""
        q, _, icond = self.model.inverse_kinematics(states.position, states.orientation)
        stroke = float(np.mean(self.limits[:, 1] - self.limits[:, 0]))
        excess = max(float(reach.joint_excess(q, self.limits).max()), 0.0) / stroke
        deficit = max(reach.MIN_INVERSE_CONDITION - float(icond.min()), 0.0) \
            / reach.MIN_INVERSE_CONDITION
        return excess + deficit

    def value(self, needs):
        """Return the objective of a ``Needs``: the mean over actuators of value / unplaced."""
        return float(np.mean(getattr(needs, OBJECTIVES[self.objective]) / self.reference))

    def score(self, offsets):
        """Scores of offsets (4,) or (4, S) (scipy's vectorised layout): one or (S,)."""
        offsets = np.asarray(offsets, dtype=float)
        single = offsets.ndim == 1
        columns = offsets[:, None] if single else offsets
        scores = np.empty(columns.shape[1])
        self.evaluations += columns.shape[1]
        feasible = []
        for k in range(columns.shape[1]):
            moved = placed(self.states, columns[:, k])
            distance = self.distance(moved)
            if distance > 0.0:
                scores[k] = PENALTY + distance
            else:
                feasible.append((k, moved))
        per_batch = max(1, MAX_ROWS // self.t.shape[0])
        for first in range(0, len(feasible), per_batch):
            group = feasible[first:first + per_batch]
            stacked = PlatformState.from_array(np.concatenate([m.data for _, m in group]))
            sol = self.model.solve_batch(stacked, parts=False, jerk=False)
            n = self.t.shape[0]
            for j, (k, _) in enumerate(group):
                rows = slice(j * n, (j + 1) * n)
                scores[k] = self.value(motion_needs(Motion(
                    path=self.path, t=self.t, tau=sol.tau[rows], speed=sol.motor_speed[rows],
                    rotor_acceleration=None, warnings=[])))
        return float(scores[0]) if single else scores


def optimise(placement, seed=0):
    """Run the search: (offset (4,), its score, scipy's ``OptimizeResult``)."""
    from scipy.optimize import differential_evolution
    result = differential_evolution(placement.score, placement.bounds(), rng=seed,
                                    popsize=POPSIZE, maxiter=MAXITER, tol=TOLERANCE,
                                    x0=np.zeros(4), vectorized=True, updating='deferred',
                                    polish=True)
    offset = np.asarray(result.x, dtype=float)
    score, unplaced = placement.score(offset), placement.score(np.zeros(4))
    if score > unplaced:                              # never worse than the task as it is
        offset, score = np.zeros(4), unplaced
    return offset, score, result


def task_columns(path, states):
    """Columns of the placed CSV: the task's own (a CSV's header), plus any the offset fills."""
    header = read_table(path)[0] if not is_bag(path) else []
    names = [n for n in header if n in SETPOINT] or [n for n in SETPOINT if n not in OPTIONAL]
    data = states.data
    extra = [n for n in OPTIONAL if n not in names and np.any(data[:, STATE_COLUMN[n]] != 0.0)]
    return names + extra


def placement_rows(before, after):
    """Rows of placement.csv (``COLUMNS``): before then after, per actuator, as ``repr``."""
    rows = []
    for label, needs in (('before', before), ('after', after)):
        for i in range(4):
            rows.append([label, str(i)] + [repr(float(v[i])) for v in (
                needs.peak_torque, needs.rms_torque, needs.peak_speed, needs.required_work)])
    return rows


def percent(before, after):
    """Return the change [%] from before to after (NaN where before is 0)."""
    with np.errstate(divide='ignore', invalid='ignore'):
        return np.where(before != 0.0, 100.0 * (after - before) / np.abs(before), np.nan)


METRICS = (('peak_torque', 'peak |torque|'), ('rms_torque', 'RMS torque'),
           ('peak_speed', 'peak speed'), ('required_work', 'energy'))


def placement_figure(path, t, states, moved, before, after, offset):
    """Write placement.png: the change per actuator and metric [%]; the pose before and after."""
    plt = pyplot()
    fig, (bars, z_ax, angle_ax) = plt.subplots(1, 3, figsize=(16.0, 5.0), dpi=100)
    try:
        width = 0.2
        for k, (name, label) in enumerate(METRICS):
            change = percent(getattr(before, name), getattr(after, name))
            bars.bar(np.arange(4) + (k - 1.5) * width, change, width, label=label)
        bars.axhline(0.0, color='black', linewidth=0.8)
        bars.set_xticks(range(4), [f'actuator {i}' for i in range(4)])
        bars.set_ylabel('change by the placement [%]')
        bars.set_title('Placed against unplaced, per actuator', fontsize=10)
        bars.legend(fontsize=8)
        bars.grid(True, axis='y', alpha=0.3)
        for data, style, label in ((states, '--', 'unplaced'), (moved, '-', 'placed')):
            z_ax.plot(t, data.data[:, Column.Z], style, color='black', label=label)
            for angle, colour, name in zip(euler_angles(data.data[:, Column.ORIENTATION]),
                                           ('tab:blue', 'tab:orange', 'tab:green'),
                                           ('roll', 'pitch', 'yaw')):
                angle_ax.plot(t, angle, style, color=colour, label=f'{name} ({label})')
        z_ax.set_xlabel('t [s]')
        z_ax.set_ylabel('z [m]')
        z_ax.legend(fontsize=8)
        z_ax.grid(True, alpha=0.3)
        angle_ax.set_xlabel('t [s]')
        angle_ax.set_ylabel('angle [deg] (R = Rz(yaw) Ry(pitch) Rx(roll))')
        angle_ax.legend(fontsize=7, ncol=2)
        angle_ax.grid(True, alpha=0.3)
        dz, roll, pitch, yaw = offset
        fig.suptitle(f'Placement: dz = {dz:+.4f} m, roll {roll:+.2f}, pitch {pitch:+.2f}, '
                     f'yaw {yaw:+.2f} deg')
        fig.tight_layout()
        fig.savefig(path, dpi=100)
    finally:
        plt.close(fig)
    return Path(path)


def run_place(task, directory, model, objective='peak', seed=0, topic=None):
    """
    Place the task; write DIR/placed.csv, placement.csv, placement.png (all or nothing).

    Returns a summary dict: ``offset`` (dz [m], roll, pitch, yaw [deg]),
    ``before``, ``after`` (``sizing.Needs``), ``score_before``,
    ``score_after``, ``reachable_before`` (bool), ``evaluations``, ``paths``.
    """
    t, states, lines, unit = load_setpoints(task, topic if is_bag(task) else None)
    if t.shape[0] < 2:
        raise ValueError(f'{task}: a task needs at least 2 rows (a duration)')
    placement = Placement(model, t, states, objective, str(task), lines, unit)
    reachable_before = placement.distance(states) == 0.0
    offset, score, _ = optimise(placement, seed)
    moved = placed(states, offset)
    if placement.distance(moved) > 0.0:
        raise ValueError(f'{task}: no placement within dz {placement.bounds()[0]} m and '
                         f'+-{MAX_ANGLE:g} deg keeps every row reachable (joints inside their '
                         f'limits by {reach.MARGIN:g} m, inverse condition >= '
                         f'{reach.MIN_INVERSE_CONDITION:g})')
    after = placement.needs(moved)
    names = task_columns(task, moved)
    data = moved.data
    matrix = np.column_stack([t] + [data[:, STATE_COLUMN[n]] for n in names if n != 't'])
    files = ('placed.csv', 'placement.csv', 'placement.png')
    with staged_directory(directory) as stage:
        write_csv_atomic(stage / files[0], ['t'] + [n for n in names if n != 't'], [matrix])
        write_csv_atomic(stage / files[1], COLUMNS, [placement_rows(placement.before, after)],
                         formatter=lambda rows: ''.join(','.join(r) + '\n' for r in rows))
        placement_figure(stage / files[2], t, states, moved, placement.before, after, offset)
    return {'offset': offset, 'before': placement.before, 'after': after,
            'score_before': placement.score(np.zeros(4)), 'score_after': score,
            'reachable_before': reachable_before, 'evaluations': placement.evaluations,
            'objective': objective, 'paths': [Path(directory) / f for f in files]}


def format_report(summary):
    """Text for stdout: the offset, the objective, the change per actuator [%]."""
    dz, roll, pitch, yaw = summary['offset']
    before, after = summary['before'], summary['after']
    out = [f'offset: dz {dz:+.5f} m, roll {roll:+.3f} deg, pitch {pitch:+.3f} deg, yaw '
           f'{yaw:+.3f} deg (R_c = Rz(yaw) Ry(pitch) Rx(roll), about A0)',
           f'objective {summary["objective"]} (mean over the actuators of placed / '
           f'unplaced): {summary["score_before"]:.4g} -> {summary["score_after"]:.4g} '
           f'({summary["evaluations"]} placements evaluated)']
    if not summary['reachable_before']:
        out.append('the unplaced task has rows out of reach (joints within the watchdog '
                   'margin of a limit, or inverse condition below twice its error '
                   'threshold); every placed row is reachable')
    out.append(f'{"actuator":>8} ' + ' '.join(f'{label:>14}' for _, label in METRICS)
               + '   change [%]')
    for i in range(4):
        changes = [percent(getattr(before, name)[i:i + 1], getattr(after, name)[i:i + 1])[0]
                   for name, _ in METRICS]
        out.append(f'{i:>8} ' + ' '.join(f'{c:+14.1f}' for c in changes))
    return '\n'.join(out)
