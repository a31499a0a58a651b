"""
A setpoint CSV through the dynamics core: every row solved (``solve_batch``), results CSV out.

Rows are solved in vectorised blocks of ``BLOCK`` rows (bounded memory, and
a progress bar). An infeasible row raises ``CsvError`` at the file's line,
with the core's message (e.g. a singular pose or a non-unit quaternion) and
the CSV column(s) concerned. Joints outside their limits are solvable: they
are counted in the returned summary, not refused.
"""

import re

import numpy as np

from .bags import load_setpoints
from .columns import FIELD_TO_CSV, PER_ACTUATOR, RESULT
from .csv_io import CsvError, write_csv_atomic
from .progress import Progress
from ..core.dynamics import BODIES, CAUSES

BLOCK = 20000
_ROW = re.compile(r'\s*\(row (\d+)\)')
_FIELD = re.compile(r'\b([a-z_]+\[[xyzw]\])')


def result_matrix(t, sol):
    """(N, len(RESULT)) array in the column order of ``columns.RESULT``."""
    per = [getattr(sol, name) for name in PER_ACTUATOR]
    n = sol.q.shape[0]
    blocks = [np.asarray(t, dtype=float).reshape(n, 1),
              np.stack(per, axis=-1).reshape(n, 4 * len(PER_ACTUATOR))]
    for parts in (sol.tau_parts, sol.power_parts):
        blocks.append(np.concatenate([parts[b][c] for b in BODIES for c in CAUSES], axis=1))
    blocks.append(np.column_stack([sol.det_jacobian, sol.inverse_condition]))
    blocks.append(sol.tau_friction)
    return np.concatenate(blocks, axis=1)


def infeasible_row_error(path, exc, offset, lines, unit='line'):
    """Make the CsvError of the core's ValueError, its ``(row k)`` mapped to the file's line."""
    msg = str(exc)
    match = _ROW.search(msg)
    row = offset + (int(match.group(1)) if match else 0)
    msg = _ROW.sub('', msg)
    fields = _FIELD.findall(msg)
    if fields and fields[0] in FIELD_TO_CSV:
        column = FIELD_TO_CSV[fields[0]]
    elif 'quaternion' in msg:
        column = 'qx, qy, qz, qw'
    elif 'singular' in msg:
        column = 'z, qx, qy, qz, qw'
    else:
        column = None
    return CsvError(path, int(lines[row]), column, f'infeasible setpoint: {msg}', unit=unit)


def solve_blocks(model, states, lines, path='<setpoints>', parts=True, progress=None,
                 unit='line'):
    """
    Solve every row in blocks of ``BLOCK``: yields (start, stop, ``Solution`` of those rows).

    The ``Solution`` is refilled by the next block (``out=``): copy what you
    keep before asking for the next. An infeasible row raises ``CsvError``
    at its line of ``path`` (``unit``: what ``lines`` count, see
    ``bags.load_setpoints``). ``progress``: optional callable(rows solved).
    """
    n = states.data.shape[0]
    sol = None
    for start in range(0, n, BLOCK):
        stop = min(start + BLOCK, n)
        reuse = sol if sol is not None and stop - start == BLOCK else None
        try:
            sol = model.solve_batch(states[start:stop], parts=parts, out=reuse)
        except ValueError as exc:
            raise infeasible_row_error(path, exc, start, lines, unit) from None
        yield start, stop, sol
        if progress is not None:
            progress(stop)


def solve_rows(model, t, states, lines, path='<setpoints>', progress=None, unit='line'):
    """Solve every row; returns (list of result blocks, out-of-range mask (N, 4))."""
    blocks, out_of_range = [], []
    for start, stop, sol in solve_blocks(model, states, lines, path, progress=progress,
                                         unit=unit):
        blocks.append(result_matrix(t[start:stop], sol))
        out_of_range.append(sol.joints_out_of_range)
    return blocks, np.concatenate(out_of_range, axis=0)


def analyze_file(model, setpoints, output, stream=None, topic=None):
    """
    Read ``setpoints`` (a CSV file or a bag), solve, write ``output`` atomically; a summary dict.

    Summary: ``rows``; ``out_of_range`` (rows with a joint outside its
    limits); ``first_out_of_range_line`` (or None; a message number for a
    bag); ``unit`` (what that number counts). ``stream``: where the progress
    bar goes (default stderr; silent if not a terminal). ``topic``: the
    bag's setpoint topic (``bags.read_setpoint_bag``).
    """
    t, states, lines, unit = load_setpoints(setpoints, topic)
    n = t.shape[0]
    with Progress('solving', n, stream=stream) as bar:
        blocks, oor = solve_rows(model, t, states, lines, setpoints, bar.update, unit)
    with Progress('writing', n, stream=stream) as bar:
        write_csv_atomic(output, RESULT, _split(blocks, 2000), bar.update)
    rows = oor.any(axis=1)
    return {'rows': n, 'out_of_range': int(rows.sum()), 'unit': unit,
            'first_out_of_range_line': int(lines[np.argmax(rows)]) if rows.any() else None}


def _split(blocks, size):
    for block in blocks:
        for i in range(0, block.shape[0], size):
            yield block[i:i + size]
