"""
The loop's time rule (``ServoLoop``, ``simulate``) against our own loop, with changing commands.

On a command stamped t the plant integrates from its time to t under the
torque the drives took at the previous command (held), then the drives
compute the new torque from the new command and the plant's q, qd at t.
Our loop here does the same from its own parts: RK4 of
``model.forward_dynamics`` (its own step size), q and qd from the conftest
``Reference`` (inverse kinematics, Jacobian), and the drive law written out,
tau = clamp(tau_ff + kp G (q_cmd - q) + kd G (qd_cmd - qd), +-limit).
Every command differs from the one before, so a loop integrating an
interval under the new command's torque is seen.
"""

import math

from devkit import reference_loop
import numpy as np
import pytest
from upspru_dynamics import PlatformState
from upspru_dynamics.core.simulation import KD, KP, Plant, ServoDrives, ServoLoop, simulate
from upspru_dynamics.core.trajectory import reference_example

LIMIT = 1.0


class OurLoop:
    """The time rule as doc/interface.md states it, on our integrator and the Reference."""

    def __init__(self, helpers, model, y, kp=KP, kd=KD, limit=LIMIT):
        self.model, self.y = model, np.array(y, dtype=float)
        self.ref = helpers.Reference(model.parameters)
        self.kp, self.kd, self.limit = kp, kd, limit
        self.time = None
        self.torque = np.zeros(4)

    def joints(self, y):
        """(q, qd) of plant state y by the Reference."""
        z, quat = y[reference_loop.Z], y[reference_loop.QUAT]
        return self.ref.ik(z, quat), self.ref.jacobian(z, quat) @ np.concatenate(
            [[y[reference_loop.VZ]], y[reference_loop.OMEGA]])

    def law(self, q_cmd, qd_cmd, tau_ff, q, qd):
        """Return the drive law's torque, written out from doc/interface.md."""
        g = self.ref.G
        raw = (np.asarray(tau_ff) + self.kp * g * (np.asarray(q_cmd) - q)
               + self.kd * g * (np.asarray(qd_cmd) - qd))
        return np.clip(raw, -self.limit, self.limit)

    def command(self, t, q_cmd, qd_cmd, tau_ff, held=True):
        """Serve one command; ``held=False`` is the wrong rule (the new command's torque)."""
        if self.time is not None:
            if held:
                tau = self.torque
            else:
                q, qd = self.joints(self.y)
                tau = self.law(q_cmd, qd_cmd, tau_ff, q, qd)
            self.y = reference_loop.integrate(self.model, self.y, tau, t - self.time)
        self.time = t
        q, qd = self.joints(self.y)
        self.torque = self.law(q_cmd, qd_cmd, tau_ff, q, qd)
        return q, qd, self.torque


def _start(helpers):
    """Return the start: at rest, z = 0.42 m, roll -5, pitch 5, yaw 10 deg."""
    quat = helpers.euler_quat(math.radians(-5), math.radians(5), math.radians(10))
    return PlatformState(position=(0, 0, 0.42), orientation=quat)


def _commands(model, start, q0):
    """Six different commands at uneven stamps (1 ms, 2 ms, 0.7 ms, ... apart)."""
    tau_g = model.solve(start).tau
    rows = [
        (1.0, (5e-4, 0.0, 0.0, 0.0), (0.0, 0.0, 0.0, 0.0), (0.0, 0.0, 0.0, 0.0)),
        (1.002, (-3e-4, 2e-4, -1e-4, 3e-4), (0.01, 0.0, -0.01, 0.005), (0.03, -0.02, 0.01, 0.0)),
        (1.003, (8e-4, -2e-4, 2e-4, 0.0), (0.0, 0.02, 0.0, 0.0), (-0.04, 0.0, 0.02, -0.01)),
        (1.0037, (0.0, 4e-4, 3e-4, -3e-4), (-0.02, 0.0, 0.0, 0.01), (0.0, 0.015, -0.03, 0.02)),
        (1.0052, (2e-4, 0.0, -4e-4, 1e-4), (0.0, -0.01, 0.0, 0.0), (0.05, -0.01, 0.0, 0.0)),
        (1.0081, (-2e-4, -1e-4, 0.0, 2e-4), (0.0, 0.0, 0.0, 0.0), (0.0, 0.0, 0.0, 0.0)),
    ]
    return [(t, list(np.asarray(q0) + dq), list(qd), list(tau_g + np.asarray(dff)))
            for t, dq, qd, dff in rows]


def test_servo_loop_holds_the_previous_torque_over_each_interval(helpers, model):
    """Six different commands: q, qd, tau and the plant state as our loop, to 1e-10."""
    start = _start(helpers)
    y0 = np.concatenate([[0.42], start.orientation, [0.0, 0.0, 0.0, 0.0]])
    ours = OurLoop(helpers, model, y0)
    wrong = OurLoop(helpers, model, y0)
    q0, _ = ours.joints(y0)
    loop = ServoLoop(Plant(model, start), ServoDrives(model.transmission, KP, KD, LIMIT))
    worst_wrong = 0.0
    for t, q_cmd, qd_cmd, tau_ff in _commands(model, start, q0):
        q, qd, tau = loop.command(t, q_cmd, qd_cmd, tau_ff)
        my_q, my_qd, my_tau = ours.command(t, q_cmd, qd_cmd, tau_ff)
        bad_q, _, _ = wrong.command(t, q_cmd, qd_cmd, tau_ff, held=False)
        assert np.abs(np.asarray(q) - my_q).max() <= 1e-10, (t, np.asarray(q) - my_q)
        assert np.abs(np.asarray(qd) - my_qd).max() <= 1e-9, (t, np.asarray(qd) - my_qd)
        assert np.abs(np.asarray(tau) - my_tau).max() <= 1e-9, (t, np.asarray(tau) - my_tau)
        assert np.abs(np.asarray(loop.plant.y) - ours.y).max() <= 1e-10
        assert loop.time == t
        worst_wrong = max(worst_wrong, float(np.abs(bad_q - my_q).max()))
    assert np.abs(ours.torque).max() < LIMIT                # no saturation hides anything
    assert worst_wrong > 1e-7                                # the rule is observable here


def test_first_command_does_not_integrate_and_takes_the_torque_at_the_start(helpers, model):
    """The first command starts the clock: state unchanged, torque from the start's q, qd."""
    start = _start(helpers)
    loop = ServoLoop(Plant(model, start), ServoDrives(model.transmission, KP, KD, LIMIT))
    y0 = list(loop.plant.y)
    ours = OurLoop(helpers, model, y0)
    q0, _ = ours.joints(np.asarray(y0))
    t, q_cmd, qd_cmd, tau_ff = _commands(model, start, q0)[1]
    _, _, tau = loop.command(5.0, q_cmd, qd_cmd, tau_ff)
    assert loop.plant.y == y0
    _, _, my_tau = ours.command(5.0, q_cmd, qd_cmd, tau_ff)
    assert np.abs(np.asarray(tau) - my_tau).max() <= 1e-12


def test_simulate_follows_the_time_rule_on_uneven_rows(helpers, model):
    """Simulate reference-example rows at uneven times: q and plant state as our loop."""
    dt = np.array([0.0, 1e-3, 2e-3, 0.6e-3, 1.4e-3, 1e-3, 2.5e-3, 0.8e-3, 1e-3, 1.7e-3])
    t = np.cumsum(dt) + 0.3                   # moving part of the example
    states = reference_example()(t)
    out = simulate(model, t, states)
    sol = model.solve_batch(states, parts=False)
    first = states[0]
    y0 = np.concatenate([[first.position[2]], first.orientation, [first.linear_velocity[2]],
                         first.angular_velocity])
    ours = OurLoop(helpers, model, y0)
    wrong = OurLoop(helpers, model, y0)
    worst_wrong = 0.0
    for k, tk in enumerate(t.tolist()):
        my_q, _, my_tau = ours.command(tk, sol.q[k], sol.qd[k], sol.tau[k])
        bad_q, _, _ = wrong.command(tk, sol.q[k], sol.qd[k], sol.tau[k], held=False)
        assert np.abs(out.q[k] - my_q).max() <= 1e-10, (k, out.q[k] - my_q)
        assert np.abs(out.tau[k] - my_tau).max() <= 1e-9
        assert np.abs(out.plant[k] - ours.y).max() <= 1e-10
        worst_wrong = max(worst_wrong, float(np.abs(bad_q - my_q).max()))
    assert worst_wrong > 1e-9


@pytest.mark.parametrize('gap', [2e-3, 3.5e-3])
def test_a_long_hold_is_integrated_under_the_previous_torque(helpers, model, gap):
    """Two commands with very different feedforward: the interval under the first's torque."""
    start = _start(helpers)
    loop = ServoLoop(Plant(model, start), ServoDrives(model.transmission, KP, KD, LIMIT))
    ours = OurLoop(helpers, model, list(loop.plant.y))
    q0, _ = ours.joints(np.asarray(loop.plant.y))
    tau_g = model.solve(start).tau
    zero = [0.0] * 4
    first = (list(q0), zero, list(tau_g + [0.05, 0.02, -0.02, 0.01]))
    second = (list(q0), zero, list(tau_g - [0.05, 0.02, -0.02, 0.01]))
    loop.command(2.0, *first)
    ours.command(2.0, *first)
    q, _, _ = loop.command(2.0 + gap, *second)
    my_q, _, _ = ours.command(2.0 + gap, *second)
    assert np.abs(np.asarray(q) - my_q).max() <= 1e-10
    assert q[0] > q0[0] + 1e-6                  # lifted by the first command's extra torque
