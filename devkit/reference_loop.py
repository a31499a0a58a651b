"""
An integrator of our own for the plant's tests: RK4 of ``model.forward_dynamics``.

Written apart from ``core.simulation`` (its own step size, quaternion rate
and state vector), so that a test of the plant, of ``simulate`` or of
plant_node compares them against an independent computation. The state
vector y is (z, qx, qy, qz, qw, v_z, wx, wy, wz): ``Z``, ``QUAT``, ``VZ``,
``OMEGA`` address it.
"""

import math

import numpy as np
from upspru_dynamics import PlatformState

Z, QUAT, VZ, OMEGA = 0, slice(1, 5), 5, slice(6, 9)


def quat_rate(quat, omega):
    """Return d quat / dt = (omega, 0) * quat / 2 for quat (x, y, z, w) and omega in {B}."""
    x, y, z, w = quat
    wx, wy, wz = omega
    return 0.5 * np.array([wx * w + wy * z - wz * y, wy * w + wz * x - wx * z,
                           wz * w + wx * y - wy * x, -(wx * x + wy * y + wz * z)])


def plant_vector(state):
    """Return y = (z, quat, v_z, omega) of a PlatformState."""
    return np.concatenate([[state.position[2]], state.orientation, [state.linear_velocity[2]],
                           state.angular_velocity])


def rate(model, y, tau, force=(0.0, 0.0, 0.0), moment=(0.0, 0.0, 0.0)):
    """Return dy/dt under motor torques tau [N m] and a wrench at the COM, by forward_dynamics."""
    quat = y[QUAT] / np.linalg.norm(y[QUAT])
    state = PlatformState(position=(0.0, 0.0, y[Z]), orientation=quat,
                          linear_velocity=(0.0, 0.0, y[VZ]), angular_velocity=y[OMEGA],
                          external_force=force, external_moment=moment)
    acc = model.forward_dynamics(state, tau)
    return np.concatenate([[y[VZ]], quat_rate(y[QUAT], y[OMEGA]),
                           [acc.linear_acceleration[2]], acc.angular_acceleration])


def integrate(model, y, tau, duration, h=2.5e-4, steps=None, force=(0.0, 0.0, 0.0),
              moment=(0.0, 0.0, 0.0)):
    """Return y after ``duration`` [s] under constant tau: RK4, steps of at most h or ``steps``."""
    y = np.array(y, dtype=float)
    if duration <= 0.0:
        return y
    steps = steps or max(1, math.ceil(duration / h))
    h = duration / steps
    for _ in range(steps):
        k1 = rate(model, y, tau, force, moment)
        k2 = rate(model, y + 0.5 * h * k1, tau, force, moment)
        k3 = rate(model, y + 0.5 * h * k2, tau, force, moment)
        k4 = rate(model, y + h * k3, tau, force, moment)
        y = y + h / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
        y[QUAT] /= np.linalg.norm(y[QUAT])
    return y
