"""
Weighted linear least squares for parameters: targets = rows @ theta, in normal equations.

One estimator serves the offline identification (a whole log at once) and the
online payload estimate (sample by sample, old samples forgotten):

- ``NormalEquations`` accumulates the normal equations of rows y (k, b) and
  targets t (k,) per output (G_j = sum y_j^T y_j, c_j = sum y_j^T t_j);
  ``forget(factor)`` scales what was accumulated (exponential forgetting:
  recursive least squares in information form).
- ``NormalEquations.solve(nominal, magnitude, sigma)``: each output weighted
  by 1 / sigma_j^2 (chosen at the solve: the weights can follow the
  residual without the rows being kept), the columns scaled to
  unit norm (the scaled Gram matrix D^-1 G D^-1, D = sqrt(diag G)); a column
  is *excited* when its norm times the parameter's typical ``magnitude``
  reaches ``EXCITATION`` of the targets' norm; the columns estimated are
  the excited ones that are independent (``independent_columns``: pivoted
  Cholesky, a column within ``RANK_TOLERANCE`` of the span of those taken is
  not); the others stay at ``nominal`` (the prior). ``Fit`` holds the values,
  which were estimated, the numerical rank, the condition number and the
  standard deviations for a residual variance.
- ``weighted_estimate``: the offline use, each output's weight from its own
  residual (three passes).

Everything is numpy; the arrays are small (b <= 25).
"""

from dataclasses import dataclass
import math

import numpy as np

#: Distance (columns scaled to unit norm) below which a column lies in the span of the
#: columns already chosen: it is not estimated.
RANK_TOLERANCE = 1e-5
#: A column whose weighted size (parameter at its typical magnitude) is below this fraction
#: of the weighted targets' norm is not excited (round-off of a motion at rest).
EXCITATION = 1e-6
#: Passes of ``weighted_estimate`` after the first: each reweights by the last residual.
REWEIGHTING_PASSES = 3
#: Floor of an output's sigma, relative to the largest output's RMS target.
SIGMA_FLOOR = 1e-9


def independent_columns(gram, candidates, tolerance=RANK_TOLERANCE):
    """
    Choose independent columns greedily (Cholesky with pivoting of a scaled Gram matrix).

    Each step takes the candidate farthest from the span of those taken (its
    remaining diagonal: the squared distance, columns of unit norm) and stops
    when that distance is below ``tolerance``: the same choice as a QR
    factorisation with column pivoting. Returns the chosen columns (bool).
    """
    g = np.where(np.outer(candidates, candidates), gram, 0.0)
    b = g.shape[0]
    chosen = np.zeros(b, dtype=bool)
    lower = np.zeros((b, b))
    remaining = np.where(candidates, np.diag(g).copy(), 0.0)
    for step in range(b):
        k = int(np.argmax(np.where(chosen, -np.inf, remaining)))
        if chosen[k] or remaining[k] < tolerance ** 2:
            break
        chosen[k] = True
        pivot = math.sqrt(remaining[k])
        column = (g[:, k] - lower[:, :step] @ lower[k, :step]) / pivot
        column[chosen] = np.where(np.arange(b)[chosen] == k, pivot, column[chosen])
        lower[:, step] = np.where(chosen & (np.arange(b) != k), 0.0, column)
        remaining = np.where(chosen, 0.0, remaining - lower[:, step] ** 2)
    return chosen


@dataclass(frozen=True)
class Fit:
    """
    A solve of the normal equations.

    ``values`` (b,) (the prior where not ``known``), ``known`` (b,) bool the
    columns estimated, ``rank`` their number, ``scaled_gram`` (b, b) the Gram
    matrix of the excited columns scaled to unit norm (zero elsewhere),
    ``norms`` (b,) the columns' weighted norms (1 where not excited).
    """

    values: np.ndarray
    known: np.ndarray
    rank: int
    scaled_gram: np.ndarray
    norms: np.ndarray

    @property
    def condition(self):
        """Return the condition number of the estimated columns (scaled); inf: none, singular."""
        if not self.known.any():
            return math.inf
        eig = np.linalg.eigvalsh(self.scaled_gram[np.ix_(self.known, self.known)])
        return math.sqrt(eig[-1] / eig[0]) if eig[0] > 0 else math.inf

    def numerical_rank(self, rtol):
        """Return how many singular values of the estimated columns reach rtol x the largest."""
        if not self.known.any():
            return 0
        sv = np.sqrt(np.maximum(np.linalg.eigvalsh(
            self.scaled_gram[np.ix_(self.known, self.known)]), 0.0))
        return int((sv >= rtol * sv.max()).sum())

    def covariance(self, variance=1.0):
        """Return the values' covariance matrix for a residual ``variance``; nan: the prior."""
        out = np.full((self.values.shape[0],) * 2, np.nan)
        if self.known.any():
            k = np.ix_(self.known, self.known)
            out[k] = np.linalg.inv(self.scaled_gram[k]) * variance \
                / np.outer(self.norms[self.known], self.norms[self.known])
        return out

    def std(self, variance=1.0):
        """Return standard deviations (b,) for a residual ``variance``; nan if not estimated."""
        out = np.full(self.values.shape, np.nan)
        if self.known.any():
            g = self.scaled_gram[np.ix_(self.known, self.known)]
            out[self.known] = np.sqrt(np.diag(np.linalg.inv(g)) * variance) \
                / self.norms[self.known]
        return out


class NormalEquations:
    """
    Accumulated normal equations of b parameters, one block per output (module docstring).

    Per output j (k of them): ``gram`` (k, b, b) = sum y_j^T y_j, ``rhs``
    (k, b) = sum y_j^T t_j, ``targets_square`` (k,) = sum t_j^2, unweighted,
    so that the weights 1 / sigma_j^2 are chosen when solving; ``rows`` the
    weight of the rows accumulated (their count without forgetting).
    """

    def __init__(self, b, outputs):
        self.gram = np.zeros((outputs, b, b))
        self.rhs = np.zeros((outputs, b))
        self.targets_square = np.zeros(outputs)
        self.rows = 0.0

    @classmethod
    def of(cls, y, targets):
        """Return the normal equations of rows ``y`` (M, k, b) and ``targets`` (M, k)."""
        equations = cls(y.shape[-1], y.shape[-2])
        equations.add(y, targets)
        return equations

    def add(self, y, targets):
        """Add rows ``y`` (M, k, b) and ``targets`` (M, k)."""
        self.gram += np.einsum('mjb,mjc->jbc', y, y)
        self.rhs += np.einsum('mjb,mj->jb', y, targets)
        self.targets_square += np.einsum('mj,mj->j', targets, targets)
        self.rows += targets.shape[0]

    def forget(self, factor):
        """Scale what was accumulated by ``factor`` in [0, 1] (0 forgets everything)."""
        self.gram *= factor
        self.rhs *= factor
        self.targets_square *= factor
        self.rows *= factor

    def rms_of(self, delta):
        """Return per output the RMS of y_j @ ``delta`` (b,) over the rows accumulated (k,)."""
        square = np.einsum('b,jbc,c->j', delta, self.gram, delta)
        return np.sqrt(np.maximum(square, 0.0) / max(self.rows, 1e-300))

    def weighted(self, sigma):
        """Return (G, c, sum of squared targets), output j weighted by 1 / ``sigma`` j ^ 2."""
        w = 1.0 / np.asarray(sigma, dtype=float) ** 2
        return (np.einsum('j,jbc->bc', w, self.gram), w @ self.rhs,
                float(w @ self.targets_square))

    def solve(self, nominal, magnitude, sigma, tolerance=RANK_TOLERANCE, exclude=None):
        """
        Return the ``Fit``: the excited, independent columns solved, the rest at ``nominal``.

        ``nominal`` (b,) the prior values, ``magnitude`` (b,) > 0 each
        parameter's typical size (for the excitation test), ``sigma`` (k,) > 0
        each output's standard deviation [the targets' unit]; ``exclude``
        (b,) bool: columns kept at ``nominal`` whatever the rows say.
        """
        gram, rhs, targets_square = self.weighted(sigma)
        nominal = np.asarray(nominal, dtype=float)
        norms = np.sqrt(np.maximum(np.diag(gram), 0.0))
        target_norm = max(math.sqrt(max(targets_square, 0.0)), 1e-300)
        excited = norms * magnitude >= EXCITATION * target_norm
        if exclude is not None:
            excited &= ~exclude
        safe = np.where(excited, norms, 1.0)
        scaled = np.where(np.outer(excited, excited), gram / np.outer(safe, safe), 0.0)
        known = independent_columns(scaled, excited, tolerance)
        values = nominal.copy()
        if known.any():
            rest = rhs - gram[:, ~known] @ nominal[~known]
            g = scaled[np.ix_(known, known)]
            theta = np.linalg.solve(g, rest[known] / safe[known])
            values[known] = theta / safe[known]
        return Fit(values, known, int(known.sum()), scaled, safe)


@dataclass(frozen=True)
class Estimate:
    """
    ``weighted_estimate``'s result: the ``Fit`` and what the offline report needs.

    ``values``, ``std`` (nan where not estimated), ``identified`` (bool),
    ``rank``, ``condition``, ``sigma`` (k,) the residual's standard deviation
    per output (the final weights' inverse) [the targets' unit],
    ``variance`` the weighted residual's variance per degree of freedom (for
    ``fit.covariance``).
    """

    fit: Fit
    values: np.ndarray
    std: np.ndarray
    identified: np.ndarray
    rank: int
    condition: float
    sigma: np.ndarray
    variance: float


def residual(y, targets, values):
    """Return targets - y @ values: (M, k) of rows (M, k, b), targets (M, k)."""
    return targets - np.einsum('mib,b->mi', y, values)


def weighted_estimate(y, targets, nominal, magnitude, tolerance=RANK_TOLERANCE):
    """
    Solve ``targets`` (M, k) = ``y`` (M, k, b) @ theta, each output weighted by its residual.

    Output j's rows weigh 1 / sigma_j^2: first its targets' RMS, then its
    residual's standard deviation (``REWEIGHTING_PASSES`` passes; floored at
    ``SIGMA_FLOOR`` of the largest RMS). The standard deviations come from
    the final weighted residual (degrees of freedom: rows - rank).
    """
    rms = np.sqrt(np.mean(targets ** 2, axis=0))
    floor = SIGMA_FLOOR * max(float(rms.max()), 1e-300)
    sigma = np.maximum(rms, floor)
    equations = NormalEquations.of(y, targets)
    for _ in range(REWEIGHTING_PASSES):
        fit = equations.solve(nominal, magnitude, sigma, tolerance)
        sigma = np.maximum(np.sqrt(np.mean(residual(y, targets, fit.values) ** 2, axis=0)),
                           floor)
    fit = equations.solve(nominal, magnitude, sigma, tolerance)
    weighted = residual(y, targets, fit.values) / sigma
    dof = max(weighted.size - fit.rank, 1)
    variance = float(np.sum(weighted ** 2)) / dof
    return Estimate(fit, fit.values, fit.std(variance), fit.known, fit.rank, fit.condition,
                    sigma, variance)


def scaled_condition(y, sigma):
    """
    Return the condition number of rows ``y`` (M, k, b) over ``sigma`` (k,), columns scaled.

    Columns scaled to unit norm; the singular values from the eigenvalues of
    the scaled Gram matrix (fine far below 1e7). inf when a column is zero or
    the columns are dependent.
    """
    a = (y / np.maximum(sigma, 1e-300)[None, :, None]).reshape(-1, y.shape[-1])
    norms = np.linalg.norm(a, axis=0)
    if not np.all(norms > 0):
        return math.inf
    scaled = a / norms
    eig = np.linalg.eigvalsh(scaled.T @ scaled)        # singular values squared
    return float(math.sqrt(eig[-1] / eig[0])) if eig[0] > 0 else math.inf
