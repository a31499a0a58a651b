"""
The one reader of CSV files: setpoint files, logs, anything with a header row.

``read_table`` splits a file into its header and rows of text with the line
number of each; ``read_values`` turns the rows into numbers, refusing
(``TableError``, naming the file, the line and the column) a row with another
number of fields than the header, a non-numeric or a non-finite value;
``read_columns`` does both with the header's checks (missing, unknown,
duplicated columns, no data rows); ``read_setpoints`` reads a setpoint file
(doc/interface.md, "CSV columns") into the rows of ``PlatformState.data``,
its time axis checked (``time_axis_problem``: increasing, no absurd time or
gap).

A file is UTF-8 text; a leading byte order mark (Excel's "CSV UTF-8") is
skipped. Another encoding is refused at the line of its first undecodable
byte.
"""

import codecs
import csv
import io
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
#: A time step longer than this many median steps is refused (a mistyped t, not a pause).
MAX_GAP = 1000
#: Largest |t| [s] of a time axis (a Unix time stamp, about 1.7e9 s, is inside).
MAX_TIME = 1e10
#: Longest text of a cell or a column name quoted in a message (longer ones are cut).
QUOTE_CHARS = 40


def quoted(text):
    """Return ``repr(text)``, cut to about ``QUOTE_CHARS`` characters (binary junk stays short)."""
    text = str(text)
    return repr(text) if len(text) <= QUOTE_CHARS else repr(text[:QUOTE_CHARS - 3]) + '...'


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
            where = f'{unit} {line}, column {quoted(column)}'
        super().__init__(f'{path}: {where}: {problem}')
        self.path, self.line, self.column, self.problem = str(path), line, column, problem


def read_table(path, error=TableError):
    """
    Return (header, header_line, rows, lines) of the CSV file ``path``.

    Blank lines are skipped; the first other line is the header (cells
    stripped; None, 0 for a file without one); ``rows`` are the lists of
    cells after it, ``lines`` their line numbers in the file. UTF-8, a
    leading byte order mark skipped. ValueError naming the file if it
    cannot be read; ``error`` (``TableError``) at the line where it stops
    being UTF-8 text or CSV.
    """
    path = Path(path)
    try:
        data = path.read_bytes()
    except OSError as exc:
        raise ValueError(f'{path}: cannot read: {exc.strerror}') from None
    if data.startswith(codecs.BOM_UTF8):
        data = data[len(codecs.BOM_UTF8):]
    try:
        text = data.decode('utf-8')
    except UnicodeDecodeError as exc:
        raise error(path, data.count(b'\n', 0, exc.start) + 1, None,
                    f'not UTF-8 text (byte 0x{data[exc.start]:02x}): save the file as UTF-8 '
                    '(Excel: "CSV UTF-8")') from None
    header, header_line, rows, lines = None, 0, [], []
    reader = csv.reader(io.StringIO(text, newline=''))
    try:
        for row in reader:
            if not row or all(not cell.strip() for cell in row):
                continue
            if header is None:
                header = [cell.strip() for cell in row]
                header_line = reader.line_num
                continue
            rows.append(row)
            lines.append(reader.line_num)
    except csv.Error as exc:
        raise error(path, reader.line_num, None, f'not CSV text: {exc}') from None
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
                raise error(path, line, name, f'non-numeric value {quoted(cell)}') from None
            if not np.isfinite(value):
                raise error(path, line, name, f'non-finite value {quoted(cell)}')
            out[r, k] = value
    return out


def time_axis_problem(t, where=lambda k: ''):
    """
    Return (k, problem) for the first bad time of ``t`` (N,) [s] (finite), or None.

    In the order of the rows: |t| beyond ``MAX_TIME``; a t not greater than
    the one before; a step longer than ``MAX_GAP`` times the median step (a
    mistyped t: the median is the file's sampling step). ``where(k)``: the
    place of row k for the text, e.g. ``' (line 7)'``.
    """
    t = np.asarray(t, dtype=float)
    if t.shape[0] == 0:
        return None
    huge = ~(np.abs(t) <= MAX_TIME)
    with np.errstate(over='ignore', invalid='ignore'):
        step = np.diff(t)
    median = float(np.median(step)) if step.size else 0.0
    back = step <= 0
    gap = step > MAX_GAP * median if median > 0 else np.zeros_like(back)
    first = [int(np.argmax(bad)) + shift for bad, shift in ((huge, 0), (back, 1), (gap, 1))
             if bad.any()]
    if not first:
        return None
    k = min(first)
    now = repr(float(t[k]))
    if huge[k]:
        return k, f't = {now} s is beyond +-{MAX_TIME:g} s'
    before = f'the previous t = {float(t[k - 1])!r}{where(k - 1)}'
    if back[k - 1]:
        return k, (f't = {now} is not greater than {before}: the time axis must be strictly '
                   'increasing')
    return k, (f't = {now} is {float(step[k - 1]):g} s after {before}: '
               f'{float(step[k - 1]) / median:,.0f} times the median step {median:g} s (at most '
               f'{MAX_GAP} times; a mistyped t?)')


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
    header, header_line, rows, lines = read_table(path, error)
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
        if header.count(name) > 1:
            raise error(path, header_line, name, 'duplicated column')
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
    (``POSE_REQUIRED`` for a file of poses). t must increase strictly, with
    no absurd time or gap (``time_axis_problem``).
    """
    header, values, lines = read_columns(path, required, SETPOINT_COLUMNS, error)
    col = {name: k for k, name in enumerate(header)}
    t = values[:, col['t']]
    problem = time_axis_problem(t, lambda k: f' (line {lines[k]})')
    if problem is not None:
        raise error(path, int(lines[problem[0]]), 't', problem[1])
    data = np.zeros((values.shape[0], WIDTH))
    for name, k in col.items():
        if name != 't':
            data[:, STATE_COLUMN[name]] = values[:, k]
    return t, data, lines
