"""A CSV file as a header and rows of text, with the line number of each: the tools' one reader."""

import csv
from pathlib import Path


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
