"""
The plant and ``simulate`` under an external wrench, against independent computations.

- Statics worked by hand (virtual work): a wrench (f, n) at the platform COM
  c = A0 + R r_c has the power f . v_c + n . w = f_z v_z + w . (n + (R r_c) x f),
  so the motor torques that hold it are tau_ext = -(1/G) J^-T (f_z, n + (R r_c) x f),
  with J from the conftest ``Reference`` (not from the core). A plant under
  gravity torque + tau_ext, loaded with that wrench, must stay at rest.
- A step of the plant against our own RK4 of ``model.forward_dynamics`` with
  the wrench in the state (not the plant's integrator).
- Energy: with zero motor torque and a constant force f, T + V - f . c is
  conserved (energies from the conftest ``Reference``).
- ``simulate`` at rest with a wrench in every row: feedforward holds it.
"""

import math

from devkit import reference_loop
import numpy as np
import pytest
from upspru_dynamics import PlatformState
from upspru_dynamics.core.simulation import Plant, PlantIndex, simulate

Z = 0.45
EULER = (math.radians(-4.0), math.radians(6.0), math.radians(12.0))
FORCE = (3.0, -2.0, 6.0)            # [N] at the platform COM
MOMENT = (0.15, -0.1, 0.05)         # [N m]
#: The rates in the plant state y: v_z and the angular velocity.
RATES = slice(PlantIndex.VZ, PlantIndex.OMEGA.stop)


def _rest(helpers, force=(0.0, 0.0, 0.0), moment=(0.0, 0.0, 0.0), z=Z):
    """Return the platform at rest at height z, loaded with (force, moment)."""
    quat = helpers.euler_quat(*EULER)
    return PlatformState(position=(0.0, 0.0, z), orientation=quat, external_force=force,
                         external_moment=moment)


def _holding_torque(helpers, model, force, moment, z=Z):
    """Gravity torque (core, no wrench) + the wrench's torque by virtual work (by hand)."""
    ref = helpers.Reference(model.parameters)
    quat = helpers.euler_quat(*EULER)
    jac = ref.jacobian(z, quat)
    arm = helpers.quat_to_rot(quat) @ np.asarray(model.parameters.platform_com, dtype=float)
    generalized = np.concatenate([[force[2]], np.asarray(moment) + np.cross(arm, force)])
    tau_ext = -np.linalg.solve(jac.T, generalized) / ref.G
    tau_gravity = model.solve(_rest(helpers, z=z)).tau
    return tau_gravity + tau_ext, tau_ext


# ----------------------------------------------------------------------------- statics
@pytest.mark.parametrize('which', ['model', 'offset_model'])
def test_hand_statics_torque_holds_the_wrench(helpers, request, which):
    """Gravity + virtual-work torque of the wrench: the loaded plant stays at rest."""
    model = request.getfixturevalue(which)
    tau, tau_ext = _holding_torque(helpers, model, FORCE, MOMENT)
    assert np.abs(tau_ext).max() > 1e-3                    # the wrench matters
    # the inverse dynamics agrees with the hand-worked statics
    loaded = model.solve(_rest(helpers, FORCE, MOMENT))
    assert np.abs(loaded.tau - tau).max() <= 1e-9 * np.abs(tau).max()
    start = reference_loop.plant_vector(_rest(helpers))
    for plant in (Plant(model, _rest(helpers, FORCE, MOMENT)), Plant(model, _rest(helpers))):
        if plant.wrench is None:
            plant.set_wrench(FORCE, MOMENT)
        for _ in range(5):
            plant.advance(list(tau), 0.01)
        y = np.asarray(plant.y)
        assert np.abs(y[PlantIndex.POSE] - start[PlantIndex.POSE]).max() <= 1e-10, y - start
        assert np.abs(y[RATES]).max() <= 1e-9, y[RATES]


def test_hand_statics_vertical_force_only_moves_the_central_motor(helpers, model):
    """r_c = 0: an upward force F at A0 is held by tau0 - F/G alone (outer torques unchanged)."""
    force = (0.0, 0.0, 12.0)
    tau_gravity = model.solve(_rest(helpers)).tau
    tau = tau_gravity - np.array([force[2] / model.transmission, 0.0, 0.0, 0.0])
    plant = Plant(model, _rest(helpers))
    plant.set_wrench(force, (0.0, 0.0, 0.0))
    plant.advance(list(tau), 0.05)
    assert abs(plant.y[PlantIndex.Z] - Z) <= 1e-10 and abs(plant.y[PlantIndex.VZ]) <= 1e-9
    # and without the force the same torque lifts the platform: the force is what holds it
    free = Plant(model, _rest(helpers))
    free.advance(list(tau), 0.05)
    assert free.y[PlantIndex.Z] < Z - 1e-4


# ----------------------------------------------------------------------------- dynamics
def _moving(helpers, force=(0.0, 0.0, 0.0), moment=(0.0, 0.0, 0.0)):
    """Return a moving state (v_z, w off zero) with the wrench."""
    return PlatformState(position=(0.0, 0.0, 0.43), orientation=helpers.euler_quat(*EULER),
                         linear_velocity=(0.0, 0.0, 0.03), angular_velocity=(0.2, -0.1, 0.3),
                         external_force=force, external_moment=moment)


@pytest.mark.parametrize('which', ['model', 'offset_model'])
def test_plant_under_wrench_matches_our_rk4(helpers, request, which):
    """A wrench given in the state or by set_wrench: 10 ms as our RK4 of forward_dynamics."""
    model = request.getfixturevalue(which)
    force, moment = (4.0, -3.0, 10.0), (0.3, -0.2, 0.1)
    tau = model.solve(_rest(helpers, z=0.43)).tau + np.array([0.02, -0.01, 0.015, 0.005])
    start = reference_loop.plant_vector(_moving(helpers))
    ours = reference_loop.integrate(model, start, tau, 0.01, steps=20, force=force,
                                    moment=moment)
    unloaded = reference_loop.integrate(model, start, tau, 0.01, steps=20)
    assert np.abs(ours - unloaded)[[reference_loop.Z, reference_loop.VZ]].max() > 1e-4
    by_state = Plant(model, _moving(helpers, force, moment))
    by_state.advance(list(tau), 0.01)
    by_call = Plant(model, _moving(helpers))
    by_call.set_wrench(force, moment)
    by_call.advance(list(tau), 0.01)
    for plant in (by_state, by_call):
        assert np.abs(np.asarray(plant.y) - ours).max() <= 1e-9
    # the wrench removed again: the unloaded motion
    cleared = Plant(model, _moving(helpers, force, moment))
    cleared.set_wrench((0.0, 0.0, 0.0), (0.0, 0.0, 0.0))
    cleared.advance(list(tau), 0.01)
    assert np.abs(np.asarray(cleared.y) - unloaded).max() <= 1e-9


def test_energy_balance_of_a_constant_force(helpers, offset_model):
    """Zero torque, constant force f at the COM: T + V - f . c constant (Reference energies)."""
    model = offset_model
    ref = helpers.Reference(model.parameters)
    force = (5.0, -4.0, 15.0)

    def energy(y):
        y = np.asarray(y)
        z, quat = y[reference_loop.Z], y[reference_loop.QUAT]
        vz, omega = y[reference_loop.VZ], y[reference_loop.OMEGA]

        def pose(tau):
            return z + vz * tau, helpers.quat_mul(helpers.rot_vec_quat(omega * tau), quat)

        com = ref.bodies(z, quat)['platform_com']
        return ref.energy(pose, 0.0) - np.dot(force, com), ref.potential(z, quat)

    plant = Plant(model, _moving(helpers, force=force))
    e0, v0 = energy(plant.y)
    for _ in range(8):
        plant.advance((0.0, 0.0, 0.0, 0.0), 0.01)
        e, v = energy(plant.y)
        assert abs(e - e0) <= 1e-9 * abs(v - v0) + 1e-10, (e - e0, v - v0)
    assert abs(v - v0) > 0.05                                # it did move


def test_simulate_holds_a_wrench_by_feedforward(helpers, model):
    """Setpoint at rest with a wrench in every row: the plant stays put, error ~ 0."""
    n = 300
    t = np.arange(n) * 1e-3
    one = _rest(helpers, FORCE, MOMENT).data
    states = PlatformState.from_array(np.tile(one, (n, 1)))
    tau, _ = _holding_torque(helpers, model, FORCE, MOMENT)
    out = simulate(model, t, states)
    assert np.abs(out.tau_ff - tau).max() <= 1e-9 * np.abs(tau).max()
    assert np.abs(out.error).max() <= 1e-10, np.abs(out.error).max()
    assert np.abs(out.plant[:, RATES]).max() <= 1e-8
