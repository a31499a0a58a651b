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

(the first of them in the file, by line then column: ``core.csv_table``, the one reader)
- ``infeasible setpoint: ...`` (raised by ``analyze`` from the core's
  message, with the core's row mapped to the file's line).

Blank lines are skipped. Values are written with ``repr`` (the shortest
text that reads back to the identical float); ``float_text.format_rows`` makes that text for
a float array at once, with numpy (``repr`` costs about a microsecond a value).
"""

import locale
import os
from pathlib import Path
import tempfile

import numpy as np

from .float_text import format_lines
from ..core import csv_table
from ..core.csv_table import SETPOINT_REQUIRED, STATE_COLUMN, TableError
from ..core.state import PlatformState


class CsvError(TableError):
    """
    A problem in a CSV file, located by line and column (``core.csv_table.TableError``).

    ``unit`` names what ``line`` counts: ``'line'`` in a CSV file; for a bag
    (``bags``) ``"topic 'T', message"``, the message's number in its topic.
    """


def read_setpoints(path):
    """
    Read a setpoint CSV: returns (t (N,) [s], PlatformState batch, line numbers (N,)).

    Optional columns default to 0. Raises ``CsvError`` (see module docstring).
    """
    t, data, lines = csv_table.read_setpoints(path, error=CsvError)
    return t, PlatformState.from_array(data), lines


def write_atomic(path, write):
    """
    Write ``path`` through ``write(binary file)``, whole or not at all; return the path.

    The bytes go to a temporary file beside ``path`` (permissions as ``open``
    gives) that is renamed onto it at the end; on any error it is removed,
    so no partial file is left.
    """
    path = Path(path)
    directory = path.parent if str(path.parent) else Path('.')
    try:
        fd, tmp = tempfile.mkstemp(prefix=f'.{path.name}.', suffix='.tmp', dir=directory)
    except OSError as exc:                      # name the file asked for, not the temporary
        raise OSError(exc.errno, f'cannot write: {exc.strerror}', str(path)) from None
    try:
        os.chmod(tmp, 0o666 & ~_umask())
        with os.fdopen(fd, 'wb') as out:
            write(out)
        os.replace(tmp, path)
    except BaseException:
        try:
            os.unlink(tmp)
        except OSError:
            pass
        raise
    return path


def write_csv_atomic(path, header, blocks, progress=None, formatter=None):
    """
    Write ``header`` and the row blocks (iterable of 2-D arrays) to ``path`` (``write_atomic``).

    ``progress``: optional callable(rows written so far). ``formatter``:
    block -> CSV text, a str or bytes (default ``format_rows``). A str is
    written in the locale's encoding (as ``open`` does), line ends as they are.
    """
    formatter = format_lines if formatter is None else formatter
    encoding = locale.getpreferredencoding(False)

    def write(out):
        out.write((','.join(header) + '\n').encode(encoding))
        done = 0
        for block in blocks:
            text = formatter(block)
            out.write(text.encode(encoding) if isinstance(text, str) else text)
            done += len(block)
            if progress is not None:
                progress(done)
    return write_atomic(path, write)


def _umask():
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


def write_setpoints(path, t, states, with_jerk=True):
    """Write a setpoint CSV (required columns, plus jz, ddw* when ``with_jerk``)."""
    names = list(SETPOINT_REQUIRED) + (['jz', 'ddwx', 'ddwy', 'ddwz'] if with_jerk else [])
    data = states.data
    matrix = np.column_stack([t] + [data[:, STATE_COLUMN[name]] for name in names[1:]])
    return write_csv_atomic(path, names, [matrix])
