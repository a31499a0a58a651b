"""
A CSV file as a header and rows of text, with the line number of each: the tools' one reader.

``read_table`` splits a file into its header and rows; ``read_values`` turns the
rows into numbers, refusing (``TableError``, naming the file, the line and the
column) a row with another number of fields than the header, a non-numeric or
a non-finite value.
"""

import csv
from pathlib import Path

import numpy as np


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
