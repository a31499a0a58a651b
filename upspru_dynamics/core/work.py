"""
Energy of a motion: output work of each motor by the 2^n doubling rule (doc/model.md §6).

For each motor i the work over [t_start, t_end] [J]:
``required`` = integral of |P_i| dt (what the motor must deliver),
``net`` = integral of P_i dt and ``positive`` = integral of max(P_i, 0) dt,
with P_i = tau_i * motor_speed_i [W].

The rule: composite trapezoid rule on 2^n intervals, n = 1, 2, ..., doubled
until |W(n + 1) - W(n)| <= e for the motor (e: ``error``, the allowed error
[J]). The test uses the largest change of ``required`` and ``net`` (the
change of ``positive`` = (required + net) / 2 is never larger). Each motor
gets its own n: the first level that met the test, and its values are those
of that level; ``error`` is the change that met it. The sum over motors
(``total_*``) adds the motors' values; its n is the largest, its error the
sum of the errors.

Convergence: a result that did not converge is never returned silently.
With ``strict=True`` (default) ``WorkNotConverged`` is raised (it carries
the result in ``.result``); with ``strict=False`` a ``RuntimeWarning`` is
issued and the result is returned with ``converged`` False for the motors
concerned.

Input: a sampled motion (times [s], strictly increasing, and a batch of
states, or the power directly) or a callable ``t -> PlatformState`` (batch)
or ``t -> power``. A callable is evaluated on the new midpoints only at
each doubling (the earlier samples are reused), in vectorised batches.
Sampled data: level n uses the samples nearest to 2^n even parts of the
index range (exactly every (M / 2^n)-th sample when the M intervals are a
power of two), with the true sample times (a non-uniform axis is fine);
the finest level uses all M intervals (``intervals`` says how many a value
used); no finer level exists, so data too coarse for ``error`` do not
converge.
"""

from dataclasses import dataclass
import math
import warnings

import numpy as np

#: Default allowed error of the work integral [J] (doc/interface.md: ``example --error``).
DEFAULT_ERROR = 1e-6
#: Default finest level for a callable: 2^20 intervals.
DEFAULT_MAX_N = 20
#: Largest batch handed to solve_batch at once (bounds memory).
BATCH = 65536


class WorkNotConverged(RuntimeError):
    """The doubling rule reached its finest level before meeting the allowed error."""

    def __init__(self, message, result):
        super().__init__(message)
        self.result = result


def _total(field, reduce, kind, doc):
    """Make the read-only property ``kind(reduce(self.<field>))``: one value over the motors."""
    return property(lambda self: kind(reduce(getattr(self, field))), doc=doc)


@dataclass
class WorkResult:
    """
    Work per motor [J] (arrays of shape (k,), k = 4 for the robot) and the rule's state.

    ``n``: level reached (2^n intervals); ``intervals``: intervals used by the
    value; ``error``: |W(n) - W(n - 1)| that met (or failed) the test [J];
    ``converged``: per motor; ``tolerance``: the allowed error e [J];
    ``evaluations``: number of power samples evaluated (callable) or given.
    """

    required: np.ndarray
    net: np.ndarray
    positive: np.ndarray
    n: np.ndarray
    intervals: np.ndarray
    error: np.ndarray
    converged: np.ndarray
    tolerance: float
    evaluations: int

    @property
    def all_converged(self):
        """Whether every motor met the allowed error."""
        return bool(np.all(self.converged))

    total_required = _total('required', np.sum, float,
                            'Sum over motors of the required work [J].')
    total_net = _total('net', np.sum, float, 'Sum over motors of the net work [J].')
    total_positive = _total('positive', np.sum, float,
                            'Sum over motors of the positive work [J].')
    total_n = _total('n', np.max, int, 'Largest n over the motors.')
    total_error = _total('error', np.sum, float,
                         "Sum over motors of the errors [J] (a bound on the sum's change).")

    def rows(self):
        """
        Rows of the table: (label, required, net, positive, n, intervals, error, converged).

        One row per motor (label ``'0'`` ...) and a last row ``'sum'``.
        """
        out = [(str(i), float(self.required[i]), float(self.net[i]), float(self.positive[i]),
                int(self.n[i]), int(self.intervals[i]), float(self.error[i]),
                bool(self.converged[i])) for i in range(self.required.shape[0])]
        out.append(('sum', self.total_required, self.total_net, self.total_positive,
                    self.total_n, int(self.intervals.max()), self.total_error,
                    self.all_converged))
        return out


def _check_error(error):
    if not (isinstance(error, (int, float, np.floating)) and math.isfinite(error) and error > 0):
        raise ValueError(f'allowed error must be a positive finite number [J], got {error!r}')
    return float(error)


def _check_times(times):
    t = np.asarray(times, dtype=float)
    if t.ndim != 1:
        raise ValueError(f'times must be a 1-D array, got shape {t.shape}')
    if t.shape[0] < 3:
        raise ValueError(f'need at least 3 samples (2 intervals) for the work, got {t.shape[0]}')
    if not np.all(np.isfinite(t)):
        k = int(np.argmax(~np.isfinite(t)))
        raise ValueError(f'times must be finite: t[{k}] = {t[k]}')
    step = np.diff(t)
    if np.any(step <= 0):
        k = int(np.argmax(step <= 0)) + 1
        raise ValueError(f'time axis not increasing: t[{k}] = {float(t[k])!r} <= t[{k - 1}] = '
                         f'{float(t[k - 1])!r}')
    return t


def _sums(power, weights):
    """Sum |power| and power (m, k) with the trapezoid weights (m,)."""
    return np.abs(power).T @ weights, power.T @ weights


class _Levels:
    """Accumulates (required, net) per level and applies the stopping test per motor."""

    def __init__(self, k, error):
        self.error = error
        self.values = []        # [(required, net, intervals)]
        self.n = np.zeros(k, dtype=int)
        self.done = np.zeros(k, dtype=bool)
        self.chosen = None
        self.change = np.full(k, np.inf)

    def add(self, level, required, net, intervals):
        self.values.append((level, required, net, intervals))
        if self.chosen is None:
            self.chosen = [required.copy(), net.copy(), np.full(required.shape, intervals)]
            self.n[:] = level
        if len(self.values) < 2:
            return False
        _, r0, n0, _ = self.values[-2]
        change = np.maximum(np.abs(required - r0), np.abs(net - n0))
        fresh = ~self.done
        self.change[fresh] = change[fresh]
        newly = fresh & (change <= self.error)
        self.n[fresh] = level
        for arr, val in zip(self.chosen, (required, net, np.full(required.shape, intervals))):
            arr[fresh] = val[fresh]
        self.done |= newly
        return bool(np.all(self.done))

    def result(self, evaluations, strict, what):
        required, net, intervals = self.chosen
        res = WorkResult(required=required, net=net, positive=0.5 * (required + net),
                         n=self.n.copy(), intervals=intervals.astype(int),
                         error=self.change.copy(), converged=self.done.copy(),
                         tolerance=self.error, evaluations=int(evaluations))
        if not res.all_converged:
            bad = np.flatnonzero(~res.converged)
            msg = (f'work integral not converged for motor(s) {bad.tolist()}: change '
                   f'{np.max(res.error[bad]):.3g} J > allowed {self.error:g} J at '
                   f'{int(res.intervals.max())} intervals ({what})')
            if strict:
                raise WorkNotConverged(msg, res)
            warnings.warn(msg, RuntimeWarning, stacklevel=3)
        return res


def sampled_power_work(times, power, error=DEFAULT_ERROR, strict=True):
    """
    Work of sampled power: ``times`` (M + 1,) [s] strictly increasing, ``power`` (M + 1, k) [W].

    See the module docstring for the rule and the result.
    """
    error = _check_error(error)
    t = _check_times(times)
    p = np.asarray(power, dtype=float)
    if p.ndim == 1:
        p = p[:, None]
    if p.ndim != 2 or p.shape[0] != t.shape[0]:
        raise ValueError(f'power must have shape ({t.shape[0]}, k), got {p.shape}')
    if not np.all(np.isfinite(p)):
        raise ValueError('power must be finite')
    m = t.shape[0] - 1
    levels = _Levels(p.shape[1], error)
    level = 1
    while True:
        parts = min(2 ** level, m)
        idx = np.unique(np.rint(np.linspace(0.0, m, parts + 1)).astype(int))
        ts = t[idx]
        h = np.diff(ts)
        weights = np.zeros(idx.shape[0])
        weights[:-1] += 0.5 * h
        weights[1:] += 0.5 * h
        required, net = _sums(p[idx], weights)
        if levels.add(level, required, net, parts) or parts == m:
            break
        level += 1
    return levels.result(t.shape[0], strict, f'{m + 1} samples given')


def callable_power_work(power_of, t_start, t_end, error=DEFAULT_ERROR, max_n=DEFAULT_MAX_N,
                        strict=True, progress=None):
    """
    Work of ``power_of(times) -> (m, k)`` [W] over [t_start, t_end] [s].

    Level 1 evaluates 3 points; each doubling evaluates only the new
    midpoints. ``max_n``: finest level (2^max_n intervals). ``progress``:
    optional callable(level, max_n) told after each level.
    """
    error = _check_error(error)
    t0, t1 = float(t_start), float(t_end)
    if not (math.isfinite(t0) and math.isfinite(t1)) or not t1 > t0:
        raise ValueError(f'time span not increasing: t_start = {t0!r}, t_end = {t1!r}')
    if int(max_n) < 2:
        raise ValueError(f'max_n must be at least 2, got {max_n}')
    span = t1 - t0

    def evaluate(times):
        out = [np.asarray(power_of(times[i:i + BATCH]), dtype=float)
               for i in range(0, times.shape[0], BATCH)]
        p = np.concatenate(out, axis=0)
        if p.ndim == 1:
            p = p[:, None]
        if p.shape[0] != times.shape[0] or not np.all(np.isfinite(p)):
            raise ValueError('power_of must return finite power of shape (len(times), k)')
        return p

    ends = evaluate(np.array([t0, t1]))
    s_abs = 0.5 * np.abs(ends).sum(0)   # trapezoid sums without the factor h
    s_net = 0.5 * ends.sum(0)
    levels = None
    evaluations = 2
    for level in range(1, int(max_n) + 1):
        count = 2 ** (level - 1)                      # new midpoints at this level
        mids = t0 + span * (2.0 * np.arange(count) + 1.0) / (2 * count)
        p = evaluate(mids)
        evaluations += count
        s_abs = s_abs + np.abs(p).sum(0)
        s_net = s_net + p.sum(0)
        if levels is None:
            levels = _Levels(p.shape[1], error)
        h = span / 2 ** level
        done = levels.add(level, h * s_abs, h * s_net, 2 ** level)
        if progress is not None:
            progress(level, int(max_n))
        if done:
            break
    return levels.result(evaluations, strict, f'max_n = {int(max_n)}')


def _power_of_states(model, states):
    return model.solve_batch(states, parts=False).power


def motion_work(model, motion, times=None, error=DEFAULT_ERROR, t_start=None, t_end=None,
                max_n=DEFAULT_MAX_N, strict=True, progress=None):
    """
    Work [J] of the four motors of ``model`` over a motion; see the module docstring.

    ``motion``: a batch ``PlatformState`` sampled at ``times`` [s] (strictly
    increasing), or a callable ``t -> PlatformState`` (batch) evaluated over
    [t_start, t_end] (defaults 0 and ``motion.duration`` when it has one,
    e.g. ``trajectory.PointToPoint``). Returns a ``WorkResult``; raises
    ``ValueError`` on bad input (e.g. a non-increasing time axis, or a state
    the core refuses) and ``WorkNotConverged`` when unconverged and strict.
    """
    if callable(motion):
        if times is not None:
            raise ValueError('give times only with a sampled motion, not with a callable')
        t0 = 0.0 if t_start is None else t_start
        t1 = getattr(motion, 'duration', None) if t_end is None else t_end
        if t1 is None:
            raise ValueError('t_end is required for a callable without a duration')
        return callable_power_work(lambda t: _power_of_states(model, motion(t)), t0, t1,
                                   error=error, max_n=max_n, strict=strict, progress=progress)
    if times is None:
        raise ValueError('a sampled motion needs its times')
    t = _check_times(times)
    if motion.data.ndim != 2 or motion.data.shape[0] != t.shape[0]:
        raise ValueError(f'states must be a batch of {t.shape[0]} (one per time), got '
                         f'{motion.data.shape[:-1]}')
    return sampled_power_work(t, _power_of_states(model, motion), error=error, strict=strict)


__all__ = ['DEFAULT_ERROR', 'WorkNotConverged', 'WorkResult', 'callable_power_work',
           'motion_work', 'sampled_power_work']
