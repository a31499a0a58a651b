"""
The core's estimation maths, each against an independent computation.

``least_squares`` against numpy's ``lstsq`` on explicit weighted rows, the
forgetting against explicitly weighted rows; ``consistency`` against the
pseudo-inertia's eigenvalues and the parallel-axis theorem written out here;
``signals`` against polynomials and sines; ``friction`` against its law.
"""

import math

import numpy as np
import pytest
from upspru_dynamics.core import consistency, friction, least_squares, signals


@pytest.fixture
def rng():
    """Return a seeded generator."""
    return np.random.default_rng(7)


def problem(rng, m=400, k=4, b=6):
    """Return (y (m, k, b), theta (b,), sigma (k,)) of a well-conditioned random problem."""
    y = rng.normal(size=(m, k, b)) * rng.uniform(0.1, 10.0, b)
    return y, rng.normal(size=b) * rng.uniform(0.5, 2.0, b), rng.uniform(0.5, 2.0, k)


def test_the_solve_is_weighted_least_squares(rng):
    """Check the values against lstsq of the rows each divided by its output's sigma."""
    y, theta, sigma = problem(rng)
    targets = y @ theta + rng.normal(size=y.shape[:2]) * sigma * 1e-3
    fit = least_squares.NormalEquations.of(y, targets).solve(np.zeros(6), np.ones(6), sigma)
    a = (y / sigma[:, None]).reshape(-1, 6)
    want = np.linalg.lstsq(a, (targets / sigma).reshape(-1), rcond=None)[0]
    np.testing.assert_allclose(fit.values, want, rtol=1e-10)
    assert fit.known.all() and fit.rank == 6
    # the condition number is that of the column-scaled rows
    scaled = a / np.linalg.norm(a, axis=0)
    sv = np.linalg.svd(scaled, compute_uv=False)
    assert fit.condition == pytest.approx(sv[0] / sv[-1], rel=1e-9)
    assert least_squares.scaled_condition(y, sigma) == pytest.approx(sv[0] / sv[-1], rel=1e-9)
    # the std: sqrt(diag((A^T A)^-1) s^2)
    s2 = 2.5
    np.testing.assert_allclose(fit.std(s2), np.sqrt(np.diag(np.linalg.inv(a.T @ a)) * s2),
                               rtol=1e-9)


def test_rows_added_in_parts_and_forgotten_equal_weighted_rows(rng):
    """Check add + forget is least squares with each part's rows weighted by its factor."""
    y, theta, sigma = problem(rng, m=300)
    targets = y @ theta + rng.normal(size=y.shape[:2])
    equations = least_squares.NormalEquations(6, 4)
    weights = np.empty(300)
    for start in range(0, 300, 50):
        equations.forget(0.8)
        weights[:start] *= 0.8
        equations.add(y[start:start + 50], targets[start:start + 50])
        weights[start:start + 50] = 1.0
    fit = equations.solve(np.zeros(6), np.ones(6), sigma)
    root = np.sqrt(weights)[:, None]
    a = ((y / sigma[:, None]) * root[..., None]).reshape(-1, 6)
    want = np.linalg.lstsq(a, (targets / sigma * root).reshape(-1), rcond=None)[0]
    np.testing.assert_allclose(fit.values, want, rtol=1e-9)
    assert equations.rows == pytest.approx(weights.sum())


def test_dependent_and_unexcited_columns_keep_the_prior(rng):
    """Check a column that copies another, and a zero column, stay at their prior."""
    y, theta, sigma = problem(rng)
    y[..., 4] = 2.0 * y[..., 1]              # dependent: only theta1 + 2 theta4 acts
    y[..., 5] = 0.0                          # not excited
    prior = np.array([0.0, 0.0, 0.0, 0.0, 0.3, -0.7])
    targets = y @ theta
    fit = least_squares.NormalEquations.of(y, targets).solve(prior, np.ones(6), sigma)
    assert fit.rank == 4 and not fit.known[5] and fit.known[:4].all() and not fit.known[4]
    assert fit.values[4] == 0.3 and fit.values[5] == -0.7
    # what is estimated absorbs the dependent column at its prior
    assert fit.values[1] == pytest.approx(theta[1] + 2.0 * (theta[4] - 0.3), rel=1e-9)
    assert np.isnan(fit.std()[4:]).all() and np.isfinite(fit.std()[:4]).all()


def test_the_weighted_estimate_finds_each_outputs_noise(rng):
    """Check the per-output sigma converges to the noise each output was given."""
    y, theta, _ = problem(rng, m=4000)
    noise = np.array([1e-3, 1e-2, 1e-1, 1.0])
    targets = y @ theta + rng.normal(size=y.shape[:2]) * noise
    est = least_squares.weighted_estimate(y, targets, np.zeros(6), np.ones(6))
    np.testing.assert_allclose(est.sigma, noise, rtol=0.05)
    assert np.all(np.abs(est.values - theta) < 4.0 * est.std)


def random_body(rng):
    """Return (mass, com, inertia about the COM) of a random consistent rigid body."""
    q, _ = np.linalg.qr(rng.normal(size=(3, 3)))
    moments = rng.uniform(0.2, 1.0, 3)
    moments[2] = min(moments[2], 0.95 * (moments[0] + moments[1]))
    return rng.uniform(0.5, 3.0), rng.normal(size=3) * 0.1, q @ np.diag(moments) @ q.T


def test_standard_and_about_com_are_the_parallel_axes(rng):
    """Check (m, c, I_c) -> pi -> (m, c, I_c) and I_O = I_c + m (|c|^2 E - c c^T)."""
    m, c, inertia = random_body(rng)
    pi = consistency.standard(m, c, inertia)
    about_origin = inertia + m * (c @ c * np.eye(3) - np.outer(c, c))
    np.testing.assert_allclose(pi, [m, *(m * c), about_origin[0, 0], about_origin[0, 1],
                                    about_origin[0, 2], about_origin[1, 1],
                                    about_origin[1, 2], about_origin[2, 2]], rtol=1e-14)
    m2, c2, i2 = consistency.about_com(pi)
    assert m2 == m
    np.testing.assert_allclose(c2, c, rtol=1e-13)
    np.testing.assert_allclose(i2, inertia, rtol=1e-12, atol=1e-15)


def pseudo_inertia(pi):
    """Return the pseudo-inertia of ten standard parameters: sum of m [r; 1][r; 1]^T, by parts."""
    m, c, inertia = consistency.about_com(pi)
    about_com = np.zeros((4, 4))
    about_com[:3, :3] = 0.5 * np.trace(inertia) * np.eye(3) - inertia   # the second moment
    point = np.append(c, 1.0)
    return about_com + m * np.outer(point, point)


def test_every_z_gives_a_consistent_body(rng):
    """Check pi(z) has a positive semi-definite pseudo-inertia and positive margins."""
    body = consistency.RigidBody(0.0, 1.0, positive=False)
    for _ in range(200):
        pi = body.pi(rng.normal(size=10))
        assert np.linalg.eigvalsh(pseudo_inertia(pi)).min() >= -1e-12
        assert min(body.margins(pi, floors=False)) >= -1e-12


def test_the_margins_tell_consistent_from_inconsistent(rng):
    """Check a negative mass and a broken triangle inequality make a margin negative."""
    body = consistency.RigidBody(0.0, 1.0)
    m, c, inertia = random_body(rng)
    assert min(body.margins(consistency.standard(m, c, inertia))) > 0
    assert min(body.margins(consistency.standard(-m, c, inertia))) < 0
    broken = np.diag([0.1, 0.1, 0.3])                     # 0.3 > 0.1 + 0.1
    assert min(body.margins(consistency.standard(m, c, broken))) < 0
    assert np.linalg.eigvalsh(pseudo_inertia(consistency.standard(m, c, broken))).min() < 0
    # z of a consistent body gives it back
    pi = consistency.standard(m, c, inertia)
    np.testing.assert_allclose(body.pi(body.z(pi)), pi, rtol=1e-9, atol=1e-12)


def test_the_nearest_consistent_body_of_an_inconsistent_estimate(rng):
    """Check the projection ends consistent and near a target that is nearly consistent."""
    form = consistency.Form([consistency.RigidBody(0.0, 1.0), consistency.NonNegative(2)])
    m, c, inertia = random_body(rng)
    good = np.concatenate([consistency.standard(m, c, inertia), [0.2, 0.0]])
    target = good.copy()
    target[-1] = -1e-3                       # a coefficient estimated slightly negative
    assert form.margins(target).min() < 0
    pi, _ = consistency.nearest_consistent(form, np.eye(12), target, np.full(12, 1e-3), good,
                                           np.ones(12))
    assert form.margins(pi, floors=False).min() >= -1e-12
    np.testing.assert_allclose(pi[:11], good[:11], rtol=1e-4, atol=1e-6)
    assert abs(pi[-1]) < 1e-3


def test_a_bounded_projection_onto_the_boundary_goes_on_from_its_last_z():
    """
    Check a payload estimated about nothing (a mass of -1e-5 kg, a first moment of -5e-4 kg m).

    The nearest rigid body has a mass of about zero: on the boundary, where
    the projection creeps. Every bounded result is consistent; repeated from
    the last z (as the online estimate does), it approaches the unbounded
    optimum, which one bounded call from the start does not reach.
    """
    form = consistency.Form([consistency.RigidBody(0.0, 0.0, positive=False)])
    rows = np.eye(10)[:4]
    target = np.array([-1.4e-5, 1.6e-5, 1.3e-5, -5.5e-4])
    std = np.array([2e-4, 4.2e-5, 4.2e-5, 3e-4])
    start = np.concatenate([target, np.zeros(6)])
    scale = np.array([2.6] + [0.455] * 3 + [0.08] * 6)

    def cost(pi):
        return np.sum(((rows @ pi - target) / std) ** 2) + np.sum(((pi - start) / scale) ** 2)

    best, _ = consistency.nearest_consistent(form, rows, target, std, start, scale,
                                             max_nfev=5000)
    cold, _ = consistency.nearest_consistent(form, rows, target, std, start, scale, max_nfev=20)
    z = None
    for _ in range(10):
        pi, z = consistency.nearest_consistent(form, rows, target, std, start, scale, z,
                                               max_nfev=20)
        assert np.linalg.eigvalsh(pseudo_inertia(pi)).min() >= -1e-15
    assert cost(cold) > cost(best) + 1.0              # one bounded call: far from it
    assert cost(pi) <= cost(best) + 0.1               # going on: near it (chi^2 units)
    assert cost(pi) <= cost(cold)


def test_the_forms_jacobian_is_its_derivative(rng):
    """Check d pi / d z of every block against central differences."""
    form = consistency.Form([consistency.RigidBody(0.0, 1.0),
                             consistency.AxialBody(0.1, np.array([1e-3, 1e-3, 1e-5])),
                             consistency.NonNegative(3)])
    z = rng.normal(size=form.size)
    step = 1e-6
    numeric = np.column_stack([(form.pi(z + step * e) - form.pi(z - step * e)) / (2 * step)
                               for e in np.eye(form.size)])
    np.testing.assert_allclose(form.jacobian(z), numeric, rtol=1e-6, atol=1e-8)


def test_central_differences_are_exact_on_polynomials():
    """Check d/dt and d2/dt2 of a quartic inside, a quadratic at the edges."""
    t = np.linspace(0.0, 1.0, 101)
    dt = t[1] - t[0]
    x = np.column_stack([t ** 4 - 2 * t ** 3, t ** 2])
    d1, d2 = signals.central_differences(x, dt)
    np.testing.assert_allclose(d1[2:-2, 0], (4 * t ** 3 - 6 * t ** 2)[2:-2], atol=1e-10)
    np.testing.assert_allclose(d2[2:-2, 0], (12 * t ** 2 - 12 * t)[2:-2], atol=1e-7)
    np.testing.assert_allclose(d1[:, 1], 2 * t, atol=1e-10)


def test_the_lowpass_passes_slow_and_stops_fast_without_phase():
    """Check a 2 Hz sine passes unshifted and a 100 Hz one is gone, for any trailing shape."""
    rate = 1000.0
    t = np.arange(4000) / rate
    slow, fast = np.sin(2 * math.pi * 2 * t), np.sin(2 * math.pi * 100 * t)
    x = np.stack([slow + fast, 2 * slow], axis=-1)[:, None, :].repeat(3, axis=1)
    out = signals.lowpass(x, rate, 15.0, 4)
    assert out.shape == x.shape
    inner = slice(500, -500)
    np.testing.assert_allclose(out[inner, 1, 0], slow[inner], atol=1e-4)
    np.testing.assert_allclose(out[inner, 2, 1], 2 * slow[inner], atol=1e-4)
    with pytest.raises(ValueError, match='below half the sampling rate'):
        signals.lowpass(x, rate, 600.0, 4)


def test_a_held_signal_is_taken_at_its_interval_middle():
    """Check the mean of samples k-1 and k of a held ramp is the ramp at t_k."""
    t = np.arange(10) * 0.1
    held = (t + 0.05)[:, None]               # each sample the ramp at its interval's middle
    np.testing.assert_allclose(signals.held_to_sampled(held)[1:, 0], t[1:], atol=1e-15)


def test_the_friction_block_times_its_values_is_its_law(rng):
    """Check regressor @ values == torques, per actuator, on random speeds."""
    law = friction.Friction.from_values(rng.uniform(0.0, 0.01, 8), smoothing=0.7)
    gear = 314.0
    qd = rng.normal(size=(50, 4)) * 0.01
    block = friction.regressor(gear * qd, law.smoothing)
    tau = np.column_stack(friction.torques(law.constants(), gear, tuple(qd.T)))
    np.testing.assert_allclose(block @ law.values(), tau, rtol=1e-14, atol=1e-18)
    by_hand = law.coulomb * np.tanh(gear * qd / 0.7) + law.viscous * gear * qd
    np.testing.assert_allclose(tau, by_hand, rtol=1e-13)
    assert friction.Friction() == friction.Friction() and not friction.Friction().present
