"""
Singularity measures and the Jacobian against independent computations.

References: the test's own J (rows (s_iz, r_i x s_i), doc/model.md §3), its
determinant, and np.linalg.svd of J diag(1, 1/Lc, 1/Lc, 1/Lc) with
Lc = |a_1| = 0.175 m; doc/model.md §4's measured values; qd = J xd.
Checked through solve, solve_batch and model.singularity, on random poses
including near-singular ones (small yaw).
"""

import math

import numpy as np
import pytest
from upspru_dynamics import PlatformState


def random_poses(rng, helpers, count, yaw_range_deg):
    """Return ``count`` random poses (z, quat) with |yaw| in ``yaw_range_deg``."""
    poses = []
    for _ in range(count):
        yaw = math.radians(rng.uniform(*yaw_range_deg)) * rng.choice([-1.0, 1.0])
        roll, pitch = np.radians(rng.uniform(-12.0, 12.0, 2))
        poses.append((rng.uniform(0.36, 0.56), helpers.euler_quat(roll, pitch, yaw)))
    return poses


def test_characteristic_length(model):
    """Check Lc = |a_1| = 0.175 m on the default robot."""
    assert np.linalg.norm(model.parameters.platform_points[1]) == pytest.approx(0.175, rel=1e-6)


def test_home_pose_is_singular(model):
    """Check det J = 0 and inverse condition ~ 0 at the home pose, via singularity()."""
    for z in (0.38, 0.45, 0.53):
        det, icond = model.singularity((0.0, 0.0, z), (0.0, 0.0, 0.0, 1.0))
        assert isinstance(det, float) and isinstance(icond, float)
        assert abs(det) < 1e-12
        assert 0.0 <= icond < 1e-9


def test_zero_yaw_stays_nearly_singular(model, helpers):
    """
    Check doc/model.md §4: with zero yaw, icond stays about 0.003 or less up to 10 deg tilt.

    doc/model.md says "below 0.003"; the worst corner (roll = -pitch = 10 deg at
    z = 0.45 m) is 0.00304 by the test's own SVD too, so the bound is 0.0031.
    """
    for roll in np.radians([-10.0, -4.0, 0.0, 6.0, 10.0]):
        for pitch in np.radians([-10.0, 0.0, 3.0, 10.0]):
            _, icond = model.singularity((0, 0, 0.45), helpers.euler_quat(roll, pitch, 0.0))
            assert icond < 0.0031, (roll, pitch, icond)


@pytest.mark.parametrize('yaw_deg, expected', [(5.0, 0.017), (10.0, 0.033), (20.0, 0.065)])
def test_measured_values_of_model_md(model, ref, helpers, yaw_deg, expected):
    """Check the inverse condition at z = 0.45 m, zero tilt: 0.017 (5 deg), 0.033, 0.065."""
    quat = helpers.euler_quat(0.0, 0.0, math.radians(yaw_deg))
    det, icond = model.singularity((0, 0, 0.45), quat)
    assert icond == pytest.approx(expected, abs=0.0006)
    assert icond == pytest.approx(ref.inverse_condition(0.45, quat), rel=1e-9)
    assert abs(det) > 1e-4
    # about 0.0034 per degree near zero yaw
    _, small = model.singularity((0, 0, 0.45), helpers.euler_quat(0.0, 0.0, math.radians(1.0)))
    assert small == pytest.approx(0.0034, rel=0.05)


def test_yaw_offset_is_not_singular(model, ref, helpers):
    """Check det J != 0 with a yaw offset, equal to the mixed product of c_i = r_i x s_i."""
    for yaw_deg in (-30.0, -2.0, 0.5, 3.0, 15.0):
        quat = helpers.euler_quat(0.02, -0.03, math.radians(yaw_deg))
        det, icond = model.singularity((0, 0, 0.45), quat)
        c = ref.jacobian(0.45, quat)[1:, 1:]
        assert det == pytest.approx(np.dot(c[0], np.cross(c[1], c[2])), rel=1e-9)
        assert det == pytest.approx(np.linalg.det(ref.jacobian(0.45, quat)), rel=1e-9)
        assert abs(det) > 1e-6 and icond > 1e-3


def test_inverse_condition_against_svd_on_random_poses(model, ref, rng, helpers):
    """Compare icond and det from solve, solve_batch and singularity() with the test's SVD."""
    poses = (random_poses(rng, helpers, 40, (2.0, 40.0))
             + random_poses(rng, helpers, 20, (0.05, 1.0)))
    expected = np.array([ref.inverse_condition(z, q) for z, q in poses])
    expected_det = np.array([np.linalg.det(ref.jacobian(z, q)) for z, q in poses])
    assert expected.min() < 1e-3          # near-singular poses are in the set
    positions = np.array([[0.0, 0.0, z] for z, _ in poses])
    quats = np.array([q for _, q in poses])
    via_single = np.array([model.singularity(p, q) for p, q in zip(positions, quats)])
    det_batch, icond_batch = model.singularity(positions, quats)
    batch = model.solve_batch(PlatformState(position=positions, orientation=quats))
    solved = np.array([model.solve(PlatformState(position=p, orientation=q)).inverse_condition
                       for p, q in zip(positions, quats)])
    for icond in (via_single[:, 1], icond_batch, batch.inverse_condition, solved):
        np.testing.assert_allclose(icond, expected, rtol=1e-8, atol=1e-15)
    for det in (via_single[:, 0], det_batch, batch.det_jacobian):
        np.testing.assert_allclose(det, expected_det, rtol=1e-8, atol=1e-15)
    assert np.all((expected > 0) & (expected <= 1))


def test_singularity_normalises_the_quaternion(model, helpers):
    """Check singularity() on a scaled quaternion equals that on the unit one."""
    quat = helpers.euler_quat(0.1, -0.05, 0.3)
    np.testing.assert_allclose(model.singularity((0, 0, 0.45), 3.0 * quat),
                               model.singularity((0, 0, 0.45), quat), rtol=1e-12)


def test_singularity_rejects_non_finite(model):
    """Check singularity() raises ValueError on NaN and on a zero quaternion."""
    with pytest.raises(ValueError):
        model.singularity((0, 0, math.nan), (0, 0, 0, 1))
    with pytest.raises(ValueError):
        model.singularity((0, 0, 0.45), (0, 0, 0, 0))


def test_jacobian_maps_task_velocity(model, ref, rng, helpers):
    """Check qd == J @ (vz, wx, wy, wz) with J the core's and the test's own."""
    for z, quat in random_poses(rng, helpers, 15, (1.0, 30.0)):
        xd = rng.normal(size=4) * [0.2, 1.0, 1.0, 1.0]
        sol = model.solve(PlatformState(position=(0, 0, z), orientation=quat,
                                        linear_velocity=(0, 0, xd[0]), angular_velocity=xd[1:]))
        np.testing.assert_allclose(sol.qd, sol.jacobian @ xd, rtol=1e-12, atol=1e-15)
        np.testing.assert_allclose(sol.jacobian, ref.jacobian(z, quat), rtol=1e-12, atol=1e-15)
        np.testing.assert_array_equal(sol.jacobian[0], [1.0, 0.0, 0.0, 0.0])
        assert sol.det_jacobian == pytest.approx(np.linalg.det(sol.jacobian), rel=1e-10)
