"""
A whole platform trajectory judged and solved at once, whole or not at all (no ROS).

``judge_trajectory(model, rows, times_ns, config, max_points)`` applies to
every point what the watchdog applies to one setpoint (``Watchdog.screen``,
then the solved result as ``Watchdog.judge`` sees it: non-finite input or
result, x/y motion, quaternion, a singular pose, joint limits, the effort
limit; values beyond the model's ``max_magnitude``), plus the trajectory's own
rules: 1 to ``max_points`` points, times strictly increasing. The checks run
vectorised over the points and the batch path solves them; the reason of the
first bad point comes from the watchdog itself, so it reads as a setpoint's
and starts with ``point <index>:``.
"""

from dataclasses import dataclass

import numpy as np

from .watchdog import Watchdog
from ..core.state import Column, PlatformState
from ..core.units import S_PER_NS

_PLANAR = [Column.X, Column.Y, Column.VX, Column.VY, Column.AX, Column.AY]


@dataclass
class TrajectoryVerdict:
    """
    The outcome: ``solution`` (batch, parts=False) if every point passed, else None.

    ``error``: the reason nothing may be published ('point k: ...'), or None;
    ``warning``: the first point a setpoint would WARN for (near-singular, a
    joint within its margin), or None.
    """

    solution: object = None
    error: str = None
    warning: str = None


def judge_trajectory(model, rows, times_ns, config, max_points):
    """
    Judge and solve the state rows (N, 31) of a trajectory at ``times_ns`` (N,) [ns].

    ``config``: the watchdog's ``WatchdogConfig``. ``rows`` are fixed in place
    as ``Watchdog.screen`` fixes a setpoint (quaternions normalised, tolerated
    x/y offsets zeroed).
    """
    n = rows.shape[0]
    if not 1 <= n <= max_points:
        return TrajectoryVerdict(error=f'trajectory has {n} points; 1 to '
                                 f'max_trajectory_points = {max_points} allowed')
    steps = np.diff(times_ns)
    if n > 1 and not (steps > 0).all():
        k = int(np.argmax(steps <= 0)) + 1
        now, before = times_ns[k] * S_PER_NS, times_ns[k - 1] * S_PER_NS
        return TrajectoryVerdict(error=f'point {k}: time_from_start {now:.9g} s '
                                 f"is not after point {k - 1}'s {before:.9g} s")
    first_bad = _first_unscreened(model, rows, config)
    solved = n if first_bad is None else first_bad
    while solved:
        try:
            sol = model.solve_batch(PlatformState.from_array(rows[:solved]), parts=False)
        except ValueError as exc:
            # A pose the core refuses as singular (its tolerance is far below the
            # watchdog's error threshold): cut before the first point the watchdog
            # calls singular, and judge what precedes it.
            singular = _first_singular(model, rows[:solved], config)
            if singular is None:            # not expected after the checks; still named
                return TrajectoryVerdict(error=f'points 0..{solved - 1}: {exc}')
            first_bad = solved = singular
            continue
        verdict = _judge_solved(sol, config)
        if verdict.error is not None or first_bad is None:
            return verdict
        break
    return TrajectoryVerdict(error=_screen_reason(model, rows, first_bad, config))


def _first_unscreened(model, rows, config):
    """Index of the first point ``Watchdog.screen`` (or the core's bounds) refuses; fixes rows."""
    with np.errstate(invalid='ignore', over='ignore'):
        finite = np.isfinite(rows).all(axis=1)
        bounded = (np.abs(rows) <= model.max_magnitude).all(axis=1)
        planar = (np.abs(rows[:, _PLANAR]) <= config.position_tolerance).all(axis=1)
        qx, qy, qz, qw = (rows[:, c] for c in (Column.QX, Column.QY, Column.QZ, Column.QW))
        norm = np.sqrt(qx * qx + qy * qy + qz * qz + qw * qw)   # as Watchdog.screen sums
        unit = np.abs(norm - 1.0) <= config.quaternion_tolerance
    good = finite & bounded & planar & unit
    if good.any():
        rows[np.ix_(good, _PLANAR)] = 0.0
        rows[good, Column.ORIENTATION] /= norm[good, None]
    return None if good.all() else int(np.argmin(good))


def _first_singular(model, rows, config):
    """Index of the first screened row with an inverse condition below the error threshold."""
    _, icond = model.singularity(rows[:, Column.POSITION], rows[:, Column.ORIENTATION])
    singular = ~(icond >= config.error_threshold)
    return int(np.argmax(singular)) if singular.any() else None


def _screen_reason(model, rows, k, config):
    """Say why point k is refused before its batch is solved: as the node says it of a setpoint."""
    row = rows[k].copy()
    watchdog = Watchdog(config)
    reason = watchdog.screen(row)
    if reason is None:
        try:
            sol = model.solve(PlatformState.from_array(row), parts=False)
        except ValueError as exc:       # beyond max_magnitude, or singular for the core
            reason = str(exc)
        else:
            watchdog.judge(sol.q, sol.qd, sol.tau, sol.det_jacobian, sol.inverse_condition)
            reason = watchdog.reason
    return f'point {k}: {reason}'


def _judge_solved(sol, config):
    """Judge each solved point as ``Watchdog.judge`` would; the first ERROR, the first WARN."""
    q, qd, tau, icond = sol.q, sol.qd, sol.tau, sol.inverse_condition
    limits = np.asarray(config.joint_limits, dtype=float)
    lower, upper = limits[:, 0], limits[:, 1]
    with np.errstate(invalid='ignore'):
        finite = (np.isfinite(q).all(1) & np.isfinite(qd).all(1) & np.isfinite(tau).all(1)
                  & np.isfinite(icond))
        error = ~finite | (icond < config.error_threshold) | \
            ~((lower <= q) & (q <= upper)).all(1) | (np.abs(tau) > config.effort_limit).any(1)
        margin = np.minimum(q - lower, upper - q).min(1)
        warn = (icond < config.warn_threshold) | (margin <= config.joint_margin)
    if error.any():
        return TrajectoryVerdict(error=_judged_reason(sol, int(np.argmax(error)), config))
    verdict = TrajectoryVerdict(solution=sol)
    if warn.any():
        verdict.warning = _judged_reason(sol, int(np.argmax(warn)), config)
    return verdict


def _judged_reason(sol, k, config):
    watchdog = Watchdog(config)
    watchdog.judge(sol.q[k], sol.qd[k], sol.tau[k], float(sol.det_jacobian[k]),
                   float(sol.inverse_condition[k]))
    return f'point {k}: {watchdog.reason}'


__all__ = ['judge_trajectory', 'TrajectoryVerdict']
