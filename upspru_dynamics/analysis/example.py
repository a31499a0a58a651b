"""
The reference example of doc/model.md §8: result CSV, work table (Table 5) and figures 4-8.

The work comes from the trajectory itself (a callable, by the 2^n doubling
rule of ``work``). ``example.csv`` is sampled on the uniform grid of the
finest level the rule evaluated, refined (by further doubling) to at least
``MIN_INTERVALS`` intervals for the figures: its samples include every one
the work integral used.
"""

from pathlib import Path
import time

import numpy as np

from .analyze import solve_rows
from .columns import RESULT
from .csv_io import write_csv_atomic
from .figures import example_figures
from .outdir import staged_directory
from .progress import Progress
from ..core.trajectory import reference_example
from ..core.work import DEFAULT_ERROR, motion_work

#: The paper's Table 5: work of motors 0..3 and the sum [J] (for its own, lost trajectory).
PAPER_TABLE5 = (4.471097, 0.018114, 0.030194, 0.020261, 4.539666)
#: Fewest intervals of example.csv (4096 over 4 s: about 1 kHz).
MIN_INTERVALS = 4096
WORK_COLUMNS = ('motor', 'required_work_J', 'net_work_J', 'positive_work_J', 'n',
                'intervals', 'error_J', 'converged')


def write_work_csv(path, work):
    """Write the work table: one row per motor 0..3 and ``sum`` (columns ``WORK_COLUMNS``)."""
    path = Path(path)
    lines = [','.join(WORK_COLUMNS)]
    for label, req, net, pos, n, intervals, err, conv in work.rows():
        lines.append(','.join([label, repr(req), repr(net), repr(pos), str(n), str(intervals),
                               repr(err), 'true' if conv else 'false']))
    tmp = path.with_name(f'.{path.name}.tmp')
    tmp.write_text('\n'.join(lines) + '\n')
    tmp.replace(path)
    return path


def format_table5(work):
    """Format the work table laid out like the paper's Table 5, beside the paper's figures."""
    head = (f'{"motor":>5}  {"W = int|P|dt [J]":>17}  {"net [J]":>11}  {"positive [J]":>12}  '
            f'{"n":>2}  {"error [J]":>9}  {"paper Table 5 [J]":>17}')
    out = ['Table 5: output work of the motors, reference example (doc/model.md §8) beside the '
           "paper's own trajectory (different motions: same order expected)",
           head, '-' * len(head)]
    for (label, req, net, pos, n, _, err, _), paper in zip(work.rows(), PAPER_TABLE5):
        out.append(f'{label:>5}  {req:17.6f}  {net:11.6f}  {pos:12.6f}  {n:2d}  {err:9.2e}  '
                   f'{paper:17.6f}')
    out.append(f'allowed error e = {work.tolerance:g} J; n: the 2^n-interval level each motor '
               'converged at')
    return '\n'.join(out)


def run_example(directory, model, error=DEFAULT_ERROR, stream=None):
    """
    Write example.csv, work.csv, fig4..fig8.png in ``directory``; return a summary dict.

    Summary keys: ``work`` (``WorkResult``), ``rows`` (of example.csv),
    ``paths``, ``seconds`` (per stage). All or nothing: on an error
    ``directory`` is left as it was.
    """
    with staged_directory(directory) as stage:
        summary = _write_example(stage, model, error, stream)
    summary['paths'] = [Path(directory) / path.name for path in summary['paths']]
    return summary


def _write_example(d, model, error, stream):
    """Write the example's files into the (staging) directory ``d``; the summary dict."""
    motion = reference_example()
    seconds = {}
    start = time.perf_counter()
    with Progress('work integral', 20, stream=stream) as bar:
        work = motion_work(model, motion, error=error, progress=lambda k, m: bar.update(k))
    seconds['work'] = time.perf_counter() - start
    intervals = int(work.intervals.max())
    while intervals < MIN_INTERVALS:
        intervals *= 2
    t = np.linspace(0.0, motion.duration, intervals + 1)
    states = motion(t)
    lines = np.arange(t.shape[0]) + 2
    start = time.perf_counter()
    with Progress('solving', t.shape[0], stream=stream) as bar:
        blocks, _ = solve_rows(model, t, states, lines, 'reference example', bar.update)
    with Progress('writing example.csv', t.shape[0], stream=stream) as bar:
        example_csv = write_csv_atomic(d / 'example.csv', RESULT, blocks, bar.update)
    work_csv = write_work_csv(d / 'work.csv', work)
    seconds['csv'] = time.perf_counter() - start
    start = time.perf_counter()
    sol = model.solve_batch(states)
    figures = example_figures(d, t, sol)
    seconds['figures'] = time.perf_counter() - start
    return {'work': work, 'rows': t.shape[0], 'paths': [example_csv, work_csv] + figures,
            'seconds': seconds}
