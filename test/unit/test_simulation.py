"""
The closed-loop simulation (doc/model.md §9): plant, drives, loop, against independent checks.

Energies come from the conftest ``Reference`` (body positions from doc/model.md,
velocities by finite differences of positions), not from the core.
"""

import math

import numpy as np
import pytest
from upspru_dynamics import PlatformState, RobotModel
from upspru_dynamics.core.parameters import parameters_from_dict
from upspru_dynamics.core.simulation import (
    KD, KP, Plant, PlantDiverged, PlantIndex, ServoDrives, ServoLoop, simulate)
from upspru_dynamics.core.trajectory import euler_to_quaternion, reference_example


def _model(helpers, gravity=None, platform_mass_factor=1.0):
    data = helpers.robot_dict()
    if gravity is not None:
        data['gravity'] = gravity
    data['platform']['mass'] *= platform_mass_factor
    return RobotModel(parameters_from_dict(data))


def _energy(helpers, model, y):
    """T + V of plant state y by the Reference: poses along the state's own twist."""
    ref = helpers.Reference(model.parameters)
    z, quat = y[PlantIndex.Z], np.array(y[PlantIndex.QUAT])
    vz, omega = y[PlantIndex.VZ], np.array(y[PlantIndex.OMEGA])

    def pose(tau):
        return z + vz * tau, helpers.quat_mul(helpers.rot_vec_quat(omega * tau), quat)

    return ref.energy(pose, 0.0), ref.potential(z, quat)


def _start(**rates):
    quat = euler_to_quaternion(math.radians(-5), math.radians(5), math.radians(10))
    return PlatformState(position=(0, 0, 0.42), orientation=quat, **rates)


def test_free_motion_keeps_kinetic_energy(helpers):
    """No gravity, no torque: T stays constant to 1e-9 over 1 s; quaternion unit."""
    model = _model(helpers, gravity=0.0)
    plant = Plant(model, _start(linear_velocity=(0, 0, 0.04),
                                angular_velocity=(0.3, -0.2, 0.4)))
    e0, _ = _energy(helpers, model, plant.y)
    moved = []
    for k in range(10):
        for _ in range(100):
            plant.advance((0.0, 0.0, 0.0, 0.0), 1e-3)
            assert abs(math.sqrt(sum(x * x for x in plant.y[PlantIndex.QUAT])) - 1.0) <= 4e-16
        moved.append(plant.y[PlantIndex.Z])
        energy, _ = _energy(helpers, model, plant.y)
        assert abs(energy - e0) <= 1e-9 * e0
    assert abs(moved[-1] - 0.42) > 0.01        # the platform did move


def test_falling_platform_energy_balance(helpers, model):
    """Gravity, zero drive torque: T + V constant (doc/model.md §7, P = 0) while V drops."""
    plant = Plant(model, _start())
    e0, v0 = _energy(helpers, model, plant.y)
    for _ in range(10):
        for _ in range(10):
            plant.advance((0.0, 0.0, 0.0, 0.0), 1e-3)
        energy, v = _energy(helpers, model, plant.y)
        assert abs(energy - e0) <= 1e-9 * abs(v - v0) + 1e-12
    assert plant.y[PlantIndex.Z] < 0.42 - 0.02 and v0 - v > 0.5     # fell by > 2 cm, lost > 0.5 J


@pytest.fixture(scope='module')
def reference():
    return reference_example().sample(1000)


@pytest.fixture(scope='module')
def exact_pd(model, reference):
    """Run the reference example on the model's own plant, drives as PD alone (read only)."""
    t, states = reference
    return simulate(model, t, states, feedforward=False)


def test_feedforward_tracks_exact_and_heavier_plant(helpers, model, reference, exact_pd):
    t, states = reference
    exact_ff = simulate(model, t, states)
    assert exact_ff.rms_error.max() <= 1e-6
    assert np.all(exact_pd.rms_error >= 1000 * exact_ff.rms_error)
    heavy = _model(helpers, platform_mass_factor=1.2)
    heavy_ff = simulate(model, t, states, plant_model=heavy)
    heavy_pd = simulate(model, t, states, plant_model=heavy, feedforward=False)
    assert np.all(heavy_pd.rms_error >= 3 * heavy_ff.rms_error)
    # the records: q_ref is the controller's, error = q - q_ref, tau_ff zero without ff
    sol = model.solve_batch(states, parts=False)
    assert np.array_equal(exact_ff.q_ref, sol.q) and np.array_equal(exact_ff.tau_ff, sol.tau)
    assert np.all(exact_pd.tau_ff == 0.0)
    assert np.array_equal(exact_ff.error, exact_ff.q - exact_ff.q_ref)
    assert np.abs(np.linalg.norm(exact_pd.plant[:, PlantIndex.QUAT], axis=1) - 1).max() <= 4e-16


def test_integrator_error_against_a_twice_finer_run(model, reference, exact_pd):
    # RK4 is 4th order: the half step leaves 1/16 of the error, so the difference is 15/16
    # of the 1 ms run's own error (plant state: 2.0e-11 here, 2.1e-11 from a 10x finer run)
    t, states = reference
    coarse = exact_pd                         # the default step, 1 ms
    fine = simulate(model, t, states, feedforward=False, max_step=5e-4)
    assert np.abs(coarse.q - fine.q).max() <= 1e-9
    assert np.abs(coarse.plant - fine.plant).max() <= 1e-9


def test_unstable_gains_are_reported_as_diverged(model, reference):
    t, states = reference
    with pytest.raises(PlantDiverged, match=r'diverged at t = [0-9.e-]+ s'):
        simulate(model, t, states, kp=1.0, kd=0.02, torque_limit=100.0)
    # with the default 1 N m limit the same gains chatter in saturation, bounded
    chatter = simulate(model, t[:1000], states[:1000], kp=1.0, kd=0.02)
    assert chatter.saturated.mean() > 0.5


def test_servo_loop_time_rule(model):
    """Torque held between commands; stamps backwards refused; a gap over max_gap restarts."""
    start = _start()
    drives = ServoDrives(model.transmission, KP, KD, torque_limit=0.05)
    loop = ServoLoop(Plant(model, start), drives, max_gap=0.5)
    q0, _ = Plant(model, start).joints()
    q_cmd = [q0[0] + 0.0005, q0[1], q0[2], q0[3]]
    loop.command(1.0, q_cmd, [0.0] * 4, [0.0] * 4)
    held = list(loop.torque)
    assert held[0] == pytest.approx(KP * model.transmission * 0.0005)
    twin = Plant(model, start)
    loop.command(1.003, q_cmd, [0.0] * 4, [0.0] * 4)
    twin.advance(held, 1.003 - 1.0)
    assert loop.plant.y == twin.y
    with pytest.raises(ValueError, match='before the plant time'):
        loop.command(1.002, q_cmd, [0.0] * 4, [0.0] * 4)
    with pytest.raises(ValueError, match='non-finite position'):
        loop.command(1.004, [math.nan] * 4, [0.0] * 4, [0.0] * 4)
    with pytest.raises(ValueError, match='effort has 3 values'):
        loop.command(1.004, q_cmd, [0.0] * 4, [0.0] * 3)
    y = list(loop.plant.y)
    loop.command(2.0, q_cmd, [0.0] * 4, [0.0] * 4)          # gap 0.997 s > max_gap
    assert loop.plant.y == y and loop.restarts == 1 and loop.time == 2.0
    _, saturated = drives.torque([1.0] * 4, [0.0] * 4, [0.0] * 4, [0.0] * 4, [0.0] * 4)
    assert saturated == [True] * 4
    tau, _ = drives.torque([1.0] * 4, [0.0] * 4, [0.0] * 4, [0.0] * 4, [0.0] * 4)
    assert tau == [0.05] * 4


def test_servo_loop_counts_holds_over_max_hold(model):
    """An interval over max_hold is integrated (the time rule) but counted: commands missing."""
    start = _start()
    loop = ServoLoop(Plant(model, start), ServoDrives(model.transmission), max_gap=0.5,
                     max_hold=1.5e-3)
    q0, _ = Plant(model, start).joints()
    zero = [0.0] * 4
    for t in (1.0, 1.001, 1.002):
        loop.command(t, q0, zero, zero)
    assert loop.gaps == 0 and loop.hold == pytest.approx(1e-3)
    y = list(loop.plant.y)
    loop.command(1.012, q0, zero, zero)                      # 9 commands missing
    assert loop.gaps == 1 and loop.hold == pytest.approx(0.010) and loop.plant.y != y
    assert loop.longest_hold == pytest.approx(0.010) and loop.restarts == 0
    loop.command(2.0, q0, zero, zero)                        # over max_gap: a restart
    assert loop.gaps == 1 and loop.restarts == 1 and loop.hold == 0.0
    with pytest.raises(ValueError, match='max_hold must be > 0'):
        ServoLoop(Plant(model, start), ServoDrives(model.transmission), max_hold=0.0)


def test_bad_arguments(model):
    with pytest.raises(ValueError, match='max_step must be a positive'):
        Plant(model, _start(), max_step=0.0)
    with pytest.raises(ValueError, match='drive gain kp'):
        ServoDrives(model.transmission, kp=-1.0)
    with pytest.raises(ValueError, match='torque_limit'):
        ServoDrives(model.transmission, torque_limit=math.inf)
    bad = _start()
    bad.position = (0.01, 0.0, 0.42)
    with pytest.raises(ValueError, match=r'position\[x\]'):
        Plant(model, bad)


def test_a_stage_at_a_zero_quaternion_is_diverged_not_an_error(model):
    """A wild state (found by bench/fuzz_plant.py) whose RK4 stage has a zero quaternion."""
    plant = Plant(model, reference_example()(np.array([0.0]))[0])
    plant.y = [-1.349873228677742, -0.29941242905142407, -0.9347539050212575,
               -0.18877787273193605, -0.030826111396683266, -87.6641564618182,
               872.2642411024088, 239.65633166302533, 2525.6453412308897]
    with pytest.raises(PlantDiverged, match='left the physical states'):
        plant.advance([1.0, -1.0, -1.0, -1.0], 0.026482330999897385)
