"""
Kinematics of the core (q, qd, qdd, qddd, their split, J) against independent checks.

References: the test's own inverse kinematics (conftest.Reference), finite
differences of the position solution along motions built here with rates
derived by hand (fixed-axis rotations; exp-map motions through a given state),
and the scaling laws of doc/model.md §7. trajectory.py is checked on its own
(its angular rates against finite differences of its quaternions) and as a
second source of motions.
"""

import math

import numpy as np
import pytest

from upspru_dynamics import PlatformState
from upspru_dynamics.core.trajectory import PointToPoint, reference_example


def d1(f, h):
    """4th-order central first derivative from samples at -2h, -h, +h, +2h."""
    return (f[0] - 8.0 * f[1] + 8.0 * f[2] - f[3]) / (12.0 * h)


def d2(f0, f, h):
    """4th-order central second derivative (f0 the centre sample)."""
    return (-f[0] + 16.0 * f[1] - 30.0 * f0 + 16.0 * f[2] - f[3]) / (12.0 * h * h)


STENCIL = (-2, -1, 1, 2)


class ExpMotion:
    """
    R(t) = exp(Phi(t)^) R0, z(t) cubic, passing at t = 0 through a given state.

    For Phi(0) = 0 the base-frame rates are w = Phi', dw = Phi'',
    ddw = Phi''' + Phi' x Phi'' / 2 at t = 0 (dexp series), so
    Phi(t) = w t + dw t^2 / 2 + (ddw - w x dw / 2) t^3 / 6.
    """

    def __init__(self, helpers, z, quat, xd, xdd, xddd):
        self.h = helpers
        self.z = np.polynomial.Polynomial([z, xd[0], xdd[0] / 2.0, xddd[0] / 6.0])
        w, dw, ddw = (np.asarray(v[1:], dtype=float) for v in (xd, xdd, xddd))
        self.c = (w, dw / 2.0, (ddw - 0.5 * np.cross(w, dw)) / 6.0)
        self.quat0 = np.asarray(quat, dtype=float)
        self.rates = (xd, xdd, xddd)

    def pose(self, t):
        """(z, quaternion) at time t."""
        phi = self.c[0] * t + self.c[1] * t ** 2 + self.c[2] * t ** 3
        return float(self.z(t)), self.h.quat_mul(self.h.rot_vec_quat(phi), self.quat0)

    def state(self):
        """Return the state at t = 0."""
        z, quat = self.pose(0.0)
        xd, xdd, xddd = self.rates
        return PlatformState(position=(0, 0, z), orientation=quat,
                             linear_velocity=(0, 0, xd[0]), angular_velocity=xd[1:],
                             linear_acceleration=(0, 0, xdd[0]), angular_acceleration=xdd[1:],
                             linear_jerk=(0, 0, xddd[0]), angular_jerk=xddd[1:])


def random_pose(rng, helpers, min_yaw_deg=5.0):
    """Return a random feasible, well-conditioned pose (z, quaternion)."""
    yaw = math.radians(rng.uniform(min_yaw_deg, 25.0)) * rng.choice([-1.0, 1.0])
    roll, pitch = np.radians(rng.uniform(-10.0, 10.0, 2))
    return rng.uniform(0.38, 0.53), helpers.euler_quat(roll, pitch, yaw)


def random_rates(rng):
    """Random task velocity, acceleration and jerk (v_z, w), (a_z, dw), (j_z, ddw)."""
    return (rng.normal(size=4) * [0.1, 0.8, 0.8, 0.8], rng.normal(size=4) * [1.0, 5.0, 5.0, 5.0],
            rng.normal(size=4) * [10.0, 40.0, 40.0, 40.0])


def assert_fd_close(actual, expected, scale, rtol, what):
    """|actual - expected| <= rtol * (scale + |expected|) element-wise."""
    err = np.abs(np.asarray(actual) - np.asarray(expected))
    bound = rtol * (scale + np.abs(expected))
    assert np.all(err <= bound), f'{what}: error {err} > bound {bound}'


def test_rotation_helpers_are_consistent(helpers):
    """The test's own rotation helpers: product rule, Euler order Rz Ry Rx, exp map."""
    rz = helpers.quat_to_rot(helpers.axis_angle_quat((0, 0, 1), 0.3))
    assert np.allclose(rz, [[math.cos(0.3), -math.sin(0.3), 0],
                            [math.sin(0.3), math.cos(0.3), 0], [0, 0, 1]])
    a, b = helpers.euler_quat(0.1, 0.2, 0.3), helpers.euler_quat(-0.4, 0.05, 1.0)
    assert np.allclose(helpers.quat_to_rot(helpers.quat_mul(a, b)),
                       helpers.quat_to_rot(a) @ helpers.quat_to_rot(b))
    rx = helpers.quat_to_rot(helpers.axis_angle_quat((1, 0, 0), 0.1))
    ry = helpers.quat_to_rot(helpers.axis_angle_quat((0, 1, 0), 0.2))
    assert np.allclose(helpers.quat_to_rot(helpers.euler_quat(0.1, 0.2, 0.3)), rz @ ry @ rx)


def test_exp_motion_rates_match_finite_differences(rng, helpers):
    """Check ExpMotion's hand-derived w, dw, ddw at t = 0 match differences of R(t)."""
    z, quat = random_pose(rng, helpers)
    xd, xdd, xddd = random_rates(rng)
    motion = ExpMotion(helpers, z, quat, xd, xdd, xddd)
    h = 5e-3

    def omega(t, dt=1e-4):
        rots = [helpers.quat_to_rot(motion.pose(t + k * dt)[1]) for k in STENCIL]
        w_hat = d1(rots, dt) @ helpers.quat_to_rot(motion.pose(t)[1]).T
        return np.array([w_hat[2, 1], w_hat[0, 2], w_hat[1, 0]])

    omegas = [omega(k * h) for k in STENCIL]
    assert_fd_close(omega(0.0), xd[1:], 1.0, 1e-8, 'w')
    assert_fd_close(d1(omegas, h), xdd[1:], 1.0, 1e-7, 'dw')
    assert_fd_close(d2(omega(0.0), omegas, h), xddd[1:], 10.0, 1e-6, 'ddw')


def test_position_matches_independent_ik(model, ref, rng, helpers):
    """Check that q from solve equals |p + R a_i - b_i| (and q0 = z) at random poses."""
    for _ in range(20):
        z, quat = random_pose(rng, helpers, min_yaw_deg=0.5)
        sol = model.solve(PlatformState(position=(0, 0, z), orientation=quat))
        np.testing.assert_allclose(sol.q, ref.ik(z, quat), rtol=1e-13, atol=1e-14)


def fd_check_motion(model, motion, times, h, pose_q=None):
    """
    Worst relative FD mismatch of (qd, qdd, qddd, qdd from q) along a motion.

    ``motion.state(t)`` gives the state, ``motion.pose(t)`` the pose; q at the
    stencil comes from the core's solve (or from ``pose_q(z, quat)``).
    """
    worst = np.zeros(4)
    for t in times:
        sol = model.solve(motion.state(t))
        sols = [model.solve(motion.state(t + k * h)) for k in STENCIL]
        if pose_q is None:
            qs = [s.q for s in sols]
        else:
            qs = [pose_q(*motion.pose(t + k * h)) for k in STENCIL]
        checks = (
            (sol.qd, d1(qs, h), 1.0),
            (sol.qdd, d1([s.qd for s in sols], h), 10.0),
            (sol.qddd, d1([s.qdd for s in sols], h), 100.0),
            (sol.qdd, d2(sol.q, qs, h), 10.0),
        )
        for k, (actual, fd, scale) in enumerate(checks):
            worst[k] = max(worst[k], np.max(np.abs(actual - fd)) / (scale + np.max(np.abs(fd))))
    return worst


def test_fd_along_hand_built_axis_motion(model, ref, helpers):
    """A polynomial z(t) and fixed-axis rotation with rates by hand: qd, qdd, qddd match FD."""
    motion = helpers.generic_motion()
    times = np.linspace(0.05, 0.95, 7)
    worst = fd_check_motion(model, motion, times, h=1e-3)
    assert np.all(worst < [1e-9, 1e-9, 1e-8, 1e-6]), worst
    worst = fd_check_motion(model, motion, times, h=1e-3, pose_q=ref.ik)
    assert np.all(worst < [1e-9, 1e-9, 1e-8, 1e-6]), worst


def test_fd_at_random_states(model, ref, rng, helpers):
    """Random pose and (xd, xdd, xddd): the exp-map motion through it reproduces qd, qdd, qddd."""
    h = 1e-3
    for _ in range(12):
        z, quat = random_pose(rng, helpers)
        motion = ExpMotion(helpers, z, quat, *random_rates(rng))
        sol = model.solve(motion.state())
        qs = [ref.ik(*motion.pose(k * h)) for k in STENCIL]
        q0 = ref.ik(*motion.pose(0.0))
        # third derivative of positions (5-point stencil, 2nd order)
        fd3 = (qs[3] - 2.0 * qs[2] + 2.0 * qs[1] - qs[0]) / (2.0 * h ** 3)
        assert_fd_close(sol.qd, d1(qs, h), 1.0, 1e-9, 'qd')
        assert_fd_close(sol.qdd, d2(q0, qs, h), 10.0, 1e-6, 'qdd')
        assert_fd_close(sol.qddd, fd3, 100.0, 1e-4, 'qddd')


def test_fd_along_reference_trajectory(model):
    """Along trajectory.py's reference example the core's rates match FD of its q."""
    motion = reference_example()

    class Wrapped:
        def state(self, t):
            return motion(np.array([t]))[0]

        def pose(self, t):
            st = motion(np.array([t]))
            return float(st.position[0, 2]), st.orientation[0]

    worst = fd_check_motion(model, Wrapped(), np.linspace(0.3, 3.7, 6), h=2e-3)
    assert np.all(worst < [1e-9, 1e-9, 1e-8, 1e-6]), worst


def test_trajectory_rates_match_its_orientation(helpers):
    """trajectory.py: w, dw, ddw match FD of its quaternions; z rates match FD of z."""
    motion = PointToPoint((0.4, math.radians(8), math.radians(-6), math.radians(12)),
                          (0.5, math.radians(-7), math.radians(9), math.radians(30)), 2.0)
    h, dt = 5e-3, 1e-4

    def omega(t):
        st = motion(np.array([t + k * dt for k in STENCIL] + [t]))
        rots = [helpers.quat_to_rot(q) for q in st.orientation]
        w_hat = d1(rots[:4], dt) @ rots[4].T
        return np.array([w_hat[2, 1], w_hat[0, 2], w_hat[1, 0]])

    for t in (0.3, 0.9, 1.6):
        st = motion(np.array([t]))
        np.testing.assert_allclose(st.orientation[0], helpers.euler_quat(
            *(motion.start[1:] + (motion.end[1:] - motion.start[1:]) * sigma(t / 2.0))),
            atol=1e-12)
        omegas = [omega(t + k * h) for k in STENCIL]
        assert_fd_close(st.angular_velocity[0], omega(t), 1.0, 1e-8, 'w')
        assert_fd_close(st.angular_acceleration[0], d1(omegas, h), 1.0, 1e-6, 'dw')
        assert_fd_close(st.angular_jerk[0], d2(omega(t), omegas, h), 10.0, 1e-6, 'ddw')
        zs = motion(np.array([t + k * h for k in STENCIL]))
        assert_fd_close(st.linear_velocity[0, 2], d1(zs.position[:, 2], h), 1.0, 1e-7, 'vz')
        assert_fd_close(st.linear_acceleration[0, 2], d1(zs.linear_velocity[:, 2], h), 1.0,
                        1e-7, 'az')
        assert_fd_close(st.linear_jerk[0, 2], d1(zs.linear_acceleration[:, 2], h), 1.0,
                        1e-7, 'jz')


def sigma(u):
    """doc/model.md §8's profile."""
    return 35 * u ** 4 - 84 * u ** 5 + 70 * u ** 6 - 20 * u ** 7


def test_jacobian_is_derivative_of_position(model, ref, rng, helpers):
    """J columns = dq/dz and dq/d(rotation vector in {B}) by central differences of IK."""
    eps = 1e-6
    for _ in range(10):
        z, quat = random_pose(rng, helpers, min_yaw_deg=1.0)
        sol = model.solve(PlatformState(position=(0, 0, z), orientation=quat))
        fd = np.empty((4, 4))
        fd[:, 0] = (ref.ik(z + eps, quat) - ref.ik(z - eps, quat)) / (2 * eps)
        for k in range(3):
            dphi = np.zeros(3)
            dphi[k] = eps
            plus = helpers.quat_mul(helpers.rot_vec_quat(dphi), quat)
            minus = helpers.quat_mul(helpers.rot_vec_quat(-dphi), quat)
            fd[:, k + 1] = (ref.ik(z, plus) - ref.ik(z, minus)) / (2 * eps)
        np.testing.assert_allclose(sol.jacobian, fd, atol=1e-8)
        np.testing.assert_allclose(sol.jacobian, ref.jacobian(z, quat), atol=1e-13)


def state_at(z, quat, xd=np.zeros(4), xdd=np.zeros(4), xddd=np.zeros(4)):
    """One PlatformState from task-space vectors."""
    return PlatformState(position=(0, 0, z), orientation=quat,
                         linear_velocity=(0, 0, xd[0]), angular_velocity=xd[1:],
                         linear_acceleration=(0, 0, xdd[0]), angular_acceleration=xdd[1:],
                         linear_jerk=(0, 0, xddd[0]), angular_jerk=xddd[1:])


@pytest.mark.parametrize('lam', [-1.0, 0.5, 3.0])
def test_scaling_laws(model, ref, rng, helpers, lam):
    """Check qd ~ lam, qdd_vel ~ lam^2, qddd_vel ~ lam^3 in xd; acc parts linear in xdd."""
    z, quat = random_pose(rng, helpers)
    xd, xdd, xddd = random_rates(rng)
    jac = ref.jacobian(z, quat)
    base = model.solve(state_at(z, quat, xd, xdd, xddd))
    fast = model.solve(state_at(z, quat, lam * xd, xdd, xddd))
    hard = model.solve(state_at(z, quat, xd, lam * xdd, xddd))
    tol = {'rtol': 1e-11, 'atol': 1e-12}
    np.testing.assert_allclose(base.qd, jac @ xd, **tol)
    np.testing.assert_allclose(fast.qd, lam * base.qd, **tol)
    np.testing.assert_allclose(fast.qdd_parts['velocity'], lam ** 2 * base.qdd_parts['velocity'],
                               **tol)
    np.testing.assert_allclose(fast.qddd_parts['velocity'],
                               lam ** 3 * base.qddd_parts['velocity'], **tol)
    np.testing.assert_allclose(base.qdd_parts['acceleration'], jac @ xdd, **tol)
    np.testing.assert_allclose(hard.qdd_parts['acceleration'],
                               lam * base.qdd_parts['acceleration'], **tol)
    np.testing.assert_allclose(hard.qdd_parts['velocity'], base.qdd_parts['velocity'], **tol)
    # qddd_acc: linear in xdd, bilinear in (xd, xdd)
    np.testing.assert_allclose(hard.qddd_parts['acceleration'],
                               lam * base.qddd_parts['acceleration'], **tol)
    np.testing.assert_allclose(fast.qddd_parts['acceleration'],
                               lam * base.qddd_parts['acceleration'], **tol)
    np.testing.assert_allclose(base.qddd_parts['jerk'], jac @ xddd, **tol)


def test_parts_follow_their_definition(model, rng, helpers):
    """qdd_vel = qdd at xdd = 0; qddd_vel = qddd at xdd = xddd = 0; parts sum to the totals."""
    for _ in range(5):
        z, quat = random_pose(rng, helpers)
        xd, xdd, xddd = random_rates(rng)
        full = model.solve(state_at(z, quat, xd, xdd, xddd))
        no_acc = model.solve(state_at(z, quat, xd, np.zeros(4), xddd))
        vel_only = model.solve(state_at(z, quat, xd))
        tol = {'rtol': 1e-12, 'atol': 1e-12}
        np.testing.assert_allclose(full.qdd_parts['velocity'], vel_only.qdd, **tol)
        np.testing.assert_allclose(full.qddd_parts['velocity'], vel_only.qddd, **tol)
        np.testing.assert_allclose(full.qddd_parts['acceleration'], full.qddd - no_acc.qddd,
                                   **tol)
        np.testing.assert_allclose(sum(full.qdd_parts.values()), full.qdd, **tol)
        np.testing.assert_allclose(sum(full.qddd_parts.values()), full.qddd, **tol)
        assert set(full.qdd_parts) == {'acceleration', 'velocity'}
        assert set(full.qddd_parts) == {'jerk', 'acceleration', 'velocity'}
        # central limb: qd0 = vz, qdd0 = az, qddd0 = jz
        np.testing.assert_allclose([full.qd[0], full.qdd[0], full.qddd[0]],
                                   [xd[0], xdd[0], xddd[0]], rtol=1e-14)


def test_motor_angle_and_speed(model, rng, helpers):
    """motor_angle = G q and motor_speed = G qd with G = 2 pi k / l from the parameters."""
    p = model.parameters
    gear = 2.0 * math.pi * p.reduction_ratio / p.screw_lead
    assert model.transmission == pytest.approx(gear, rel=1e-15)
    z, quat = random_pose(rng, helpers)
    sol = model.solve(state_at(z, quat, *random_rates(rng)))
    np.testing.assert_allclose(sol.motor_angle, gear * sol.q, rtol=1e-15)
    np.testing.assert_allclose(sol.motor_speed, gear * sol.qd, rtol=1e-15)
