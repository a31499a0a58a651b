"""
``simulate``: a setpoint CSV through the closed loop (``upspru_dynamics.core.simulation``).

The setpoint file is read and checked as ``analyze`` does (errors name the
line and column); a row the controller model refuses is a ``CsvError`` at its
line; a loop that blows up is a ``PlantDiverged`` ("diverged at t = ...").
In every error case nothing is written (the CSV goes through a temporary
file). ``--plot`` runs the loop a second time with the other feedforward
setting, so the figure shows both; ``--bag`` writes the run as a ROS 2 bag
too (``bags.write_simulation_bag``). Setpoints may come from a bag.
"""

from pathlib import Path

import numpy as np

from .analyze import infeasible_row_error
from .bags import check_new_bag, load_setpoints, write_simulation_bag
from .csv_io import CsvError, write_csv_atomic
from .figures import pyplot
from .progress import Progress
from ..core.simulation import integration_steps, MAX_STEP, MAX_STEPS, PlantDiverged, \
    RESULT_COLUMNS, simulate


def simulate_file(model, setpoints, output, plant_model=None, plot=None, stream=None,
                  topic=None, bag=None, **loop):
    """
    Read ``setpoints``, run the loop, write ``output`` (and ``plot``, ``bag``); a summary dict.

    ``loop``: the keyword arguments of ``simulation.simulate`` (kp, kd,
    feedforward, torque_limit, ...). ``topic``: the setpoint topic when
    ``setpoints`` is a bag. ``bag``: a new bag directory for the run.
    Summary: ``result`` (the run's ``SimulationResult``), ``other`` (the run
    with the other feedforward setting, with ``plot``; else None), ``rows``,
    ``bag_counts`` (topic -> messages, with ``bag``).
    """
    if bag is not None:
        check_new_bag(bag)
    t, states, lines, unit = load_setpoints(setpoints, topic)
    n = t.shape[0]
    max_step = loop.get('max_step', MAX_STEP)
    steps = integration_steps(t, max_step)
    if steps > MAX_STEPS:
        raise CsvError(setpoints, int(lines[-1]), 't', f't from {float(t[0]):g} to '
                       f'{float(t[-1]):g} s takes {steps:.3g} integration steps of at most '
                       f'{max_step:g} s: more than {MAX_STEPS:,}', unit=unit)
    runs = [loop.get('feedforward', True)]
    if plot:
        runs.append(not runs[0])
    results = []
    for feedforward in runs:
        label = 'simulating' + ('' if feedforward else ' (no feedforward)')
        with Progress(label, n, stream=stream) as bar:
            try:
                results.append(simulate(model, t, states, plant_model,
                                        **dict(loop, feedforward=feedforward),
                                        progress=bar.update))
            except PlantDiverged as exc:
                kind = 'feedforward' if feedforward else 'no-feedforward'
                what = '' if feedforward == runs[0] else f' (the {kind} run for --plot)'
                raise PlantDiverged(f'{exc}{what}') from None
            except ValueError as exc:
                raise infeasible_row_error(setpoints, exc, 0, lines, unit) from None
    result = results[0]
    written = write_csv_atomic(output, RESULT_COLUMNS, [result.matrix()])
    counts = None
    try:
        if plot:
            with_ff, without = results if runs[0] else results[::-1]
            error_figure(plot, with_ff, without)
        if bag is not None:
            qd_ref = model.solve_batch(states, parts=False).qd
            counts = write_simulation_bag(bag, result, model, plant_model, qd_ref=qd_ref)
    except BaseException:
        written.unlink()                # all or nothing
        if plot:
            Path(plot).unlink(missing_ok=True)
        raise
    return {'result': result, 'other': results[1] if plot else None, 'rows': n,
            'bag_counts': counts}


def error_figure(path, with_ff, without):
    """
    One PNG: per actuator (2 x 2 panels) |q - q_ref| [m] over t on a log scale, both runs.

    The legend gives each run's RMS; the title the improvement (RMS ratio). The
    axis goes two decades under the least RMS; an error passing through zero
    below that is drawn on the bottom edge (not cut off).
    """
    plt = pyplot()
    fig, axes = plt.subplots(2, 2, figsize=(10.0, 7.0), dpi=100, sharex=True, sharey=True)
    tiny = 1e-15
    ratio = without.rms_error / np.maximum(with_ff.rms_error, tiny)
    floor = 10.0 ** (np.floor(np.log10(max(with_ff.rms_error.min(), tiny))) - 2)
    try:
        for i, ax in enumerate(axes.flat):
            for run, name, color in ((without, 'PD alone', 'tab:red'),
                                     (with_ff, 'feedforward + PD', 'tab:blue')):
                ax.semilogy(run.t, np.maximum(np.abs(run.error[:, i]), floor), color=color,
                            linewidth=1.0,
                            label=f'{name}: RMS {length_text(run.rms_error[i])}')
            times = f'{ratio[i]:,.0f}' if ratio[i] >= 10 else f'{ratio[i]:.1f}'
            ax.set_title(f'actuator {i}: feedforward {times}x smaller RMS', fontsize=10)
            ax.grid(True, which='major', alpha=0.3)
            ax.legend(fontsize=8, loc='lower center')
        axes[0, 0].set_ylim(bottom=floor)
        for ax in axes[:, 0]:
            ax.set_ylabel('|q - q_ref| [m]')
        for ax in axes[-1]:
            ax.set_xlabel('t [s]')
        fig.suptitle('Closed-loop tracking error per actuator, with and without feedforward')
        fig.tight_layout()
        fig.savefig(path)
    finally:
        plt.close(fig)
    return path


def length_text(value):
    """Engineering text of a length [m]: nm, µm or mm."""
    for scale, unit in ((1e-6, 'nm'), (1e-3, '\u00b5m'), (1.0, 'mm')):
        if abs(value) < scale:
            return f'{value / scale * 1e3:.3g} {unit}'
    return f'{value:.3g} m'


def format_summary(result):
    """Text table: RMS and max |error| per actuator [m], and saturated samples."""
    lines = [f'{"actuator":>8}  {"RMS |q - q_ref| [m]":>20}  {"max |q - q_ref| [m]":>20}  '
             f'{"saturated samples":>17}']
    for i in range(4):
        lines.append(f'{i:>8}  {result.rms_error[i]:20.3e}  {result.max_error[i]:20.3e}  '
                     f'{int(result.saturated[:, i].sum()):>17d}')
    return '\n'.join(lines)
