"""
Forward kinematics and forward dynamics (doc/model.md §9) against independent computations.

FK is checked by the conftest ``Reference`` inverse kinematics and Jacobian
(written from doc/model.md, not from the core); FD by the core's inverse
dynamics ``solve`` (tau round trip) and by the batch-of-solves M of
``inertia_matrix``.
"""

import math

import numpy as np
import pytest
from upspru_dynamics import PlatformState
from upspru_dynamics.core.state import Column
from upspru_dynamics.core.trajectory import euler_to_quaternion, reference_example


def _same_rotation(a, b):
    """Largest component difference of two quaternions up to sign."""
    a, b = np.asarray(a), np.asarray(b)
    return np.minimum(np.abs(a - b).max(-1), np.abs(a + b).max(-1))


def _random_poses(rng, n):
    z = rng.uniform(0.40, 0.52, n)
    roll, pitch = np.radians(rng.uniform(-12, 12, (2, n)))
    yaw = np.radians(rng.uniform(5, 25, n)) * rng.choice([-1, 1], n)
    return z, euler_to_quaternion(roll, pitch, yaw)


def test_fk_round_trip_random_poses(model, ref, rng):
    z, quat = _random_poses(rng, 60)
    for zk, qk in zip(z, quat):
        q = ref.ik(zk, qk)
        # start a few degrees off the true pose
        off = np.radians(rng.uniform(-3, 3, 3))
        x, y, zz, w = qk
        guess = np.array([x + off[0] / 2, y + off[1] / 2, zz + off[2] / 2, w])
        fk = model.forward_kinematics(q, guess=guess)
        assert np.abs(ref.ik(fk.position[2], fk.orientation) - q).max() <= 1e-12
        assert _same_rotation(fk.orientation, qk) <= 1e-9
        assert fk.orientation[3] >= 0.0
        assert abs(np.linalg.norm(fk.orientation) - 1.0) <= 1e-15
        assert np.all(fk.linear_acceleration == 0) and np.all(fk.angular_acceleration == 0)


def test_fk_default_guess_reaches_the_reference_example(model, ref):
    motion = reference_example()
    states = motion(np.linspace(0.0, motion.duration, 9))
    for k in range(9):
        q = ref.ik(states.position[k, 2], states.orientation[k])
        fk = model.forward_kinematics(q)
        assert _same_rotation(fk.orientation, states.orientation[k]) <= 1e-9


def test_fk_twist_reproduces_qd(model, ref, rng):
    z, quat = _random_poses(rng, 20)
    for zk, qk in zip(z, quat):
        twist = rng.normal(size=4) * (0.05, 0.3, 0.3, 0.3)
        jac = ref.jacobian(zk, qk)
        fk = model.forward_kinematics(ref.ik(zk, qk), qd=jac @ twist, guess=qk)
        got = np.concatenate([fk.linear_velocity[2:], fk.angular_velocity])
        assert np.abs(got - twist).max() <= 1e-9 * (1 + np.abs(twist).max())
        assert fk.linear_velocity[0] == fk.linear_velocity[1] == 0.0


def test_fk_batch_follows_the_reference_example(model, ref):
    motion = reference_example()
    t = np.linspace(0.0, motion.duration, 401)
    states = motion(t)
    sol = model.solve_batch(states)
    fk = model.forward_kinematics(sol.q, qd=sol.qd)
    assert fk.batch_size == 401
    assert _same_rotation(fk.orientation, states.orientation).max() <= 1e-9
    assert np.abs(fk.angular_velocity - states.angular_velocity).max() <= 1e-9
    assert np.abs(model.solve_batch(fk).q - sol.q).max() <= 1e-12


def test_fk_small_yaw_motion_keeps_its_branch(model, ref):
    """Yaw dips to 0.3 deg (icond ~1e-3) where the mirror pose nearly gives the same lengths."""
    u = np.linspace(0.0, 1.0, 400)
    yaw = np.radians(0.3 + 9.7 * (2 * u - 1) ** 2)
    roll, pitch = np.radians(5 * np.cos(3 * u)), np.radians(-3 + 4 * u)
    quat = euler_to_quaternion(roll, pitch, yaw)
    z = 0.45 + 0.03 * np.sin(2 * u)
    q = np.array([ref.ik(zk, qk) for zk, qk in zip(z, quat)])
    fk = model.forward_kinematics(q, guess=quat[0])
    assert _same_rotation(fk.orientation, quat).max() <= 1e-9
    # the ambiguity is real: from a guess with the opposite yaw, the same lengths
    # give another orientation (yaw of the other sign)
    k = 200
    mirror_guess = euler_to_quaternion(roll[k], pitch[k], -yaw[k])
    mirror = model.forward_kinematics(q[k], guess=mirror_guess)
    assert np.abs(ref.ik(z[k], mirror.orientation) - q[k]).max() <= 1e-12
    assert mirror.orientation[2] < 0 < quat[k, 2]
    assert _same_rotation(mirror.orientation, quat[k]) > 1e-3


@pytest.mark.parametrize('q, match', [
    ([0.45, 0.4, 0.4], r'q must have shape \(4,\) or \(N, 4\)'),
    ([0.45, float('nan'), 0.4, 0.4], r'q\[1\] is non-finite'),
    ([0.45, 0.4, 0.4, float('inf')], r'q\[3\] is non-finite'),
    ([0.45, 0.1, 0.4, 0.4], r'unreachable lengths: q1 = 0.1 m'),
    ([0.45, 0.4, 0.9, 0.4], r'unreachable lengths: q2 = 0.9 m'),
    # huge finite lengths (a hostile joint state): a ValueError, not an OverflowError
    ([1e308, 0.4, 0.4, 0.4], r'unreachable lengths: q1 = 0.4 m'),
    ([-1e200, 0.4, 0.4, 0.4], r'unreachable lengths: q1 = 0.4 m'),
    ([0.45, 1e308, 0.4, 0.4], r'unreachable lengths: q1 = 1e\+308 m'),
    ('abc', 'not numeric'),
])
def test_fk_bad_input(model, q, match):
    with pytest.raises(ValueError, match=match):
        model.forward_kinematics(q)


def test_fk_bad_batch_row_is_named(model, ref):
    q = np.array([ref.ik(0.45, euler_to_quaternion(0.05, -0.03, 0.2))] * 5)
    q[3, 2] = 0.05
    with pytest.raises(ValueError, match=r'q2 = 0.05 m .*\(row 3\)'):
        model.forward_kinematics(q)
    q[3, 2] = np.nan
    with pytest.raises(ValueError, match=r'q\[2\] is non-finite: nan \(row 3\)'):
        model.forward_kinematics(q)
    q[3, 2] = q[2, 2]
    with pytest.raises(ValueError, match=r'qd must have shape \(5, 4\)'):
        model.forward_kinematics(q, qd=np.zeros(4))
    with pytest.raises(ValueError, match='guess must be a finite non-zero quaternion'):
        model.forward_kinematics(q[0], guess=(0, 0, 0, 0))


def test_fk_no_convergence_and_singular_solution(model, ref, monkeypatch):
    from upspru_dynamics.core import forward
    q = ref.ik(0.45, euler_to_quaternion(0.3, -0.2, -0.4))
    monkeypatch.setattr(forward, 'FK_MAX_ITERATIONS', 2)
    with pytest.raises(ValueError, match='did not converge in 2 iterations'):
        model.forward_kinematics(q)
    monkeypatch.undo()
    # lengths of the home pose (singular: zero tilt, zero yaw) with a strict singular tolerance
    strict = type(model)(model.parameters, singular_tolerance=1e-3)
    with pytest.raises(ValueError, match='singular solution'):
        strict.forward_kinematics(ref.ik(0.45, [0.0, 0.0, 0.0, 1.0]))


# ----------------------------------------------------------------------------- dynamics
def _loaded_states(n):
    motion = reference_example()
    states = motion(np.linspace(0.2, 3.8, n))
    rng = np.random.default_rng(7)
    states.external_force = rng.normal(size=(n, 3)) * 5.0
    states.external_moment = rng.normal(size=(n, 3)) * 0.5
    states.angular_velocity = states.angular_velocity + rng.normal(size=(n, 3)) * 0.5
    return states


@pytest.mark.parametrize('which', ['model', 'offset_model'])
def test_fd_tau_round_trip(which, request):
    model = request.getfixturevalue(which)
    states = _loaded_states(40)
    tau = np.random.default_rng(3).normal(size=(40, 4)) * 0.2
    moved = model.forward_dynamics(states, tau)
    back = model.solve_batch(moved).tau
    assert np.abs(back - tau).max() <= 1e-9 * np.abs(tau).max()
    for k in (0, 17, 39):
        one = model.forward_dynamics(states[k], tau[k])
        assert np.abs(model.solve(one).tau - tau[k]).max() <= 1e-9 * np.abs(tau[k]).max()
        assert np.abs(one.data - moved.data[k]).max() <= 1e-12 * (1 + np.abs(one.data).max())
    # the copy keeps pose, twist and wrench; accelerations replaced, jerks zero
    keep = np.r_[Column.POSE, Column.TWIST, Column.WRENCH]
    assert np.array_equal(moved.data[:, keep], states.data[:, keep])
    assert np.all(moved.data[:, Column.JERK] == 0.0)
    assert np.all(moved.linear_acceleration[:, :2] == 0.0)


def test_fd_matches_the_inertia_matrix(model):
    """Check xdd = M^-1 (tau - h), M from inertia_matrix (four solves), h from solve at xdd = 0."""
    state = _loaded_states(5)[2]
    tau = np.array([0.3, -0.1, 0.05, 0.2])
    rest = state.copy()
    rest.linear_acceleration = 0.0
    rest.angular_acceleration = 0.0
    rest.linear_jerk = 0.0
    rest.angular_jerk = 0.0
    h = model.solve(rest, parts=False).tau
    xdd = np.linalg.solve(model.inertia_matrix(rest), tau - h)
    got = model.forward_dynamics(state, tau)
    assert np.allclose(np.r_[got.linear_acceleration[2], got.angular_acceleration], xdd,
                       rtol=1e-9, atol=1e-12)


def test_fd_bad_input(model):
    state = _loaded_states(3)
    with pytest.raises(ValueError, match=r'tau must have shape \(4,\)'):
        model.forward_dynamics(state[0], np.zeros(3))
    with pytest.raises(ValueError, match=r'tau must have shape \(3, 4\)'):
        model.forward_dynamics(state, np.zeros(4))
    with pytest.raises(ValueError, match=r'tau\[2\] is non-finite: inf \(row 1\)'):
        model.forward_dynamics(state, [[0, 0, 0, 0], [0, 0, math.inf, 0], [0, 0, 0, 0]])
    bad = state.copy()
    bad.position[1, 0] = 0.01
    with pytest.raises(ValueError, match=r'position\[x\] = 0.01 is off zero.*\(row 1\)'):
        model.forward_dynamics(bad, np.zeros((3, 4)))
    one = state[0]
    one.orientation = (0.0, 0.0, 0.5, 0.5)
    with pytest.raises(ValueError, match='not a unit quaternion'):
        model.forward_dynamics(one, np.zeros(4))
    home = PlatformState(position=(0, 0, 0.45), orientation=(0, 0, 0, 1))
    with pytest.raises(ValueError, match='singular'):
        model.forward_dynamics(home, np.zeros(4))


def test_actuator_kinematics_is_what_solve_batch_gives(model):
    """Check q, J, qd, qdd of the kinematics alone: bit for bit solve_batch's."""
    from upspru_dynamics.core.forward import actuator_kinematics
    motion = reference_example()
    states = motion(np.linspace(0.0, motion.duration, 50))
    sol = model.solve_batch(states, parts=False)
    for mine, theirs in zip(actuator_kinematics(model, states),
                            (sol.q, sol.jacobian, sol.qd, sol.qdd)):
        assert np.array_equal(mine, theirs)


def test_moved_states_are_where_the_actuators_are(model):
    """
    Check moved_states against the forward kinematics of q + e (an independent solver).

    The pose is one Newton step from the state's: its error against the
    FK's falls with e squared (a tenth of e: a hundredth of the error); the
    actuator rates are qd + e' and the accelerations qdd + e'' exactly
    (<= 1e-12), at the moved pose.
    """
    from upspru_dynamics.core.forward import forward_kinematics, moved_states
    motion = reference_example()
    states = motion(np.linspace(0.3, motion.duration - 0.3, 30))
    rng = np.random.default_rng(5)
    shape = rng.normal(size=(30, 4))
    rate = rng.normal(size=(30, 4)) * 5e-3
    accel = rng.normal(size=(30, 4)) * 0.05
    sol = model.solve_batch(states, parts=False)
    misses = []
    for scale in (5e-5, 5e-6):
        error = shape * scale
        moved = moved_states(model, states, sol.jacobian, sol.qd, sol.qdd, error, rate, accel)
        at = model.solve_batch(moved, parts=False)
        assert np.abs(at.qdd - (sol.qdd + accel)).max() <= 1e-12
        assert np.abs(at.qd - (sol.qd + rate)).max() <= 1e-12
        pose = [Column.Z, Column.QX, Column.QY, Column.QZ, Column.QW]
        fk = forward_kinematics(model, sol.q + error, guess=states.data[0, pose[1:]])
        misses.append(np.abs(moved.data[:, pose] - fk.data[:, pose]).max())
        assert np.abs(at.q - (sol.q + error)).max() <= 1e3 * scale ** 2
    assert misses[1] <= 0.02 * misses[0], misses
    assert not np.allclose(at.tau, sol.tau)
