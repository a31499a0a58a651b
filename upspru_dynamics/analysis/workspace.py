"""
Workspace (``workspace``, doc/interface.md "Command line"): a pose grid, its reach and statics.

The grid: z over q0's joint limits (ends included), roll, pitch and yaw
[deg] each over [-max_angle, max_angle] (ends included; R = Rz(yaw)
Ry(pitch) Rx(roll)); rows ordered z outermost, then roll, pitch, yaw.
A pose is ``reachable`` when every joint is inside its limits and the
inverse condition number is >= the watchdog's error threshold
(``WatchdogConfig.error_threshold``, 0.004: below it the node refuses to
command). ``tau0..tau3``: the static holding motor torque [N m] (at rest,
gravity only, no external wrench) at reachable poses; the cells are empty
at the others (a singular pose has no finite holding torque).

Defaults (``Z_STEPS``, ``ANGLE_STEPS``, ``MAX_ANGLE``): 14 heights (2 cm
apart over the packaged [0.32, 0.58] m) x 21^3 angles (3 deg apart over
+-30 deg, zero included, so the singular home orientation shows), 129,654
poses: about a second, and fine enough to see the boundary of the reach.

The batch path only: ``model.inverse_kinematics`` (q, and the inverse
condition as ``model.singularity``) screens the whole grid, then
``solve_batch`` solves (at rest, totals only) the reachable poses alone, in
blocks of ``BLOCK`` poses; no per-pose Python loop.
"""

from dataclasses import dataclass
from pathlib import Path
import time

import numpy as np

from .csv_io import write_csv_atomic
from .figures import pyplot
from .outdir import staged_directory
from .progress import Progress
from ..core.state import Column, PlatformState
from ..core.trajectory import euler_to_quaternion
from ..logic.watchdog import WatchdogConfig

Z_STEPS = 14
ANGLE_STEPS = 21
MAX_ANGLE = 30.0            # [deg]
MAX_POSES = 5_000_000       # memory bound (the grid keeps 49 bytes a pose)
BLOCK = 131072              # poses per batch pass
COLUMNS = ('z', 'roll', 'pitch', 'yaw', 'reachable', 'inverse_condition',
           'tau0', 'tau1', 'tau2', 'tau3')
MAX_PANELS = 16             # z slices drawn in workspace_reachable.png


@dataclass
class WorkspaceGrid:
    """
    The evaluated grid; arrays shaped (z, roll, pitch, yaw[, actuator]).

    ``z`` (nz,) [m], ``angles`` (na,) [deg] (the same for roll, pitch, yaw),
    ``inverse_condition``, ``reachable`` (bool), ``tau`` [N m] (NaN where not
    reachable), ``error_threshold``, ``seconds`` (evaluation time).
    """

    z: np.ndarray
    angles: np.ndarray
    inverse_condition: np.ndarray
    reachable: np.ndarray
    tau: np.ndarray
    error_threshold: float
    seconds: float

    @property
    def size(self):
        """Return the number of poses."""
        return self.reachable.size

    def columns(self, start=0, stop=None):
        """Rows start..stop (default all), (n, len(COLUMNS)) in CSV order; reachable 0 or 1."""
        stop = self.size if stop is None else min(stop, self.size)
        nz, na = self.z.shape[0], self.angles.shape[0]
        iz, ir, ip, iy = np.unravel_index(np.arange(start, stop), (nz, na, na, na))
        return np.column_stack([self.z[iz], self.angles[ir], self.angles[ip], self.angles[iy],
                                self.reachable.ravel()[start:stop],
                                self.inverse_condition.ravel()[start:stop],
                                self.tau.reshape(-1, 4)[start:stop]])


def grid_axes(model, z_steps=Z_STEPS, angle_steps=ANGLE_STEPS, max_angle_deg=MAX_ANGLE):
    """(z (nz,) [m] over q0's limits, angles (na,) [deg]); ``ValueError`` on a bad grid."""
    for name, value in (('z_steps', z_steps), ('angle_steps', angle_steps)):
        if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 2:
            raise ValueError(f'{name} must be an integer >= 2, got {value!r}')
    if not (np.isfinite(max_angle_deg) and 0.0 < max_angle_deg <= 180.0):
        raise ValueError(f'max angle must be in (0, 180] deg, got {max_angle_deg!r}')
    poses = int(z_steps) * int(angle_steps) ** 3
    if poses > MAX_POSES:
        raise ValueError(f'grid of {z_steps} x {angle_steps}^3 = {poses:,} poses exceeds '
                         f'{MAX_POSES:,}: lower --z-steps or --angle-steps')
    lo, hi = model.joint_limits[0]
    return (np.linspace(lo, hi, int(z_steps)),
            np.linspace(-max_angle_deg, max_angle_deg, int(angle_steps)))


def evaluate_poses(model, z, roll, pitch, yaw, error_threshold):
    """
    (inverse condition (n,), reachable (n,), tau (n, 4) [N m], NaN if unreachable) of poses.

    ``z`` [m], angles [deg], each (n,).
    """
    n = z.shape[0]
    states = PlatformState.zeros(n)
    states.data[:, Column.Z] = z
    states.data[:, Column.ORIENTATION] = euler_to_quaternion(np.radians(roll),
                                                             np.radians(pitch),
                                                             np.radians(yaw))
    q, _, icond = model.inverse_kinematics(states.position, states.orientation)
    limits = model.joint_limits
    reachable = (icond >= error_threshold) & np.all((q >= limits[:, 0]) & (q <= limits[:, 1]),
                                                    axis=1)
    tau = np.full((n, 4), np.nan)
    if reachable.any():
        tau[reachable] = model.solve_batch(states[reachable], parts=False).tau
    return icond, reachable, tau


def workspace_grid(model, z_steps=Z_STEPS, angle_steps=ANGLE_STEPS, max_angle_deg=MAX_ANGLE,
                   error_threshold=None, progress=None):
    """
    Evaluate the grid (see the module docstring); returns a ``WorkspaceGrid``.

    ``error_threshold``: default the watchdog's. ``progress``: callable(poses done).
    """
    start = time.perf_counter()
    threshold = WatchdogConfig().error_threshold if error_threshold is None \
        else float(error_threshold)
    z, angles = grid_axes(model, z_steps, angle_steps, max_angle_deg)
    nz, na = z.shape[0], angles.shape[0]
    total = nz * na ** 3
    icond = np.empty(total)
    reachable = np.empty(total, dtype=bool)
    tau = np.empty((total, 4))
    for first in range(0, total, BLOCK):
        last = min(first + BLOCK, total)
        iz, ir, ip, iy = np.unravel_index(np.arange(first, last), (nz, na, na, na))
        icond[first:last], reachable[first:last], tau[first:last] = evaluate_poses(
            model, z[iz], angles[ir], angles[ip], angles[iy], threshold)
        if progress is not None:
            progress(last)
    shape = (nz, na, na, na)
    return WorkspaceGrid(z=z, angles=angles, inverse_condition=icond.reshape(shape),
                         reachable=reachable.reshape(shape), tau=tau.reshape(shape + (4,)),
                         error_threshold=threshold, seconds=time.perf_counter() - start)


def format_csv_block(block):
    """
    CSV text of rows in ``COLUMNS`` order: numbers as ``repr``, reachable ``true``/``false``.

    tau cells are empty where not reachable. Grid values repeat: each is
    formatted once per block.
    """
    n = block.shape[0]
    cols = []
    for k in range(4):
        values, index = np.unique(block[:, k], return_inverse=True)
        cols.append(np.array([repr(v) for v in values.tolist()], dtype=object)[index])
    reach = block[:, 4] > 0
    cols.append(np.where(reach, 'true', 'false'))
    cols.append(list(map(repr, block[:, 5].tolist())))
    for k in range(6, 10):
        cell = np.full(n, '', dtype=object)
        cell[reach] = list(map(repr, block[reach, k].tolist()))
        cols.append(cell)
    return '\n'.join(map(','.join, zip(*cols))) + '\n'


def worst_static_torque(grid):
    """Per actuator (worst |tau| [N m], (z, roll, pitch, yaw) of it), or None if none reachable."""
    if not grid.reachable.any():
        return [None] * 4
    out = []
    magnitude = np.where(grid.reachable[..., None], np.abs(grid.tau), -1.0)
    for i in range(4):
        iz, ir, ip, iy = np.unravel_index(np.argmax(magnitude[..., i]), grid.reachable.shape)
        out.append((float(magnitude[iz, ir, ip, iy, i]),
                    (float(grid.z[iz]), float(grid.angles[ir]), float(grid.angles[ip]),
                     float(grid.angles[iy]))))
    return out


def slice_summary(grid):
    """Per z slice: (reachable fraction (nz,), worst |tau| (nz, 4) [N m], NaN where none)."""
    fraction = grid.reachable.mean(axis=(1, 2, 3))
    worst = np.where(grid.reachable[..., None], np.abs(grid.tau), -np.inf).max(axis=(1, 2, 3))
    return fraction, np.where(np.isfinite(worst), worst, np.nan)


def reachable_figure(path, grid):
    """workspace_reachable.png: per z slice, the fraction of yaw values reachable, roll x pitch."""
    plt = pyplot()
    nz = grid.z.shape[0]
    shown = np.unique(np.rint(np.linspace(0, nz - 1, min(nz, MAX_PANELS))).astype(int))
    cols = int(np.ceil(np.sqrt(shown.shape[0])))
    rows = int(np.ceil(shown.shape[0] / cols))
    fig, axes = plt.subplots(rows, cols, figsize=(3.2 * cols + 1.2, 3.0 * rows + 0.8),
                             dpi=100, squeeze=False, sharex=True, sharey=True)
    share = grid.reachable.mean(axis=3)          # (nz, roll, pitch)
    step = grid.angles[1] - grid.angles[0]
    edges = np.concatenate([grid.angles - step / 2, [grid.angles[-1] + step / 2]])
    try:
        for ax, k in zip(axes.flat, shown):
            mesh = ax.pcolormesh(edges, edges, share[k].T, vmin=0.0, vmax=1.0, cmap='viridis')
            ax.set_title(f'z = {grid.z[k]:.3f} m: {grid.reachable[k].mean():.0%} reachable',
                         fontsize=9)
            ax.set_aspect('equal')
        for ax in axes.flat[shown.shape[0]:]:
            ax.set_visible(False)
        for ax in axes[-1]:
            ax.set_xlabel('roll [deg]')
        for ax in axes[:, 0]:
            ax.set_ylabel('pitch [deg]')
        fig.colorbar(mesh, ax=axes, shrink=0.8, label='fraction of yaw values reachable')
        subset = '' if shown.shape[0] == nz else f' ({shown.shape[0]} of {nz} z slices shown)'
        fig.suptitle(f'Reachable workspace: joints inside limits and inverse condition >= '
                     f'{grid.error_threshold:g}; yaw over +-{grid.angles[-1]:g} deg{subset}')
        fig.savefig(path, dpi=100)
    finally:
        plt.close(fig)
    return path


def torque_figure(path, grid):
    """workspace_torque.png: worst static |tau| per actuator and reachable share, per z slice."""
    plt = pyplot()
    fraction, worst = slice_summary(grid)
    fig, (left, right) = plt.subplots(1, 2, figsize=(12.0, 5.0), dpi=100)
    try:
        for i in range(4):
            left.plot(grid.z, worst[:, i], marker='o', markersize=3, label=f'actuator {i}')
        left.set_yscale('log')
        left.set_xlabel('z [m]')
        left.set_ylabel('worst static |motor torque| [N m] (log)')
        left.set_title('Worst holding torque over the reachable poses of each z slice',
                       fontsize=10)
        left.grid(True, which='both', alpha=0.3)
        left.legend(fontsize=8)
        right.plot(grid.z, 100.0 * fraction, marker='o', markersize=3, color='black')
        right.set_ylim(0, 100)
        right.set_xlabel('z [m]')
        right.set_ylabel('reachable poses of the slice [%]')
        right.set_title(f'Reachable share of the {grid.angles.shape[0]}^3 angle grid',
                        fontsize=10)
        right.grid(True, alpha=0.3)
        fig.tight_layout()
        fig.savefig(path, dpi=100)
    finally:
        plt.close(fig)
    return path


def run_workspace(directory, model, z_steps=Z_STEPS, angle_steps=ANGLE_STEPS,
                  max_angle_deg=MAX_ANGLE, stream=None):
    """
    Evaluate the grid and write DIR/workspace.csv and the two figures (all or nothing).

    Returns a summary dict: ``grid``, ``worst`` (see ``worst_static_torque``),
    ``paths``, ``seconds`` (per stage).
    """
    z, angles = grid_axes(model, z_steps, angle_steps, max_angle_deg)
    total = z.shape[0] * angles.shape[0] ** 3
    with Progress('workspace grid', total, stream=stream) as bar:
        grid = workspace_grid(model, z_steps, angle_steps, max_angle_deg, progress=bar.update)
    seconds = {'grid': grid.seconds}
    start = time.perf_counter()
    names = ('workspace.csv', 'workspace_reachable.png', 'workspace_torque.png')
    with staged_directory(directory) as stage:
        blocks = (grid.columns(k, k + BLOCK) for k in range(0, total, BLOCK))
        with Progress('writing workspace.csv', total, stream=stream) as bar:
            write_csv_atomic(stage / names[0], COLUMNS, blocks, bar.update, format_csv_block)
        seconds['csv'] = time.perf_counter() - start
        start = time.perf_counter()
        reachable_figure(stage / names[1], grid)
        torque_figure(stage / names[2], grid)
        seconds['figures'] = time.perf_counter() - start
    return {'grid': grid, 'worst': worst_static_torque(grid), 'seconds': seconds,
            'paths': [Path(directory) / name for name in names]}


def format_report(summary):
    """Text for stdout: the grid, its reachable share, the worst static torque per actuator."""
    grid = summary['grid']
    z, a = grid.z, grid.angles
    out = [f'grid: z {z[0]:g}..{z[-1]:g} m ({z.shape[0]}) x roll, pitch, yaw '
           f'{a[0]:g}..{a[-1]:g} deg ({a.shape[0]} each) = {grid.size:,} poses in '
           f'{grid.seconds:.2f} s',
           f'reachable: {int(grid.reachable.sum()):,} ({grid.reachable.mean():.1%}): joints '
           f'inside limits, inverse condition >= {grid.error_threshold:g}',
           'worst static holding torque over the reachable poses:']
    for i, worst in enumerate(summary['worst']):
        if worst is None:
            out.append(f'actuator {i}: no reachable pose')
            continue
        value, (wz, roll, pitch, yaw) = worst
        out.append(f'actuator {i}: {value:.4g} N m at z = {wz:.4g} m, roll {roll:g}, pitch '
                   f'{pitch:g}, yaw {yaw:g} deg')
    return '\n'.join(out)
