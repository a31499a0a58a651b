"""
Reading setpoint CSV files and writing CSV files atomically, at full float precision.

Errors in a setpoint file raise ``CsvError`` (a ``ValueError``) with one
line of text: ``FILE: line L, column 'C': problem`` (L counts the file's
lines from 1, the header being line 1). The documented problems:

- ``missing required column 'C'`` (line 1); also an unknown or duplicated
  column name, or no header;
- ``non-numeric value 'V'`` and ``non-finite value 'V'``;
- ``t = ... is not greater than the previous t = ... (line K)`` (the time
  axis must be strictly increasing);
- a row with the wrong number of fields;
- ``infeasible setpoint: ...`` (raised by ``analyze`` from the core's
  message, with the core's row mapped to the file's line).

Blank lines are skipped. Values are written with ``repr`` (the shortest
text that reads back to the identical float).
"""

import os
from pathlib import Path
import tempfile

import numpy as np

from .columns import OPTIONAL, REQUIRED, SETPOINT, STATE_COLUMN
from ..core.csv_table import read_table
from ..core.state import PlatformState, WIDTH


class CsvError(ValueError):
    """
    A problem in a CSV file, located by line and column.

    ``unit`` names what ``line`` counts: ``'line'`` in a CSV file; for a bag
    (``bags``) ``"topic 'T', message"``, the message's number in its topic.
    """

    def __init__(self, path, line, column, problem, unit='line'):
        if not column:
            where = f'{unit} {line}'
        elif ',' in column:
            where = f'{unit} {line}, columns {column}'
        else:
            where = f'{unit} {line}, column {column!r}'
        super().__init__(f'{path}: {where}: {problem}')
        self.path, self.line, self.column, self.problem = str(path), line, column, problem


def read_setpoints(path):
    """
    Read a setpoint CSV: returns (t (N,) [s], PlatformState batch, line numbers (N,)).

    Optional columns default to 0. Raises ``CsvError`` (see module docstring).
    """
    path = Path(path)
    header, header_line, rows, lines = read_table(path)
    if header is None:
        raise CsvError(path, 1, None, 'empty file: a header row is required with columns '
                       + ', '.join(REQUIRED))
    _check_header(path, header, header_line)
    if not rows:
        raise CsvError(path, header_line + 1, None, 'no data rows after the header')
    width = len(header)
    for row, line in zip(rows, lines):
        if len(row) != width:
            raise CsvError(path, line, None, f'{len(row)} fields, expected {width} (as the '
                           'header)')
    try:
        values = np.array(rows, dtype=float)
    except ValueError:
        values = None
    if values is None or not np.all(np.isfinite(values)):
        values = _convert_checked(path, header, rows, lines)
    lines = np.array(lines)
    col = {name: k for k, name in enumerate(header)}
    t = values[:, col['t']]
    step = np.diff(t)
    if np.any(step <= 0):
        k = int(np.argmax(step <= 0)) + 1
        raise CsvError(path, int(lines[k]), 't', f't = {float(t[k])!r} is not greater than '
                       f'the previous t = {float(t[k - 1])!r} (line {lines[k - 1]}): the time '
                       'axis must be strictly increasing')
    data = np.zeros((values.shape[0], WIDTH))
    for name, k in col.items():
        if name != 't':
            data[:, STATE_COLUMN[name]] = values[:, k]
    return t, PlatformState.from_array(data), lines


def _check_header(path, header, line):
    seen = set()
    for name in header:
        if name in seen:
            raise CsvError(path, line, name, 'duplicated column')
        if name not in SETPOINT:
            raise CsvError(path, line, name, 'unknown column (required: ' + ', '.join(REQUIRED)
                           + '; optional: ' + ', '.join(OPTIONAL) + ')')
        seen.add(name)
    for name in REQUIRED:
        if name not in seen:
            raise CsvError(path, line, name, f'missing required column {name!r}')


def _convert_checked(path, header, rows, lines):
    """Cell by cell (the slow path, taken only when the fast one failed): locate the bad value."""
    out = np.empty((len(rows), len(header)))
    for r, (row, line) in enumerate(zip(rows, lines)):
        for k, (name, cell) in enumerate(zip(header, row)):
            try:
                value = float(cell)
            except ValueError:
                raise CsvError(path, line, name, f'non-numeric value {cell!r}') from None
            if not np.isfinite(value):
                raise CsvError(path, line, name, f'non-finite value {cell!r}')
            out[r, k] = value
    return out


def format_rows(matrix):
    """CSV text of a 2-D float array, one line per row, values as ``repr``."""
    return ''.join(','.join(map(repr, row)) + '\n' for row in np.asarray(matrix).tolist())


def write_csv_atomic(path, header, blocks, progress=None, formatter=None):
    """
    Write ``header`` and the row blocks (iterable of 2-D arrays) to ``path``.

    The text goes to a temporary file beside ``path`` that is renamed onto
    it at the end; on any error it is removed, so no partial file is left.
    ``progress``: optional callable(rows written so far). ``formatter``:
    block -> CSV text (default ``format_rows``).
    """
    path = Path(path)
    directory = path.parent if str(path.parent) else Path('.')
    formatter = format_rows if formatter is None else formatter
    fd, tmp = tempfile.mkstemp(prefix=f'.{path.name}.', suffix='.tmp', dir=directory)
    try:
        os.chmod(tmp, 0o666 & ~_umask())
        with os.fdopen(fd, 'w', newline='') as out:
            out.write(','.join(header) + '\n')
            done = 0
            for block in blocks:
                out.write(formatter(block))
                done += len(block)
                if progress is not None:
                    progress(done)
        os.replace(tmp, path)
    except BaseException:
        try:
            os.unlink(tmp)
        except OSError:
            pass
        raise
    return path


def _umask():
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


def write_setpoints(path, t, states, with_jerk=True):
    """Write a setpoint CSV (required columns, plus jz, ddw* when ``with_jerk``)."""
    names = list(REQUIRED) + (['jz', 'ddwx', 'ddwy', 'ddwz'] if with_jerk else [])
    data = states.data
    matrix = np.column_stack([t] + [data[:, STATE_COLUMN[name]] for name in names[1:]])
    return write_csv_atomic(path, names, [matrix])
