"""
The reach rule of ``place`` and ``design`` (doc/design.md): poses the watchdog serves calmly.

A pose is reachable when every joint is inside its limits by the
watchdog's ``joint_margin`` (``MARGIN``, 0.005 m) and the inverse condition
number is at least twice the watchdog's error threshold
(``MIN_INVERSE_CONDITION``, 0.008), as ``excite``'s motions are. Both come
from the watchdog's defaults (``logic.watchdog.WatchdogConfig``).
"""

import numpy as np

from ..logic.watchdog import WatchdogConfig

MARGIN = WatchdogConfig().joint_margin                          # [m]
MIN_INVERSE_CONDITION = 2.0 * WatchdogConfig().error_threshold


def joint_excess(q, limits, margin=MARGIN):
    """
    Per pose, how far the worst joint is outside its limits shrunk by ``margin`` [m].

    ``q`` (n, 4) [m], ``limits`` (4, 2) [m]; <= 0 inside (n,).
    """
    lo = limits[:, 0] + margin
    hi = limits[:, 1] - margin
    return np.maximum(lo - q, q - hi).max(axis=1)


def reachable(q, icond, limits):
    """Per pose (n,): inside the limits by ``MARGIN`` and ``icond >= MIN_INVERSE_CONDITION``."""
    return (joint_excess(q, limits) <= 0.0) & (icond >= MIN_INVERSE_CONDITION)
