"""Work of a motion (core.work): the 2^n doubling rule against analytic integrals."""

import math

import numpy as np
import pytest
from upspru_dynamics import RobotModel
from upspru_dynamics.core.trajectory import reference_example
from upspru_dynamics.core.work import (callable_power_work, motion_work, sampled_power_work,
                                       WorkNotConverged)

TWO_PI = 2.0 * math.pi


def synthetic(t):
    """Three powers [W] with known integrals over [0, 2 pi]: sin, t^2, cos 3t + 1/2."""
    t = np.asarray(t, dtype=float)
    return np.stack([np.sin(t), t ** 2, np.cos(3.0 * t) + 0.5], axis=-1)


# (required = int |P|, net = int P, positive = int max(P, 0)) over [0, 2 pi]
EXACT = np.array([
    [4.0, 0.0, 2.0],
    [TWO_PI ** 3 / 3.0, TWO_PI ** 3 / 3.0, TWO_PI ** 3 / 3.0],
    [2.0 * math.sqrt(3.0) + math.pi / 3.0, math.pi, math.sqrt(3.0) + 2.0 * math.pi / 3.0],
])


def trapezoid_levels(f, t0, t1, top):
    """Independent composite trapezoid of |f| and f on 2^n intervals, n = 1..top."""
    out = []
    for n in range(1, top + 1):
        t = np.linspace(t0, t1, 2 ** n + 1)
        p = f(t)
        out.append((np.trapezoid(np.abs(p), t, axis=0), np.trapezoid(p, t, axis=0)))
    return out


@pytest.mark.parametrize('error', [1e-4, 1e-7])
def test_callable_agrees_with_analytic_integrals(error):
    res = callable_power_work(synthetic, 0.0, TWO_PI, error=error)
    assert res.all_converged
    for k in range(3):
        # the change between the last two levels bounds the trapezoid's remaining error
        tol = 2.0 * res.error[k] + 1e-12
        assert abs(res.required[k] - EXACT[k, 0]) <= tol
        assert abs(res.net[k] - EXACT[k, 1]) <= tol
        assert abs(res.positive[k] - EXACT[k, 2]) <= tol
        assert res.error[k] <= error
        assert res.intervals[k] == 2 ** res.n[k]


def test_n_is_the_first_level_meeting_the_rule():
    error = 1e-6
    res = callable_power_work(synthetic, 0.0, TWO_PI, error=error)
    levels = trapezoid_levels(synthetic, 0.0, TWO_PI, int(res.n.max()))
    for k in range(3):
        change = [max(abs(levels[j][0][k] - levels[j - 1][0][k]),
                      abs(levels[j][1][k] - levels[j - 1][1][k])) for j in range(1, len(levels))]
        first = 2 + next(j for j, c in enumerate(change) if c <= error)   # level number
        assert res.n[k] == first
        assert res.required[k] == pytest.approx(levels[first - 1][0][k], rel=1e-12, abs=1e-13)
        assert res.net[k] == pytest.approx(levels[first - 1][1][k], rel=1e-12, abs=1e-13)
        assert res.error[k] == pytest.approx(change[first - 2], rel=1e-6, abs=1e-15)
    assert res.total_n == res.n.max()
    assert res.total_required == pytest.approx(res.required.sum())


def test_callable_reuses_samples():
    seen = []

    def power(t):
        seen.append(np.array(t))
        return synthetic(t)

    res = callable_power_work(power, 0.0, TWO_PI, error=1e-6)
    times = np.concatenate(seen)
    top = int(res.n.max())
    assert times.shape[0] == 2 ** top + 1 == res.evaluations
    assert np.unique(times).shape[0] == times.shape[0]     # each time evaluated once
    assert np.allclose(np.sort(times), np.linspace(0.0, TWO_PI, 2 ** top + 1), atol=1e-12)


def test_sampled_agrees_with_analytic_and_reports_n():
    t = np.linspace(0.0, TWO_PI, 2 ** 12 + 1)
    res = sampled_power_work(t, synthetic(t), error=1e-5)
    assert res.all_converged
    assert np.all(res.n <= 12) and np.all(res.n >= 2)
    assert np.all(res.intervals == 2 ** res.n)
    for k in range(3):
        assert abs(res.required[k] - EXACT[k, 0]) <= 2.0 * res.error[k] + 1e-12
        assert abs(res.net[k] - EXACT[k, 1]) <= 2.0 * res.error[k] + 1e-12


def test_sampled_non_uniform_axis():
    u = np.linspace(0.0, 1.0, 3001)
    t = TWO_PI * (u + 0.05 * np.sin(TWO_PI * u))      # strictly increasing, non-uniform
    res = sampled_power_work(t, synthetic(t)[:, 0], error=1e-4)
    assert res.all_converged
    assert abs(res.required[0] - 4.0) <= 2.0 * res.error[0] + 1e-9


@pytest.mark.parametrize('times', [[0.0, 1.0, 1.0, 2.0], [0.0, 2.0, 1.0, 3.0],
                                   [0.0, 1.0, np.nan, 3.0]])
def test_non_increasing_time_refused(times):
    with pytest.raises(ValueError, match='not increasing|finite'):
        sampled_power_work(times, np.ones(len(times)))


def test_non_increasing_span_and_bad_error_refused():
    with pytest.raises(ValueError, match='not increasing'):
        callable_power_work(synthetic, 1.0, 1.0)
    with pytest.raises(ValueError, match='not increasing'):
        callable_power_work(synthetic, 2.0, 1.0)
    with pytest.raises(ValueError, match='allowed error'):
        callable_power_work(synthetic, 0.0, 1.0, error=0.0)


def test_unconverged_raises_or_warns():
    with pytest.raises(WorkNotConverged) as info:
        callable_power_work(synthetic, 0.0, TWO_PI, error=1e-12, max_n=6)
    assert not info.value.result.all_converged
    assert np.all(info.value.result.n == 6)
    with pytest.warns(RuntimeWarning, match='not converged'):
        res = callable_power_work(synthetic, 0.0, TWO_PI, error=1e-12, max_n=6, strict=False)
    assert not res.all_converged and np.all(res.error > 1e-12)
    t = np.linspace(0.0, TWO_PI, 9)   # too coarse for the error: all 8 intervals used
    with pytest.raises(WorkNotConverged):
        sampled_power_work(t, synthetic(t), error=1e-9)


@pytest.fixture(scope='module')
def model():
    return RobotModel.default()


def test_robot_motion_sampled_and_callable_agree(model):
    motion = reference_example()
    by_callable = motion_work(model, motion, error=1e-7)
    t = np.linspace(0.0, motion.duration, 2 ** 10 + 1)
    by_samples = motion_work(model, motion(t), t, error=1e-7)
    assert by_callable.all_converged and by_samples.all_converged
    np.testing.assert_allclose(by_samples.required, by_callable.required, rtol=0, atol=2e-7)
    assert np.all(by_callable.required > 0)
    with pytest.raises(ValueError, match='not increasing'):
        motion_work(model, motion(t), t[::-1])
    with pytest.raises(ValueError, match='batch of'):
        motion_work(model, motion(t[:-1]), t)
