"""
The one reader of CSV files: setpoint files, logs, anything with a header row.

``read_table`` splits a file into its header and rows of text with the line
number of each; ``read_values`` turns the rows into numbers, refusing
(``TableError``, naming the file, the line and the column) a row with another
number of fields than the header, a non-numeric or a non-finite value;
``read_columns`` does both with the header's checks (missing, unknown,
duplicated columns, no data rows); ``read_setpoints`` reads a setpoint file
(doc/interface.md, "CSV columns") into the rows of ``PlatformState.data``,
its time axis checked (``first_not_increasing``).
"""

import csv
from pathlib import Path

import numpy as np

from .state import Column, WIDTH

#: Setpoint columns every analysis tool requires: t [s], the pose, twist and acceleration.
SETPOINT_REQUIRED = ('t', 'z', 'qx', 'qy', 'qz', 'qw', 'vz', 'wx', 'wy', 'wz',
                     'az', 'dwx', 'dwy', 'dwz')
#: Setpoint columns that may be absent (0): the jerk and the external wrench at the COM.
SETPOINT_OPTIONAL = ('jz', 'ddwx', 'ddwy', 'ddwz', 'fx', 'fy', 'fz', 'mx', 'my', 'mz')
SETPOINT_COLUMNS = SETPOINT_REQUIRED + SETPOINT_OPTIONAL
#: The columns a pose alone needs (the demo plays a file of poses, rates optional).
POSE_REQUIRED = SETPOINT_REQUIRED[:6]
#: Setpoint column (all but t) -> column of ``PlatformState.data``: the CSV names are the
#: ``Column`` names in lower case (``vz`` is ``Column.VZ``).
STATE_COLUMN = {name: getattr(Column, name.upper()) for name in SETPOINT_COLUMNS[1:]}


class TableError(ValueError):
    """
    A problem in a CSV file, located by line and column: ``FILE: line L, column 'C': problem``.

    ``column``: a name, several (``'qx, qw'``: ``columns qx, qw``) or None (the
    line alone). ``unit`` names what ``line`` counts: ``'line'`` in a CSV file
    (a bag's reader counts messages).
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


def read_table(path):
    """
    Return (header, header_line, rows, lines) of the CSV file ``path``.

    Blank lines are skipped; the first other line is the header (cells
    stripped; None, 0 for a file without one); ``rows`` are the lists of
    cells after it, ``lines`` their line numbers in the file. ValueError
    naming the file if it cannot be read.
    """
    path = Path(path)
    try:
        handle = open(path, newline='')
    except OSError as exc:
        raise ValueError(f'{path}: cannot read: {exc.strerror}') from None
    header, header_line, rows, lines = None, 0, [], []
    with handle:
        reader = csv.reader(handle)
        for row in reader:
            if not row or all(not cell.strip() for cell in row):
                continue
            if header is None:
                header = [cell.strip() for cell in row]
                header_line = reader.line_num
                continue
            rows.append(row)
            lines.append(reader.line_num)
    return header, header_line, rows, lines


def read_values(path, header, rows, lines, error=TableError):
    """
    Return the cells of ``rows`` (``read_table``) as an (N, len(header)) float array.

    Each cell is read as ``float`` reads it. Raises ``error`` (``TableError``
    or a subclass) at the first problem in the file (by line, then column): a
    row of another number of fields than the header (``N fields, expected
    W (as the header)``), ``non-numeric value 'V'``, ``non-finite value 'V'``.
    """
    width = len(header)
    count = next((r for r, row in enumerate(rows) if len(row) != width), len(rows))
    try:
        values = np.array(rows[:count], dtype=float).reshape(count, width)
    except ValueError:
        values = None
    if values is None or not np.all(np.isfinite(values)):
        values = _cell_by_cell(path, header, rows[:count], lines, error)
    if count < len(rows):
        raise error(path, lines[count], None, f'{len(rows[count])} fields, expected {width} '
                    '(as the header)')
    return values


def _cell_by_cell(path, header, rows, lines, error):
    """Read the rows cell by cell (the slow path, when the fast one failed): find the bad one."""
    out = np.empty((len(rows), len(header)))
    for r, (row, line) in enumerate(zip(rows, lines)):
        for k, (name, cell) in enumerate(zip(header, row)):
            try:
                value = float(cell)
            except ValueError:
                raise error(path, line, name, f'non-numeric value {cell!r}') from None
            if not np.isfinite(value):
                raise error(path, line, name, f'non-finite value {cell!r}')
            out[r, k] = value
    return out


def first_not_increasing(t):
    """Return the index of the first time not greater than the one before, None if none."""
    step = np.diff(t)
    if np.any(step <= 0):
        return int(np.argmax(step <= 0)) + 1
    return None


def read_columns(path, required, known=None, error=TableError):
    """
    Return (header, values (N, len(header)), lines (N,)) of a CSV file with a header row.

    ``required`` columns must be in the header. With ``known``, every column
    must be one of them and none may repeat; without, the other columns are
    ignored (not read: ``header`` and ``values`` are the required columns
    alone, in ``required``'s order). At least one data row. ``error`` at the
    first problem, naming the file, the line and the column.
    """
    path = Path(path)
    header, header_line, rows, lines = read_table(path)
    if header is None:
        raise error(path, 1, None, 'empty file: a header row is required with columns '
                    + ', '.join(required))
    if known is not None:
        seen = set()
        for name in header:
            if name in seen:
                raise error(path, header_line, name, 'duplicated column')
            if name not in known:
                optional = [k for k in known if k not in required]
                raise error(path, header_line, name, 'unknown column (required: '
                            + ', '.join(required) + '; optional: ' + ', '.join(optional) + ')')
            seen.add(name)
    for name in required:
        if name not in header:
            raise error(path, header_line, name, f'missing required column {name!r}')
    if not rows:
        raise error(path, header_line + 1, None, 'no data rows after the header')
    if known is None:
        width = len(header)
        for row, line in zip(rows, lines):
            if len(row) != width:
                raise error(path, line, None, f'{len(row)} fields, expected {width} (as the '
                            'header)')
        index = [header.index(name) for name in required]
        header, rows = list(required), [[row[k] for k in index] for row in rows]
    return header, read_values(path, header, rows, lines, error), np.array(lines)


def read_setpoints(path, required=SETPOINT_REQUIRED, error=TableError):
    """
    Read a setpoint CSV: (t (N,) [s], data (N, WIDTH) of ``PlatformState``, lines (N,)).

    Optional columns are 0; ``required`` the columns that must be there
    (``POSE_REQUIRED`` for a file of poses). t must increase strictly.
    """
    header, values, lines = read_columns(path, required, SETPOINT_COLUMNS, error)
    col = {name: k for k, name in enumerate(header)}
    t = values[:, col['t']]
    k = first_not_increasing(t)
    if k is not None:
        raise error(path, int(lines[k]), 't', f't = {float(t[k])!r} is not greater than '
                    f'the previous t = {float(t[k - 1])!r} (line {lines[k - 1]}): the time '
                    'axis must be strictly increasing')
    data = np.zeros((values.shape[0], WIDTH))
    for name, k in col.items():
        if name != 't':
            data[:, STATE_COLUMN[name]] = values[:, k]
    return t, data, lines
