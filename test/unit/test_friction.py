"""
Actuator friction: tau_f = F_c tanh(G qd / w_s) + F_v G qd on each motor, in every result.

References: the friction law typed in here from doc/model.md, the actuator
rates from the conftest ``Reference`` (J of doc/model.md), the kinetic energy
from the model's inertia matrix (T = 1/2 xd^T G J^T M xd), and a robot YAML
without friction. No saved outputs.
"""

import math

import numpy as np
import pytest
from upspru_dynamics import PlatformState, RobotModel
from upspru_dynamics.analysis.analyze import result_matrix
from upspru_dynamics.analysis.columns import RESULT
from upspru_dynamics.core.parameters import parameters_from_dict
from upspru_dynamics.core.simulation import Plant, simulate
from upspru_dynamics.core.trajectory import reference_example

COULOMB = [0.004, 0.003, 0.005, 0.0035]
VISCOUS = [1.0e-5, 1.2e-5, 0.8e-5, 1.1e-5]


def with_friction(data, coulomb=COULOMB, viscous=VISCOUS, smoothing=None):
    """Return ``data`` (a robot dict) with ``actuator.friction`` set."""
    friction = {'coulomb': coulomb, 'viscous': viscous}
    if smoothing is not None:
        friction['smoothing'] = smoothing
    data['actuator']['friction'] = friction
    return data


def model_of(data, source='test'):
    """Return the RobotModel of a robot dict."""
    return RobotModel(parameters_from_dict(data, source=source))


def expected_friction(qd, gear, coulomb, viscous, smoothing=1.0):
    """Return the friction law of doc/model.md at actuator rates qd [m/s]."""
    speed = gear * np.asarray(qd)
    return np.asarray(coulomb) * np.tanh(speed / smoothing) + np.asarray(viscous) * speed


def generic_states(rng, helpers, n):
    """Return n generic states (yaw 12-35 deg either sign, random twist and acceleration)."""
    quat = np.array([helpers.euler_quat(*rng.uniform(-0.15, 0.15, 2),
                                        math.radians(rng.uniform(12, 35)) * rng.choice([-1, 1]))
                     for _ in range(n)])
    z = rng.uniform(0.42, 0.5, n)
    zero = np.zeros(n)
    return PlatformState(
        position=np.column_stack([zero, zero, z]), orientation=quat,
        linear_velocity=np.column_stack([zero, zero, rng.normal(0, 0.1, n)]),
        angular_velocity=rng.normal(0, 0.5, (n, 3)),
        linear_acceleration=np.column_stack([zero, zero, rng.normal(0, 1, n)]),
        angular_acceleration=rng.normal(0, 3, (n, 3)))


@pytest.fixture(scope='module')
def rough(helpers):
    """Return the default robot with friction (smoothing 0.8 rad/s) and the same without."""
    data = helpers.robot_dict()
    return model_of(with_friction(helpers.robot_dict(), smoothing=0.8)), model_of(data)


def test_yaml_forms(helpers):
    """Check a number applies to all four, lists per actuator, absent means zero and 1 rad/s."""
    p = model_of(with_friction(helpers.robot_dict(), coulomb=0.002, viscous=VISCOUS)).parameters
    assert p.friction.coulomb.tolist() == [0.002] * 4
    assert p.friction.viscous.tolist() == VISCOUS
    assert p.friction.smoothing == 1.0 and p.friction.present
    bare = model_of(helpers.robot_dict()).parameters
    assert bare.friction.coulomb.tolist() == [0.0] * 4 and not bare.friction.present
    zeros = model_of(with_friction(helpers.robot_dict(), 0, [0.0] * 4, 2.0)).parameters
    assert not zeros.friction.present


def test_solve_adds_the_friction_law(rough, rng, helpers):
    """Check tau = rigid + friction law, parts rigid only, force rigid, power with friction."""
    model, bare = rough
    ref = helpers.Reference(model.parameters)
    gear = model.transmission
    states = generic_states(rng, helpers, 12)
    for k in range(12):
        state = states[k]
        sol, rigid = model.solve(state), bare.solve(state)
        qd = ref.jacobian(state.position[2], state.orientation) @ np.concatenate(
            [state.linear_velocity[2:], state.angular_velocity])
        law = expected_friction(qd, gear, COULOMB, VISCOUS, 0.8)
        np.testing.assert_allclose(sol.tau_friction, law, rtol=1e-12, atol=1e-18)
        np.testing.assert_allclose(sol.tau, rigid.tau + law, rtol=1e-13, atol=1e-16)
        parts = sum(sol.tau_parts[b][c] for b in sol.tau_parts for c in sol.tau_parts[b])
        np.testing.assert_allclose(parts + sol.tau_friction, sol.tau, rtol=1e-12, atol=1e-16)
        for body in rigid.tau_parts:
            for cause in rigid.tau_parts[body]:
                assert np.array_equal(sol.tau_parts[body][cause], rigid.tau_parts[body][cause])
        np.testing.assert_allclose(sol.force, rigid.force, rtol=1e-9, atol=1e-12)
        np.testing.assert_allclose(sol.power, sol.tau * gear * qd, rtol=1e-12, atol=1e-16)
        dissipated = sol.power - sum(sol.power_parts[b][c] for b in sol.power_parts
                                     for c in sol.power_parts[b])
        np.testing.assert_allclose(dissipated, law * gear * qd, rtol=1e-9, atol=1e-15)
        assert np.all(dissipated >= -1e-15)
        totals = model.solve(state, parts=False)
        np.testing.assert_allclose(totals.tau, sol.tau, rtol=1e-13, atol=1e-16)
        assert np.array_equal(totals.tau_friction, sol.tau_friction)


def test_batch_matches_one_state(rough, rng, helpers):
    """Check solve_batch gives each row's solve, friction included (both with parts or not)."""
    model, _ = rough
    states = generic_states(rng, helpers, 40)
    for parts in (True, False):
        batch = model.solve_batch(states, parts=parts)
        for k in (0, 17, 39):
            one = model.solve(states[k], parts=parts)
            np.testing.assert_allclose(batch.tau[k], one.tau, rtol=1e-13, atol=1e-17)
            np.testing.assert_allclose(batch.tau_friction[k], one.tau_friction, rtol=1e-13,
                                       atol=1e-18)
            np.testing.assert_allclose(batch.force[k], one.force, rtol=1e-12, atol=1e-14)
        reused = model.solve_batch(states, parts=parts, out=batch)
        np.testing.assert_allclose(reused.force, model.transmission
                                   * (reused.tau - reused.tau_friction), rtol=1e-15)


def test_without_friction_everything_is_bit_identical(helpers, rng):
    """Check a YAML with zero friction and one without give identical bits everywhere."""
    for make in (helpers.robot_dict, helpers.skew_robot_dict):
        bare = model_of(make())
        zero = model_of(with_friction(make(), 0.0, [0, 0, 0, 0], 3.0))
        states = generic_states(rng, helpers, 30)
        for parts in (True, False):
            a, b = bare.solve_batch(states, parts=parts), zero.solve_batch(states, parts=parts)
            assert np.array_equal(a.flat, b.flat)
            assert not a.tau_friction.any()
            for k in (0, 29):
                assert np.array_equal(bare.solve(states[k], parts=parts).flat,
                                      zero.solve(states[k], parts=parts).flat)
        tau = bare.solve_batch(states).tau * 1.3
        assert np.array_equal(bare.forward_dynamics(states, tau).data,
                              zero.forward_dynamics(states, tau).data)
        assert np.array_equal(bare.inertia_matrix(states), zero.inertia_matrix(states))
    motion = reference_example()
    t, states = motion.sample(200.0)
    bare, zero = RobotModel.default(), model_of(with_friction(helpers.robot_dict(), 0.0, 0.0))
    assert np.array_equal(simulate(bare, t, states).matrix(), simulate(zero, t, states).matrix())


def test_forward_dynamics_inverts_solve(rough, rng, helpers):
    """Check solve(forward_dynamics(s, tau)).tau == tau with friction (one state and batch)."""
    model, bare = rough
    states = generic_states(rng, helpers, 20)
    tau = bare.solve_batch(states).tau * rng.uniform(0.5, 1.5, (20, 4)) \
        + rng.normal(0.0, 0.004, (20, 4))
    moved = model.forward_dynamics(states, tau)
    back = model.solve_batch(moved).tau
    np.testing.assert_allclose(back, tau, rtol=1e-9, atol=1e-9 * np.abs(tau).max())
    for k in (0, 11):
        one = model.forward_dynamics(states[k], tau[k])
        np.testing.assert_allclose(model.solve(one).tau, tau[k], rtol=1e-9,
                                   atol=1e-9 * np.abs(tau[k]).max())
        # the friction changes the acceleration: the bare robot's is another
        assert not np.allclose(bare.forward_dynamics(states[k], tau[k]).angular_acceleration,
                               one.angular_acceleration, rtol=1e-6)


def kinetic_energy(model, state):
    """T = 1/2 xd^T G J^T M xd [J], M the model's inertia matrix, J its Jacobian."""
    xd = np.concatenate([state.linear_velocity[2:], state.angular_velocity])
    jac = model.solve(state, parts=True).jacobian
    return 0.5 * model.transmission * xd @ jac.T @ model.inertia_matrix(state) @ xd


def test_coasting_plant_loses_exactly_the_friction_work(helpers):
    """Check, with no gravity and zero torque, T(0) - T(t) == integral of sum tau_f G qd dt."""
    data = with_friction(helpers.robot_dict(), smoothing=2.0)
    data['gravity'] = 0.0
    model = model_of(data)
    start = PlatformState(position=(0, 0, 0.45),
                          orientation=helpers.euler_quat(0.04, -0.03, math.radians(20)),
                          linear_velocity=(0, 0, 0.05), angular_velocity=(0.3, -0.2, 0.4))
    step, samples = 5e-5, 400
    plant = Plant(model, start, max_step=step)
    gear = model.transmission
    power = []
    for k in range(samples + 1):
        if k:
            plant.advance([0.0] * 4, step)
        _, qd = plant.joints()
        power.append(expected_friction(qd, gear, COULOMB, VISCOUS, 2.0) @ (gear * np.array(qd)))
    power = np.array(power)
    work = step / 3.0 * (power[0] + power[-1] + 4.0 * power[1:-1:2].sum()
                         + 2.0 * power[2:-1:2].sum())                       # Simpson
    drop = kinetic_energy(model, start) - kinetic_energy(model, plant.state)
    assert work > 0.05 * kinetic_energy(model, start)          # a real loss, not round-off
    assert drop == pytest.approx(work, rel=1e-8)
    # the same coast without friction keeps T
    free = Plant(model_of(helpers.robot_dict() | {'gravity': 0.0}), start, max_step=step)
    free.advance([0.0] * 4, step * samples)
    assert kinetic_energy(model, free.state) == pytest.approx(kinetic_energy(model, start),
                                                              rel=1e-8)


def test_plant_with_friction_is_stable_at_1khz(helpers):
    """Check the closed loop at 1 kHz on the example 'true' robot: bounded, and friction felt."""
    true = RobotModel.from_yaml(helpers.ROBOT_YAML.parent / 'robot.example-true.yaml')
    assert true.parameters.friction.present
    model = RobotModel.default()
    t, states = reference_example().sample(1000.0)
    matched = simulate(true, t, states, plant_model=true)
    unmatched = simulate(model, t, states, plant_model=true)
    assert np.all(np.isfinite(matched.plant)) and np.all(np.isfinite(unmatched.plant))
    assert matched.max_error.max() < 1e-6
    assert unmatched.max_error.max() < 2e-3
    assert np.all(unmatched.rms_error > 20.0 * matched.rms_error)
    # the plant coasting under friction alone at 1 kHz steps comes to rest, without blowing up
    plant = Plant(true, states[2000], max_step=1e-3)
    plant.advance([0.0] * 4, 2.0)
    assert np.all(np.isfinite(plant.y))


def test_result_csv_ends_with_friction(rough, rng, helpers):
    """Check the result CSV's last columns tau_friction0..3 hold sol.tau_friction."""
    model, _ = rough
    assert RESULT[-6:] == ('det_jacobian', 'inverse_condition', 'tau_friction0',
                           'tau_friction1', 'tau_friction2', 'tau_friction3')
    states = generic_states(rng, helpers, 5)
    sol = model.solve_batch(states)
    matrix = result_matrix(np.arange(5.0), sol)
    assert matrix.shape == (5, len(RESULT))
    assert np.array_equal(matrix[:, -4:], sol.tau_friction)
    assert np.array_equal(matrix[:, RESULT.index('tau0')], sol.tau[:, 0])
