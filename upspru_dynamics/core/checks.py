"""
The input checks of the core: magnitudes, planar motion, unit quaternion, singular poses.

``StateChecks`` holds the tolerances (see ``RobotModel``); its methods raise
``ValueError`` naming the field and, for a batch, the row.
"""

import math
import operator

import numpy as np

from .state import Column, field_of_column, PLANAR_COLUMNS

#: Default bound on |every input value| (SI units; beyond it results could overflow).
MAX_MAGNITUDE = 1e6

_QUAT = Column.ORIENTATION
_planar = operator.itemgetter(*PLANAR_COLUMNS)


class StateChecks:
    """Tolerances of the input checks and the checks themselves (no state)."""

    def __init__(self, planar_tolerance, quaternion_tolerance, singular_tolerance,
                 max_magnitude):
        self.planar_tolerance = float(planar_tolerance)
        self.quaternion_tolerance = float(quaternion_tolerance)
        self.singular_tolerance = float(singular_tolerance)
        self.max_magnitude = float(max_magnitude)

    def singular(self, det, icond):
        """Refuse one singular pose (inverse condition below ``singular_tolerance``)."""
        if not icond >= self.singular_tolerance:
            raise ValueError(f'singular pose: inverse condition {icond:.3g} below '
                             f'{self.singular_tolerance:g}, det J = {det:.3g}')

    def one(self, values, data):
        """``rows`` for one state's values (floats), without numpy calls when valid."""
        qx, qy, qz, qw = values[_QUAT]
        bound = self.max_magnitude
        planar = _planar(values)
        if not (math.isfinite(sum(values))          # NaN and inf propagate into the sum
                and -bound <= min(values) and max(values) <= bound
                and -self.planar_tolerance <= min(planar)
                and max(planar) <= self.planar_tolerance
                and abs((qx * qx + qy * qy + qz * qz + qw * qw) ** 0.5 - 1.0)
                <= self.quaternion_tolerance):
            self.rows(data[None, :])

    def columns_valid(self, columns):
        """Whether state columns (31, n) pass ``rows``, by reductions only."""
        if not (columns.max() <= self.max_magnitude and columns.min() >= -self.max_magnitude):
            return False                        # first: a huge value would overflow the norm
        lo, hi = (1.0 - self.quaternion_tolerance) ** 2, (1.0 + self.quaternion_tolerance) ** 2
        quat = columns[_QUAT]
        norm2 = (quat * quat).sum(0)
        return bool(np.abs(columns[PLANAR_COLUMNS]).max() <= self.planar_tolerance
                    and norm2.min() >= lo and norm2.max() <= hi)

    def rows(self, data, offset=0):
        """
        Validate raw state rows, shape (N, 31): magnitudes, planar motion, unit quaternion.

        Raises ``ValueError`` for the first bad row, naming the field and, for a
        batch, the row (+ ``offset``).
        """
        mag = np.abs(data)
        too_big = ~(mag <= self.max_magnitude)             # NaN too
        planar = mag[:, PLANAR_COLUMNS] > self.planar_tolerance
        quat = data[:, _QUAT]
        with np.errstate(over='ignore', invalid='ignore'):     # huge values: reported above
            norm = np.sqrt((quat * quat).sum(-1))
        off_unit = ~(np.abs(norm - 1.0) <= self.quaternion_tolerance)
        bad = too_big.any(1) | planar.any(1) | off_unit
        if not bad.any():
            return
        row = int(np.argmax(bad))
        where = _row(data, row, offset)
        if too_big[row].any():
            col = int(np.argmax(too_big[row]))
            value = data[row, col]
            what = 'non-finite' if not math.isfinite(value) else \
                f'too large (|value| > {self.max_magnitude:g})'
            raise ValueError(f'{field_of_column(col)} is {what}: {value}{where}')
        if planar[row].any():
            col = PLANAR_COLUMNS[int(np.argmax(planar[row]))]
            raise ValueError(f'{field_of_column(col)} = {data[row, col]} is off zero: the '
                             f'platform cannot move in x or y (tolerance '
                             f'{self.planar_tolerance:g}){where}')
        raise ValueError(f'orientation is not a unit quaternion: norm {norm[row]:.9g} '
                         f'(tolerance {self.quaternion_tolerance:g}){where}')


class BatchSingularCheck:
    """Refuses a chunk holding a singular pose, naming the first row."""

    def __init__(self, tolerance, offset):
        self.tolerance = tolerance
        self.offset = offset

    def __call__(self, det, icond):
        bad = ~(icond >= self.tolerance)
        if bad.any():
            k = int(np.argmax(bad))
            raise ValueError(f'singular pose: inverse condition {icond[k]:.3g} below '
                             f'{self.tolerance:g}, det J = {det[k]:.3g} (row {self.offset + k})')


def _row(data, row, offset=0):
    return f' (row {row + offset})' if data.shape[0] > 1 or offset else ''
