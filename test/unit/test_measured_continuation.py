"""
MeasuredState continues forward kinematics from the last measured pose (no ROS).

Yaw of either sign gives nearly the same lengths (doc/model.md §9): from the
default guess (yaw +10 deg) the lengths of a pose with negative yaw lead to
its positive-yaw mirror. A MeasuredState that follows a motion on the
negative-yaw branch must stay on it, pose after pose, because it starts each
solve from its last measured pose. The truth here is the motion itself: the
lengths come from the conftest ``Reference`` inverse kinematics of known
poses, and the measured pose must be that pose.
"""

import math

import numpy as np
from upspru_dynamics.logic.measured import MeasuredState

N = 30
TWIST = np.array([0.01, 0.05, -0.04, -0.2])        # (v_z, w) [m/s, rad/s]


def _yaw(quat):
    """Return the yaw [rad] of a quaternion (x, y, z, w), R = Rz Ry Rx."""
    x, y, z, w = quat
    return math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))


def _same(a, b):
    """Largest difference of two unit quaternions, sign-aligned."""
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    return float(min(np.abs(a - b).max(), np.abs(a + b).max()))


def _motion(helpers):
    """N poses on the negative-yaw branch: yaw -8 -> -30 deg, tilting, rising."""
    u = np.linspace(0.0, 1.0, N)
    roll, pitch = np.radians(-5.0 + 8.0 * u), np.radians(5.0 - 9.0 * u)
    yaw = np.radians(-8.0 - 22.0 * u)
    z = 0.42 + 0.05 * u
    return [(zk, helpers.euler_quat(r, p, y)) for zk, r, p, y in zip(z, roll, pitch, yaw)]


def _seeded(helpers, model):
    """Return the Reference, the motion and a MeasuredState seeded on the branch."""
    measured = MeasuredState(model, max_rate=0.0)
    # the last measured pose before this motion: on the branch, 2 deg of yaw away
    measured.guess = helpers.euler_quat(math.radians(-5.0), math.radians(5.0),
                                        math.radians(-6.0))
    return helpers.Reference(model.parameters), _motion(helpers), measured


def test_follows_the_negative_yaw_branch_from_the_last_pose(helpers, model):
    """Seeded on the branch: every measured pose, twist and guess is the true one."""
    ref, motion, measured = _seeded(helpers, model)
    for k, (z, quat) in enumerate(motion):
        q = ref.ik(z, quat)
        qd = ref.jacobian(z, quat) @ TWIST
        # precondition: from the default guess these lengths give the mirror pose
        mirror = model.forward_kinematics(q).orientation
        assert _same(mirror, quat) > 0.05 and _yaw(mirror) > 0.0, k
        state, icond = measured.solve(q, qd)
        assert _same(state.orientation, quat) <= 1e-9, (k, math.degrees(_yaw(state.orientation)))
        assert _yaw(state.orientation) < 0.0
        assert abs(state.position[2] - z) <= 1e-12
        assert np.abs(state.angular_velocity - TWIST[1:]).max() <= 1e-7
        assert abs(icond - ref.inverse_condition(z, quat)) <= 1e-9
        assert _same(measured.guess, state.orientation) == 0.0   # the next solve's start


def test_a_parameter_change_keeps_the_branch_and_a_new_model_forgets_it(helpers, model):
    """configure() with the same model keeps the last pose; with another it starts afresh."""
    ref, motion, measured = _seeded(helpers, model)
    for z, quat in motion[:10]:
        measured.solve(ref.ik(z, quat))
    measured.configure(model, 50.0)
    z, quat = motion[10]
    state, _ = measured.solve(ref.ik(z, quat))
    assert _same(state.orientation, quat) <= 1e-9
    other = type(model)(model.parameters)
    measured.configure(other, 50.0)
    assert measured.guess is None
    state, _ = measured.solve(ref.ik(*motion[11]))
    assert _yaw(state.orientation) > 0.0                    # the default guess's mirror


def test_a_fresh_state_follows_the_positive_branch(helpers, model):
    """No last pose yet: the default guess (yaw +10 deg); yaw 10 -> 35 deg is followed."""
    ref = helpers.Reference(model.parameters)
    measured = MeasuredState(model, max_rate=0.0)
    for yaw in np.radians(np.linspace(10.0, 35.0, 12)):
        quat = helpers.euler_quat(math.radians(3.0), math.radians(-4.0), yaw)
        state, _ = measured.solve(ref.ik(0.44, quat))
        assert _same(state.orientation, quat) <= 1e-9
