"""
Inverse dynamics of the core against physics computed independently here.

References: energy balance sum P = d(T + V)/dt with T and V of every body
from the test's own positions (differentiated numerically) and, over
rest-to-rest motions, sum of the work = Delta V; statics by the gradient of
the potential energy (f = J^-T dV/dx) and by hand (Newton-Euler of each limb
and of the platform); the kinetic energy as 1/2 xd^T (G J^T M) xd; the scaling
laws and the cause split as defined in doc/model.md §5 (each cause = the
total with the other inputs zeroed); solve_batch against solve row by row.
"""

import math

import numpy as np
import pytest
from upspru_dynamics import BODIES, CAUSES, PlatformState, RobotModel
from upspru_dynamics.core.parameters import parameters_from_dict
from upspru_dynamics.core.trajectory import PointToPoint, reference_example


def sigma(u):
    """Return doc/model.md §8's rest-to-rest profile."""
    return 35 * u ** 4 - 84 * u ** 5 + 70 * u ** 6 - 20 * u ** 7


def d1(f, h):
    """Return the 4th-order central first derivative from samples at -2h, -h, +h, +2h."""
    return (f[0] - 8.0 * f[1] + 8.0 * f[2] - f[3]) / (12.0 * h)


def state_at(z, quat, xd=(0, 0, 0, 0), xdd=(0, 0, 0, 0), xddd=(0, 0, 0, 0), force=(0, 0, 0),
             moment=(0, 0, 0)):
    """Build one PlatformState from task-space vectors."""
    return PlatformState(position=(0, 0, z), orientation=quat,
                         linear_velocity=(0, 0, xd[0]), angular_velocity=xd[1:],
                         linear_acceleration=(0, 0, xdd[0]), angular_acceleration=xdd[1:],
                         linear_jerk=(0, 0, xddd[0]), angular_jerk=xddd[1:],
                         external_force=force, external_moment=moment)


def random_pose(rng, helpers, min_yaw_deg=5.0):
    """Return a random feasible, well-conditioned pose (z, quaternion)."""
    yaw = math.radians(rng.uniform(min_yaw_deg, 25.0)) * rng.choice([-1.0, 1.0])
    roll, pitch = np.radians(rng.uniform(-10.0, 10.0, 2))
    return rng.uniform(0.38, 0.53), helpers.euler_quat(roll, pitch, yaw)


def random_state(rng, helpers, wrench=True):
    """Return (z, quat, xd, xdd, xddd, f_ext, m_ext) at random."""
    z, quat = random_pose(rng, helpers)
    return (z, quat, rng.normal(size=4) * [0.1, 0.8, 0.8, 0.8],
            rng.normal(size=4) * [1.0, 5.0, 5.0, 5.0], rng.normal(size=4) * [10, 40, 40, 40],
            rng.normal(size=3) * 5.0 * wrench, rng.normal(size=3) * 0.5 * wrench)


def summed(sol, cause, what='tau'):
    """Sum over bodies of one cause of tau_parts / force_parts / power_parts."""
    parts = getattr(sol, what + '_parts')
    return sum(parts[body][cause] for body in BODIES)


def with_changes(helpers, **changes):
    """Build a default-robot model with top-level or dotted keys replaced."""
    data = helpers.robot_dict()
    for key, value in changes.items():
        node = data
        parts = key.split('__')
        for part in parts[:-1]:
            node = node[part]
        node[parts[-1]] = value
    return RobotModel(parameters_from_dict(data, source='test'))


# ----------------------------------------------------------------------------- energy
def models(model, offset_model, helpers, skew_model=None):
    """Pair each model with an independent reference of its parameters."""
    return [(m, helpers.Reference(m.parameters)) for m in (model, offset_model, skew_model)
            if m is not None]


WHICH = ['default', 'offset', 'skew']


@pytest.mark.parametrize('which', WHICH)
def test_energy_balance_along_axis_motion(model, offset_model, skew_model, helpers, which):
    """Check sum_i P_i = d(T + V)/dt on a hand-built motion (no external wrench)."""
    mdl, ref = models(model, offset_model, helpers, skew_model)[WHICH.index(which)]
    fast = helpers.AxisMotion(z_coef=[0.45, -0.3, 0.4, 0.5], theta_coef=[0.0, 2.5, -3.0, 2.0],
                              axis=(0.3, 0.9, -0.4), quat0=helpers.euler_quat(0.1, 0.05, 0.35))
    for motion in (helpers.generic_motion(), fast):
        for t in (0.1, 0.35, 0.6):
            power = mdl.solve(motion.state(t)).power.sum()
            h = 1e-3
            rate = d1([ref.energy(motion.pose, t + k * h, h=1e-4) for k in (-2, -1, 1, 2)], h)
            assert abs(power - rate) <= 1e-7 * (1.0 + abs(power)), (t, power, rate)
            assert abs(power) > 0.1      # the check is not vacuous


def test_energy_balance_along_trajectory(model, offset_model, skew_model, helpers):
    """Check sum_i P_i = d(T + V)/dt along trajectory.py's motion (rotating w axis)."""
    motion = PointToPoint((0.4, math.radians(8), math.radians(-6), math.radians(12)),
                          (0.5, math.radians(-7), math.radians(9), math.radians(30)), 1.0)

    def pose(t):
        st = motion(np.array([t]))
        return float(st.position[0, 2]), st.orientation[0]

    for mdl, ref in models(model, offset_model, helpers, skew_model):
        for t in (0.2, 0.5, 0.8):
            power = mdl.solve(motion(np.array([t]))[0]).power.sum()
            h = 1e-3
            rate = d1([ref.energy(pose, t + k * h, h=1e-4) for k in (-2, -1, 1, 2)], h)
            assert abs(power - rate) <= 1e-7 * (1.0 + abs(power)), (t, power, rate)


@pytest.mark.parametrize('which', WHICH)
def test_forces_by_dalembert_finite_differences(model, offset_model, skew_model, rng, helpers,
                                                which):
    """
    Check force and its body split against d'Alembert + virtual work done by FD.

    The test's reference differentiates body positions along the motion (for
    accelerations) and over pose perturbations (for link Jacobians): no formula
    of doc/model.md §3 is shared with the core. This also covers the
    gyroscopic and centripetal terms, which do no work (energy cannot see them).
    """
    mdl, ref = models(model, offset_model, helpers, skew_model)[WHICH.index(which)]
    fast = helpers.AxisMotion(z_coef=[0.45, -0.3, 0.4, 0.5], theta_coef=[0.0, 2.5, -3.0, 2.0],
                              axis=(0.3, 0.9, -0.4), quat0=helpers.euler_quat(0.1, 0.05, 0.35))
    traj = PointToPoint((0.4, math.radians(8), math.radians(-6), math.radians(12)),
                        (0.5, math.radians(-7), math.radians(9), math.radians(30)), 1.0)

    class Traj:
        def pose(self, t):
            st = traj(np.array([t]))
            return float(st.position[0, 2]), st.orientation[0]

        def state(self, t, external_force, external_moment):
            st = traj(np.array([t]))[0]
            st.external_force, st.external_moment = external_force, external_moment
            return st

    worst = 0.0
    for motion in (fast, Traj(), helpers.generic_motion()):
        for t in (0.2, 0.55):
            force, moment = rng.normal(size=3) * 5.0, rng.normal(size=3) * 0.5
            sol = mdl.solve(motion.state(t, external_force=force, external_moment=moment))
            expected = ref.actuator_forces(motion.pose, t, force, moment)
            total = sum(expected.values())
            scale = np.max(np.abs(total))
            worst = max(worst, np.max(np.abs(sol.force - total)) / scale)
            np.testing.assert_allclose(sol.force, total, rtol=1e-6, atol=1e-6 * scale)
            for body in BODIES:
                np.testing.assert_allclose(sum(sol.force_parts[body].values()), expected[body],
                                           rtol=1e-6, atol=1e-6 * scale, err_msg=body)
    assert worst < 1e-6


def trapezoid(y, t):
    """Return the composite trapezoid rule (independent of numpy's version)."""
    return float(((y[1:] + y[:-1]) * np.diff(t)).sum() / 2.0)


def axis_batch(motion, times):
    """Build the batch PlatformState of an AxisMotion at ``times`` (rates by hand)."""
    zeros, axis = np.zeros_like(times), motion.axis

    def vertical(k):
        return np.stack([zeros, zeros, motion.z.deriv(k)(times)], axis=-1)

    return PlatformState(position=vertical(0),
                         orientation=np.array([motion.pose(t)[1] for t in times]),
                         linear_velocity=vertical(1), linear_acceleration=vertical(2),
                         linear_jerk=vertical(3),
                         angular_velocity=np.outer(motion.theta.deriv(1)(times), axis),
                         angular_acceleration=np.outer(motion.theta.deriv(2)(times), axis),
                         angular_jerk=np.outer(motion.theta.deriv(3)(times), axis))


def test_rest_to_rest_work_equals_potential_change(model, offset_model, skew_model, helpers):
    """Check that sum_i int P_i dt = Delta V over rest-to-rest motions (fine trapezoid)."""
    duration = 1.5
    coef = np.array([0, 0, 0, 0, 35, -84, 70, -20]) / duration ** np.arange(8)
    axis_motion = helpers.AxisMotion(z_coef=np.r_[0.39, 0.13 * coef[1:]],
                                     theta_coef=np.r_[-0.15, 0.4 * coef[1:]], axis=(0.6, 0.4, 0.7),
                                     quat0=helpers.euler_quat(0.05, -0.1, 0.3))
    times = np.linspace(0.0, duration, 3001)
    for mdl, ref in models(model, offset_model, helpers, skew_model):
        # hand-built motion: solve at every sample via a batch of its states
        batch = axis_batch(axis_motion, times)
        np.testing.assert_allclose(batch[1234].data, axis_motion.state(times[1234]).data,
                                   rtol=1e-14, atol=1e-15)
        work = trapezoid(mdl.solve_batch(batch, parts=False).power.sum(-1), times)
        dv = ref.potential(*axis_motion.pose(duration)) - ref.potential(*axis_motion.pose(0.0))
        assert work == pytest.approx(dv, rel=1e-6, abs=1e-7), (work, dv)
        assert abs(dv) > 0.5
        assert np.allclose(mdl.solve(axis_motion.state(0.0)).power, 0.0, atol=1e-12)
        # the reference example (4 s)
        ex = reference_example()
        t4 = np.linspace(0.0, ex.duration, 4001)
        work = trapezoid(mdl.solve_batch(ex(t4), parts=False).power.sum(-1), t4)
        st0, st1 = ex(np.array([0.0, ex.duration]))
        dv = (ref.potential(st1.position[2], st1.orientation)
              - ref.potential(st0.position[2], st0.orientation))
        assert work == pytest.approx(dv, rel=1e-6, abs=1e-7), (work, dv)


def test_kinetic_energy_from_inertia_matrix(model, offset_model, rng, helpers):
    """Check that 1/2 xd^T (G J^T M) xd equals T of all bodies from differentiated positions."""
    for mdl, ref in models(model, offset_model, helpers):
        for _ in range(4):
            z, quat, xd = random_state(rng, helpers)[:3]
            sol = mdl.solve(state_at(z, quat, xd))
            mass_matrix = mdl.inertia_matrix(state_at(z, quat, xd))
            task_inertia = mdl.transmission * sol.jacobian.T @ mass_matrix
            np.testing.assert_allclose(task_inertia, task_inertia.T, atol=1e-10)
            assert np.all(np.linalg.eigvalsh(0.5 * (task_inertia + task_inertia.T)) > 0)

            def pose(t):
                rot = helpers.rot_vec_quat(t * np.asarray(xd[1:]))
                return z + xd[0] * t, helpers.quat_mul(rot, quat)

            kinetic = ref.energy(pose, 0.0, h=1e-4) - ref.potential(z, quat)
            assert 0.5 * xd @ task_inertia @ xd == pytest.approx(kinetic, rel=1e-8)


# ----------------------------------------------------------------------------- scaling
@pytest.mark.parametrize('lam', [-2.0, 0.5, 3.0])
def test_dynamic_scaling(model, offset_model, rng, helpers, lam):
    """Check tau_vel ~ lam^2, P_vel ~ lam^3 in xd; tau_acc linear in xdd, free of xd and g."""
    for mdl in (model, offset_model):
        z, quat, xd, xdd, xddd, force, moment = random_state(rng, helpers)
        base = mdl.solve(state_at(z, quat, xd, xdd, xddd, force, moment))
        fast = mdl.solve(state_at(z, quat, lam * xd, xdd, xddd, force, moment))
        hard = mdl.solve(state_at(z, quat, xd, lam * xdd, xddd, force, moment))
        tol = {'rtol': 1e-10, 'atol': 1e-12}
        np.testing.assert_allclose(summed(fast, 'velocity'), lam ** 2 * summed(base, 'velocity'),
                                   **tol)
        np.testing.assert_allclose(summed(fast, 'velocity', 'power'),
                                   lam ** 3 * summed(base, 'velocity', 'power'), **tol)
        np.testing.assert_allclose(summed(hard, 'acceleration'),
                                   lam * summed(base, 'acceleration'), **tol)
        np.testing.assert_allclose(summed(hard, 'acceleration', 'power'),
                                   lam * summed(base, 'acceleration', 'power'), **tol)
        np.testing.assert_allclose(summed(fast, 'acceleration'), summed(base, 'acceleration'),
                                   **tol)
        np.testing.assert_allclose(summed(hard, 'velocity'), summed(base, 'velocity'), **tol)
        for other in (fast, hard):
            np.testing.assert_allclose(summed(other, 'gravity'), summed(base, 'gravity'), **tol)
            np.testing.assert_allclose(summed(other, 'external'), summed(base, 'external'),
                                       **tol)
        np.testing.assert_allclose(fast.qd, lam * base.qd, **tol)


def test_gravity_part_scales_with_g(model, rng, helpers):
    """Check that tau_grav is proportional to g and everything else does not depend on g."""
    moon = with_changes(helpers, gravity=1.62)
    z, quat, xd, xdd, xddd, force, moment = random_state(rng, helpers)
    st = state_at(z, quat, xd, xdd, xddd, force, moment)
    earth_sol, moon_sol = model.solve(st), moon.solve(st)
    np.testing.assert_allclose(summed(moon_sol, 'gravity'),
                               1.62 / 9.81 * summed(earth_sol, 'gravity'), rtol=1e-12)
    for cause in ('acceleration', 'velocity', 'external'):
        np.testing.assert_allclose(summed(moon_sol, cause), summed(earth_sol, cause), rtol=1e-12)


# ----------------------------------------------------------------------------- statics
def hand_statics(ref, z, quat, force=np.zeros(3), moment=np.zeros(3), gravity=True):
    """
    Axial actuator forces at rest by Newton-Euler of each limb and of the platform.

    Outer limb i (U at b_i, P, S at A_i): moments about b_i give the part of the
    S-joint force F_i (on the limb, from the platform) across the strut,
    F_perp = -(m_d e_d + m_u (q - e_u)) g_perp / q; the platform strut along s
    gives f_i = -F_i.s - m_u g.s. The platform (S joint at A0: no moment) gives
    sum_i (F_i.s) (r_i x s_i) = R r_c x (m_p g + F) + M - sum_i r_i x F_perp,i
    and the central limb f_0 = sum_i F_i,z - m_p g_z - F_z - m_u g_z.
    """
    p = ref.p
    g_vec = np.array([0.0, 0.0, -ref.g if gravity else 0.0])
    legs, r = ref.legs(z, quat)
    q = np.linalg.norm(legs, axis=1)
    s = legs / q[:, None]
    lever = (p.base_strut_mass * p.base_strut_com_offset
             + p.platform_strut_mass * (q - p.platform_strut_com_offset)) / q
    g_perp = g_vec - (s @ g_vec)[:, None] * s
    f_perp = -lever[:, None] * g_perp
    r_c = ref.bodies(z, quat)['rot'] @ p.platform_com
    rhs = (np.cross(r_c, p.platform_mass * g_vec + force) + moment
           - np.cross(r, f_perp).sum(0))
    axial = np.linalg.solve(np.cross(r, s).T, rhs)          # F_i . s_i
    f_joint = f_perp + axial[:, None] * s
    f_out = -axial - p.platform_strut_mass * (s @ g_vec)
    f_0 = (f_joint[:, 2].sum() - p.platform_mass * g_vec[2] - force[2]
           - p.platform_strut_mass * g_vec[2])
    return np.concatenate([[f_0], f_out])


def potential_gradient(ref, helpers, z, quat, which='all', eps=1e-6):
    """Return dV/dx, x = (z, rotation vector in {B}), by central differences."""
    grad = np.empty(4)
    grad[0] = (ref.potential(z + eps, quat, which)
               - ref.potential(z - eps, quat, which)) / (2 * eps)
    for k in range(3):
        dphi = np.zeros(3)
        dphi[k] = eps
        plus = ref.potential(z, helpers.quat_mul(helpers.rot_vec_quat(dphi), quat), which)
        minus = ref.potential(z, helpers.quat_mul(helpers.rot_vec_quat(-dphi), quat), which)
        grad[k + 1] = (plus - minus) / (2 * eps)
    return grad


def test_gravity_force_is_gradient_of_potential(model, offset_model, skew_model, rng, helpers):
    """Check force_gravity = J^-T dV/dx in total and per body, at random poses at rest."""
    for mdl in (model, offset_model, skew_model):
        ref = helpers.Reference(mdl.parameters)
        for _ in range(6):
            z, quat = random_pose(rng, helpers, min_yaw_deg=2.0)
            sol = mdl.solve(state_at(z, quat))
            jac_t = ref.jacobian(z, quat).T
            expected = np.linalg.solve(jac_t, potential_gradient(ref, helpers, z, quat))
            np.testing.assert_allclose(sol.force, expected, rtol=1e-7, atol=1e-6)
            np.testing.assert_allclose(summed(sol, 'gravity', 'force'), expected, rtol=1e-7,
                                       atol=1e-6)
            for body in ('platform', 'platform_strut', 'base_strut'):
                grad = potential_gradient(ref, helpers, z, quat, body)
                np.testing.assert_allclose(sol.force_parts[body]['gravity'],
                                           np.linalg.solve(jac_t, grad), rtol=1e-7, atol=1e-6,
                                           err_msg=body)
            np.testing.assert_array_equal(sol.force_parts['rotor']['gravity'], 0.0)


def test_statics_by_hand(model, offset_model, skew_model, rng, helpers):
    """Check the axial forces at rest against Newton-Euler statics of limbs and platform."""
    for mdl in (model, offset_model, skew_model):
        ref = helpers.Reference(mdl.parameters)
        for _ in range(6):
            z, quat = random_pose(rng, helpers, min_yaw_deg=2.0)
            np.testing.assert_allclose(mdl.solve(state_at(z, quat)).force,
                                       hand_statics(ref, z, quat), rtol=1e-9, atol=1e-9)


def test_default_robot_at_rest_matches_model_md(model, ref, helpers):
    """Check doc/model.md §7: outer motors carry strut weight only; about 30.75 N on actuator 0."""
    p = model.parameters
    g = p.gravity
    for yaw_deg in (2.0, 10.0, 20.0):
        z, quat = 0.45, helpers.euler_quat(0.0, 0.0, math.radians(yaw_deg))
        sol = model.solve(state_at(z, quat))
        # platform weight (r_c = 0) goes through A0 to the central limb alone
        np.testing.assert_allclose(sol.force_parts['platform']['gravity'],
                                   [p.platform_mass * g, 0, 0, 0], atol=1e-9)
        # the outer motors: only the struts' weight
        assert np.all(np.abs(sol.force[1:]) < (p.platform_strut_mass + p.base_strut_mass) * g)
        assert (p.platform_mass + p.platform_strut_mass) * g == pytest.approx(26.91, abs=0.005)
        assert sol.force[0] == pytest.approx(30.75, abs=0.05)
        assert sol.force[0] == pytest.approx(hand_statics(ref, z, quat)[0], rel=1e-10)
        np.testing.assert_allclose(sol.tau, sol.force / model.transmission, rtol=1e-15)


def test_external_wrench_statics(model, offset_model, rng, helpers):
    """Check a wrench at the platform COM at rest: f = -J^-T (F_z, R r_c x F + M), by hand."""
    for mdl in (model, offset_model):
        ref = helpers.Reference(mdl.parameters)
        for _ in range(5):
            z, quat = random_pose(rng, helpers, min_yaw_deg=2.0)
            force, moment = rng.normal(size=3) * 20.0, rng.normal(size=3)
            sol = mdl.solve(state_at(z, quat, force=force, moment=moment))
            r_c = helpers.quat_to_rot(quat) @ mdl.parameters.platform_com
            gen = np.concatenate([[force[2]], np.cross(r_c, force) + moment])
            expected = -np.linalg.solve(ref.jacobian(z, quat).T, gen)
            np.testing.assert_allclose(summed(sol, 'external', 'force'), expected, rtol=1e-10,
                                       atol=1e-10)
            np.testing.assert_allclose(sol.force_parts['platform']['external'], expected,
                                       rtol=1e-10, atol=1e-10)
            np.testing.assert_allclose(
                expected, hand_statics(ref, z, quat, force, moment, gravity=False), atol=1e-9)
            for body in ('platform_strut', 'base_strut', 'rotor'):
                np.testing.assert_array_equal(sol.force_parts[body]['external'], 0.0)
    # vertical force at the COM with r_c = 0: actuator 0 alone takes it
    sol = model.solve(state_at(0.45, helpers.euler_quat(0.0, 0.0, 0.2), force=(0, 0, -10.0)))
    np.testing.assert_allclose(summed(sol, 'external', 'force'), [10.0, 0, 0, 0], atol=1e-10)


def test_external_wrench_enters_only_the_external_cause(model, offset_model, rng, helpers):
    """Check that adding a wrench leaves every non-external cell unchanged."""
    for mdl in (model, offset_model):
        z, quat, xd, xdd, xddd, force, moment = random_state(rng, helpers)
        plain = mdl.solve(state_at(z, quat, xd, xdd, xddd))
        loaded = mdl.solve(state_at(z, quat, xd, xdd, xddd, force, moment))
        for body in BODIES:
            for cause in ('acceleration', 'velocity', 'gravity'):
                np.testing.assert_array_equal(loaded.tau_parts[body][cause],
                                              plain.tau_parts[body][cause])
            np.testing.assert_array_equal(plain.tau_parts[body]['external'], 0.0)
        np.testing.assert_allclose(loaded.tau - plain.tau, summed(loaded, 'external'),
                                   rtol=1e-10, atol=1e-14)


# ----------------------------------------------------------------------------- decomposition
def test_decomposition_sums_and_derived_outputs(model, offset_model, rng, helpers):
    """Check body and cause sums, parts=False, force = G tau, power = tau * motor speed."""
    worst = 0.0
    for mdl in (model, offset_model):
        for _ in range(10):
            st = state_at(*random_state(rng, helpers))
            sol, fast = mdl.solve(st), mdl.solve(st, parts=False)
            scale = np.max(np.abs(sol.tau))
            cells = np.array([[sol.tau_parts[b][c] for c in CAUSES] for b in BODIES])
            assert set(sol.tau_parts) == set(BODIES)
            assert all(set(sol.tau_parts[b]) == set(CAUSES) for b in BODIES)
            for total in (cells.sum((0, 1)), sol.tau_by_body.sum(0), sol.tau_by_cause.sum(0),
                          fast.tau):
                worst = max(worst, np.max(np.abs(total - sol.tau)) / scale)
            np.testing.assert_allclose(sol.tau_by_body, cells.sum(1), rtol=1e-14, atol=1e-15)
            np.testing.assert_allclose(sol.tau_by_cause, cells.sum(0), rtol=1e-14, atol=1e-15)
            gear = mdl.transmission
            np.testing.assert_allclose(sol.force, gear * sol.tau, rtol=1e-15)
            np.testing.assert_allclose(sol.power, sol.tau * sol.motor_speed, rtol=1e-15)
            np.testing.assert_allclose(sol.power, sol.force * sol.qd, rtol=1e-12, atol=1e-15)
            np.testing.assert_allclose(sol.motor_angle, gear * sol.q, rtol=1e-15)
            for b in BODIES:
                for c in CAUSES:
                    np.testing.assert_allclose(sol.force_parts[b][c], gear * cells[BODIES.index(
                        b), CAUSES.index(c)], rtol=1e-15)
                    np.testing.assert_allclose(sol.power_parts[b][c],
                                               cells[BODIES.index(b), CAUSES.index(c)]
                                               * sol.motor_speed, rtol=1e-15)
            assert fast.tau_parts is None and fast.qdd_parts is None and fast.qddd_parts is None
            assert fast.power_parts is None and fast.force_parts is None
            np.testing.assert_allclose(fast.force, sol.force, rtol=1e-12, atol=1e-12 * scale)
            np.testing.assert_allclose(fast.power, sol.power, rtol=1e-11,
                                       atol=1e-12 * np.max(np.abs(sol.power)))
            for name in ('q', 'qd', 'qdd', 'qddd'):
                np.testing.assert_allclose(getattr(fast, name), getattr(sol, name), rtol=1e-14)
    assert worst < 1e-12, worst


def test_causes_follow_their_definition(helpers, rng):
    """Check each cause = tau with the other inputs zeroed (g = 0 robot for acc/vel/ext)."""
    for changes in ({}, {'platform__com': [0.01, 0.02, -0.015], 'actuator__rotor_inertia': 4e-6}):
        with_g = with_changes(helpers, **changes)
        no_g = with_changes(helpers, gravity=0.0, **changes)
        for _ in range(4):
            z, quat, xd, xdd, xddd, force, moment = random_state(rng, helpers)
            sol = with_g.solve(state_at(z, quat, xd, xdd, xddd, force, moment))
            tol = {'rtol': 1e-11, 'atol': 1e-12 * np.max(np.abs(sol.tau))}
            np.testing.assert_allclose(summed(sol, 'acceleration'),
                                       no_g.solve(state_at(z, quat, xdd=xdd, xddd=xddd)).tau,
                                       **tol)
            np.testing.assert_allclose(summed(sol, 'velocity'),
                                       no_g.solve(state_at(z, quat, xd, xddd=xddd)).tau, **tol)
            np.testing.assert_allclose(summed(sol, 'gravity'),
                                       with_g.solve(state_at(z, quat)).tau, **tol)
            np.testing.assert_allclose(summed(sol, 'external'),
                                       no_g.solve(state_at(z, quat, force=force,
                                                           moment=moment)).tau, **tol)
            # rotors: J_m G qdd by cause
            p, gear = with_g.parameters, with_g.transmission
            for cause, qdd in (('acceleration', sol.qdd_parts['acceleration']),
                               ('velocity', sol.qdd_parts['velocity'])):
                np.testing.assert_allclose(sol.tau_parts['rotor'][cause],
                                           p.rotor_inertia * gear * qdd, rtol=1e-13, atol=1e-18)
            for cause in ('gravity', 'external'):
                np.testing.assert_array_equal(sol.tau_parts['rotor'][cause], 0.0)


def test_inertia_matrix_gives_acceleration_torque(model, offset_model, rng, helpers):
    """Check M(x) xdd = tau_acc (summed over bodies), and M is free of the rates."""
    for mdl in (model, offset_model):
        for _ in range(5):
            z, quat, xd, xdd, xddd, force, moment = random_state(rng, helpers)
            sol = mdl.solve(state_at(z, quat, xd, xdd, xddd, force, moment))
            mass_matrix = mdl.inertia_matrix(state_at(z, quat, xd, xdd, xddd, force, moment))
            assert mass_matrix.shape == (4, 4)
            np.testing.assert_allclose(mass_matrix @ xdd, summed(sol, 'acceleration'),
                                       rtol=1e-11, atol=1e-14)
            np.testing.assert_allclose(mdl.inertia_matrix(state_at(z, quat)), mass_matrix,
                                       rtol=1e-14, atol=1e-16)
            # column k = tau of a unit task acceleration, with g = 0 and xd = 0
            for k in range(4):
                unit = np.eye(4)[k]
                acc = mdl.solve(state_at(z, quat, xdd=unit))
                np.testing.assert_allclose(mass_matrix[:, k], summed(acc, 'acceleration'),
                                           rtol=1e-12, atol=1e-15)


# ----------------------------------------------------------------------------- batch
def test_solve_batch_equals_solve_row_by_row(model, offset_model, rng, helpers):
    """Check solve_batch against solve on 50 random states, every output and every part."""
    for mdl in (model, offset_model):
        rows = [state_at(*random_state(rng, helpers)) for _ in range(50)]
        batch = PlatformState.from_array(np.array([r.data for r in rows]))
        res = mdl.solve_batch(batch)
        assert res.tau.shape == (50, 4) and res.jacobian.shape == (50, 4, 4)
        assert res.det_jacobian.shape == (50,) and res.inverse_condition.shape == (50,)
        masses = mdl.inertia_matrix(batch)
        assert masses.shape == (50, 4, 4)
        for n, row in enumerate(rows):
            one = mdl.solve(row)
            for name in ('q', 'qd', 'qdd', 'qddd', 'tau', 'force', 'power', 'motor_angle',
                         'motor_speed', 'jacobian'):
                a, b = getattr(res, name)[n], getattr(one, name)
                np.testing.assert_allclose(a, b, rtol=1e-12, atol=1e-12 * np.max(np.abs(b)),
                                           err_msg=name)
            assert res.det_jacobian[n] == pytest.approx(one.det_jacobian, rel=1e-12)
            assert res.inverse_condition[n] == pytest.approx(one.inverse_condition, rel=1e-12)
            np.testing.assert_array_equal(res.joints_out_of_range[n], one.joints_out_of_range)
            assert bool(res.within_limits[n]) == bool(one.within_limits)
            scale = np.max(np.abs(one.tau))
            for b in BODIES:
                for c in CAUSES:
                    np.testing.assert_allclose(res.tau_parts[b][c][n], one.tau_parts[b][c],
                                               rtol=1e-12, atol=1e-12 * scale)
                    np.testing.assert_allclose(res.power_parts[b][c][n], one.power_parts[b][c],
                                               rtol=1e-12,
                                               atol=1e-12 * np.max(np.abs(one.power)))
            for key in ('acceleration', 'velocity'):
                np.testing.assert_allclose(res.qdd_parts[key][n], one.qdd_parts[key],
                                           rtol=1e-12, atol=1e-14)
            for key in ('jerk', 'acceleration', 'velocity'):
                np.testing.assert_allclose(res.qddd_parts[key][n], one.qddd_parts[key],
                                           rtol=1e-12, atol=1e-13)
            np.testing.assert_allclose(masses[n], mdl.inertia_matrix(row), rtol=1e-12,
                                       atol=1e-15)
        lean = mdl.solve_batch(batch, parts=False)
        np.testing.assert_allclose(lean.tau, res.tau, rtol=1e-11,
                                   atol=1e-12 * np.max(np.abs(res.tau)))


def test_quaternion_is_normalised_before_use(model, skew_model, rng, helpers):
    """Check that a quaternion off unit length (within tolerance) solves as its unit one."""
    for mdl in (model, skew_model):
        z, quat, xd, xdd, xddd, force, moment = random_state(rng, helpers)
        unit = mdl.solve(state_at(z, quat, xd, xdd, xddd, force, moment))
        for scale in (1.0 + 0.9e-6, 1.0 - 0.9e-6):
            off = mdl.solve(state_at(z, scale * quat, xd, xdd, xddd, force, moment))
            for name in ('q', 'qd', 'qdd', 'qddd', 'tau'):
                np.testing.assert_allclose(getattr(off, name), getattr(unit, name), rtol=1e-12,
                                           atol=1e-12 * np.max(np.abs(getattr(unit, name))),
                                           err_msg=name)
