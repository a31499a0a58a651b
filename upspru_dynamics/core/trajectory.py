"""
Point-to-point platform motions with the 7th-order rest-to-rest profile (doc/model.md §8).

A pose is (z [m], roll, pitch, yaw [rad]) with R = Rz(yaw) Ry(pitch) Rx(roll).
Each coordinate follows c(t) = c0 + (c1 - c0) sigma(t / T),
sigma(u) = 35u^4 - 84u^5 + 70u^6 - 20u^7: velocity, acceleration and jerk
are zero at both ends.
"""

import math

import numpy as np

from .state import PlatformState

#: The reference example of doc/model.md §8: start and end poses, duration [s].
REFERENCE_START = (0.38, math.radians(-5.0), math.radians(5.0), math.radians(10.0))
REFERENCE_END = (0.53, math.radians(10.0), math.radians(-10.0), math.radians(20.0))
REFERENCE_DURATION = 4.0
#: Most samples of a sampled motion (``sample_count``): 1000 s at 1 kHz, about 1 GB to write.
MAX_SAMPLES = 1_000_000


def sample_count(duration, rate, names=('duration', 'rate')):
    """
    Return the samples from 0 to ``duration`` [s] inclusive at ``rate`` [Hz]: round(d r) + 1.

    ``ValueError`` naming ``names`` unless both are positive and finite and
    the count is 2..``MAX_SAMPLES``.
    """
    duration, rate = float(duration), float(rate)
    if not (math.isfinite(duration) and duration > 0 and math.isfinite(rate) and rate > 0):
        raise ValueError(f'{names[0]} and {names[1]} must be positive and finite, got '
                         f'{duration:g} and {rate:g}')
    product = duration * rate
    if not 1.0 <= product < MAX_SAMPLES - 0.5:
        count = f'{round(product) + 1:,}' if math.isfinite(product) else 'too many'
        raise ValueError(f'{names[0]} x {names[1]} = {duration:g} s x {rate:g} Hz gives '
                         f'{count} samples: at least 2 and at most {MAX_SAMPLES:,}')
    return int(round(product)) + 1


def seventh_order_profile(u):
    """Return sigma and its first three derivatives with respect to u, shaped like u."""
    u = np.asarray(u, dtype=float)
    u3 = u ** 3
    s = u3 * u * (35.0 + u * (-84.0 + u * (70.0 - 20.0 * u)))
    ds = u3 * (140.0 + u * (-420.0 + u * (420.0 - 140.0 * u)))
    dds = u * u * (420.0 + u * (-1680.0 + u * (2100.0 - 840.0 * u)))
    ddds = u * (840.0 + u * (-5040.0 + u * (8400.0 - 4200.0 * u)))
    return s, ds, dds, ddds


def _axes(roll, pitch, yaw):
    """Euler axes in {B}: w = roll_rate e_x + pitch_rate e_y + yaw_rate e_z."""
    cy, sy, cp, sp = np.cos(yaw), np.sin(yaw), np.cos(pitch), np.sin(pitch)
    zero, one = np.zeros_like(yaw), np.ones_like(yaw)
    e_x = np.stack([cy * cp, sy * cp, -sp], axis=-1)   # Rz Ry x
    e_y = np.stack([-sy, cy, zero], axis=-1)           # Rz y
    e_z = np.stack([zero, zero, one], axis=-1)
    return e_x, e_y, e_z


def euler_to_quaternion(roll, pitch, yaw):
    """Quaternion(s) (x, y, z, w) of R = Rz(yaw) Ry(pitch) Rx(roll) [rad]."""
    cr, sr = np.cos(np.multiply(roll, 0.5)), np.sin(np.multiply(roll, 0.5))
    cp, sp = np.cos(np.multiply(pitch, 0.5)), np.sin(np.multiply(pitch, 0.5))
    cy, sy = np.cos(np.multiply(yaw, 0.5)), np.sin(np.multiply(yaw, 0.5))
    return np.stack([cy * cp * sr - sy * sp * cr,
                     cy * sp * cr + sy * cp * sr,
                     sy * cp * cr - cy * sp * sr,
                     cy * cp * cr + sy * sp * sr], axis=-1)


def euler_motion_state(coords, rates, accels, jerks):
    """
    States for (z, roll, pitch, yaw) and their first three time derivatives.

    Each argument has shape (N, 4). The angular velocity, acceleration and
    jerk follow from the fixed-axis Euler angles exactly.
    """
    z, roll, pitch, yaw = coords.T
    e_x, e_y, e_z = _axes(roll, pitch, yaw)
    d1, d2, d3 = rates[:, 1:], accels[:, 1:], jerks[:, 1:]
    # frame rates: {Rz} turns at w2 = yaw' z; {Rz Ry} at w1 = w2 + pitch' e_y
    w2 = d1[:, 2:3] * e_z
    w1 = w2 + d1[:, 1:2] * e_y
    de_y = np.cross(w2, e_y)
    de_x = np.cross(w1, e_x)
    dw2 = d2[:, 2:3] * e_z
    dw1 = dw2 + d2[:, 1:2] * e_y + d1[:, 1:2] * de_y
    dde_y = np.cross(dw2, e_y) + np.cross(w2, de_y)
    dde_x = np.cross(dw1, e_x) + np.cross(w1, de_x)
    omega = d1[:, 0:1] * e_x + d1[:, 1:2] * e_y + d1[:, 2:3] * e_z
    alpha = d2[:, 0:1] * e_x + d2[:, 1:2] * e_y + d2[:, 2:3] * e_z \
        + d1[:, 0:1] * de_x + d1[:, 1:2] * de_y
    jerk = (d3[:, 0:1] * e_x + d3[:, 1:2] * e_y + d3[:, 2:3] * e_z
            + 2.0 * (d2[:, 0:1] * de_x + d2[:, 1:2] * de_y)
            + d1[:, 0:1] * dde_x + d1[:, 1:2] * dde_y)
    n = z.shape[0]
    zeros = np.zeros(n)

    def vertical(v):
        return np.stack([zeros, zeros, v], axis=-1)

    return PlatformState(position=vertical(z), orientation=euler_to_quaternion(roll, pitch, yaw),
                         linear_velocity=vertical(rates[:, 0]), angular_velocity=omega,
                         linear_acceleration=vertical(accels[:, 0]), angular_acceleration=alpha,
                         linear_jerk=vertical(jerks[:, 0]), angular_jerk=jerk)


class PointToPoint:
    """
    Rest-to-rest motion between two poses (z [m], roll, pitch, yaw [rad]) in ``duration`` [s].

    Call it with times [s] (clipped to [0, duration]) for a batch PlatformState.
    """

    def __init__(self, start, end, duration):
        self.start = np.asarray(start, dtype=float)
        self.end = np.asarray(end, dtype=float)
        if self.start.shape != (4,) or self.end.shape != (4,):
            raise ValueError('start and end poses must be (z, roll, pitch, yaw)')
        if not (np.all(np.isfinite(self.start)) and np.all(np.isfinite(self.end))):
            raise ValueError('start and end poses must be finite')
        if not (math.isfinite(duration) and duration > 0):
            raise ValueError(f'duration must be positive and finite, got {duration}')
        self.duration = float(duration)

    def __call__(self, times):
        t = np.atleast_1d(np.asarray(times, dtype=float))
        if t.ndim != 1 or not np.all(np.isfinite(t)):
            raise ValueError('times must be a finite 1-D array')
        u = np.clip(t / self.duration, 0.0, 1.0)
        s, ds, dds, ddds = seventh_order_profile(u)
        delta = self.end - self.start
        scale = [1.0, 1.0 / self.duration, self.duration ** -2, self.duration ** -3]
        c, d1, d2, d3 = (self.start * (k == 0) + np.outer(f * scale[k], delta)
                         for k, f in enumerate((s, ds, dds, ddds)))
        return euler_motion_state(c, d1, d2, d3)

    def sample(self, rate):
        """Sample at ``rate`` [Hz] from 0 to duration inclusive: (times [s], states)."""
        times = np.linspace(0.0, self.duration, sample_count(self.duration, rate))
        return times, self(times)


def reference_example():
    """Return the reference motion of doc/model.md §8 (4 s, inside the limits, non-singular)."""
    return PointToPoint(REFERENCE_START, REFERENCE_END, REFERENCE_DURATION)
