"""
Input checks of solve / solve_batch / inertia_matrix (doc/interface.md, Core API (Python)).

Infeasible or invalid states must raise ValueError with a message that names
what is wrong: x or y off zero, a non-unit quaternion, a non-finite or huge
value (with its field), a singular pose ('singular'), wrong shapes, batch
fields of different lengths. A pose beyond the joint limits is solved and
flagged (checked against the test's own IK and the configured limits).
"""

import math

import numpy as np
import pytest
from upspru_dynamics import PlatformState
from upspru_dynamics.core.state import FIELDS

GOOD = {'position': (0.0, 0.0, 0.45),
        'orientation': (0.0, 0.0, math.sin(0.1), math.cos(0.1)),   # yaw 0.2 rad
        'linear_velocity': (0.0, 0.0, 0.05), 'angular_velocity': (0.1, -0.2, 0.3),
        'linear_acceleration': (0.0, 0.0, 0.5), 'angular_acceleration': (1.0, 0.5, -0.5),
        'linear_jerk': (0.0, 0.0, 2.0), 'angular_jerk': (3.0, -1.0, 2.0),
        'external_force': (1.0, -2.0, -5.0), 'external_moment': (0.1, 0.2, -0.1)}
WIDTH = {'position': 3, 'orientation': 4, 'linear_velocity': 3, 'angular_velocity': 3,
         'linear_acceleration': 3, 'angular_acceleration': 3, 'linear_jerk': 3,
         'angular_jerk': 3, 'external_force': 3, 'external_moment': 3}


def good_fields(**changes):
    """Return the fields of a valid state with some replaced."""
    fields = {name: np.array(value, dtype=float) for name, value in GOOD.items()}
    fields.update(changes)
    return fields


def solve_fields(model, **changes):
    """Build a state from the good fields with changes and solve it."""
    return model.solve(PlatformState(**good_fields(**changes)))


def test_fields_are_the_interface_names():
    """Check the PlatformState fields are doc/interface.md's names, with their widths."""
    assert {name: width for name, (_, width) in FIELDS.items()} == WIDTH


def test_good_state_solves(model):
    """Check the valid state solves to finite numbers and is not modified."""
    state = PlatformState(**good_fields())
    before = state.data.copy()
    sol = model.solve(state)
    assert np.all(np.isfinite(sol.tau)) and sol.within_limits
    np.testing.assert_array_equal(state.data, before)


@pytest.mark.parametrize('field', ['position', 'linear_velocity', 'linear_acceleration',
                                   'linear_jerk'])
@pytest.mark.parametrize('axis', [0, 1])
@pytest.mark.parametrize('value', [1e-3, -0.02])
def test_planar_components_off_zero(model, field, axis, value):
    """Check x or y of position and its rates off zero raise, naming the field."""
    vec = np.array(GOOD[field], dtype=float)
    vec[axis] = value
    with pytest.raises(ValueError) as err:
        solve_fields(model, **{field: vec})
    assert field in str(err.value), str(err.value)


@pytest.mark.parametrize('scale', [2.0, 0.5, 0.0])
def test_non_unit_quaternion(model, scale):
    """Check a quaternion of norm 2, 0.5 or 0 raises, saying quaternion or orientation."""
    quat = scale * np.array(GOOD['orientation'])
    with pytest.raises(ValueError) as err:
        solve_fields(model, orientation=quat)
    message = str(err.value).lower()
    assert 'quaternion' in message or 'orientation' in message, message


def test_quaternion_sign_and_rounding(model):
    """Check -q gives the same result as q, and a norm off by 1e-12 is accepted."""
    quat = np.array(GOOD['orientation'])
    ref = solve_fields(model)
    for other in (-quat, quat * (1 + 1e-12)):
        sol = solve_fields(model, orientation=other)
        np.testing.assert_allclose(sol.tau, ref.tau, rtol=1e-10, atol=1e-14)
        np.testing.assert_allclose(sol.q, ref.q, rtol=1e-12)


@pytest.mark.parametrize('field', sorted(GOOD))
@pytest.mark.parametrize('value', [math.nan, math.inf, -math.inf, 1e308])
@pytest.mark.parametrize('where', ['first', 'last'])
def test_non_finite_or_huge_values(model, field, value, where):
    """Check NaN, +-inf and 1e308 in any field raise ValueError naming the field."""
    vec = np.array(GOOD[field], dtype=float)
    vec[0 if where == 'first' else -1] = value
    with pytest.raises(ValueError) as err:
        solve_fields(model, **{field: vec})
    assert field in str(err.value), str(err.value)


@pytest.mark.parametrize('field', ['angular_velocity', 'external_force', 'orientation'])
def test_non_finite_in_a_batch_row(model, field):
    """Check a NaN in one row of a batch raises ValueError naming the field."""
    n = 6
    fields = {name: np.tile(value, (n, 1)) for name, value in good_fields().items()}
    fields[field][4, -1] = math.nan
    with pytest.raises(ValueError) as err:
        model.solve_batch(PlatformState(**fields))
    assert field in str(err.value), str(err.value)


def test_singular_pose(model):
    """Check the home pose (identity orientation) is refused as singular."""
    for call in (lambda st: model.solve(st), lambda st: model.solve(st, parts=False),
                 lambda st: model.inertia_matrix(st)):
        with pytest.raises(ValueError) as err:
            call(PlatformState(**good_fields(orientation=np.array([0.0, 0.0, 0.0, 1.0]))))
        assert 'singular' in str(err.value).lower(), str(err.value)
    rows = {name: np.tile(value, (3, 1)) for name, value in good_fields().items()}
    rows['orientation'][1] = (0.0, 0.0, 0.0, 1.0)
    with pytest.raises(ValueError) as err:
        model.solve_batch(PlatformState(**rows))
    assert 'singular' in str(err.value).lower(), str(err.value)


def test_singularity_works_at_the_singular_pose(model):
    """Check model.singularity at the home pose returns (0, ~0) without raising."""
    det, icond = model.singularity((0, 0, 0.45), (0, 0, 0, 1))
    assert abs(det) < 1e-12 and icond < 1e-9


@pytest.mark.parametrize('field, value', [
    ('position', (0.0, 0.45)),
    ('position', (0.0, 0.0, 0.45, 1.0)),
    ('orientation', (0.0, 0.0, 1.0)),
    ('angular_velocity', (0.0, 0.0, 0.0, 0.0)),
    ('external_force', np.zeros((2, 2, 3))),
    ('orientation', np.zeros((2, 5))),
    ('linear_jerk', ()),
])
def test_wrong_shapes(model, field, value):
    """Check a field of the wrong shape raises ValueError (at construction or solve)."""
    with pytest.raises(ValueError) as err:
        model.solve(PlatformState(**good_fields(**{field: np.asarray(value, dtype=float)})))
    assert field in str(err.value), str(err.value)


def test_not_numeric(model):
    """Check text where a vector is expected raises ValueError naming the field."""
    with pytest.raises(ValueError) as err:
        model.solve(PlatformState(**good_fields(angular_velocity=('a', 'b', 'c'))))
    assert 'angular_velocity' in str(err.value)


def test_batch_rows_of_different_lengths(model):
    """Check batch fields with different leading dimensions raise ValueError."""
    fields = {name: np.tile(value, (5, 1)) for name, value in good_fields().items()}
    fields['orientation'] = fields['orientation'][:4]
    with pytest.raises(ValueError) as err:
        model.solve_batch(PlatformState(**fields))
    assert 'orientation' in str(err.value) or 'position' in str(err.value), str(err.value)


def test_single_field_broadcasts_over_batch(model):
    """Check a (3,) field next to (N, 3) fields is used for every row."""
    fields = {name: np.tile(value, (3, 1)) for name, value in good_fields().items()}
    fields['external_force'] = np.array(GOOD['external_force'])
    sol = model.solve_batch(PlatformState(**fields))
    single = solve_fields(model)
    np.testing.assert_allclose(sol.tau, np.tile(single.tau, (3, 1)), rtol=1e-12)


@pytest.mark.parametrize('z, out', [(0.30, [True, True, True, True]),
                                    (0.45, [False] * 4),
                                    (0.60, [True, True, True, True])])
def test_beyond_joint_limits_is_solved_and_flagged(model, ref, z, out):
    """Check a pose beyond the joint limits solves, with joints_out_of_range set."""
    quat = np.array(GOOD['orientation'])
    sol = solve_fields(model, position=np.array([0.0, 0.0, z]))
    limits = np.asarray(model.parameters.joint_limits)
    q = ref.ik(z, quat)
    expected = (q < limits[:, 0]) | (q > limits[:, 1])
    np.testing.assert_array_equal(expected, out)     # the test's own view of the case
    np.testing.assert_array_equal(sol.joints_out_of_range, expected)
    assert bool(sol.within_limits) == (not any(out))
    assert np.all(np.isfinite(sol.tau))


def test_tilt_beyond_outer_limits(model, ref, helpers):
    """Check a strong tilt that stretches one outer limb past 0.58 m is only flagged."""
    quat = helpers.euler_quat(0.0, math.radians(-35.0), math.radians(10.0))
    q = ref.ik(0.53, quat)
    assert q.max() > 0.58 and q[0] < 0.58
    sol = model.solve(PlatformState(position=(0, 0, 0.53), orientation=quat))
    np.testing.assert_array_equal(sol.joints_out_of_range, q > 0.58)
    assert not sol.within_limits
