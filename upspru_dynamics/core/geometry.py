"""
Joint centres of the 3UPS-PRU in the base frame (doc/model.md §1), for drawing the robot.

``joint_centres(model, position, orientation)`` returns ``b`` (4, 3), the
base joint centres b_i, and ``A`` (4, 3), the platform joint centres
A_i = p + R a_i, both in {B} [m]; row 0 is the central (PRU) limb (b_0 on
the z axis, A_0 the pivot), rows 1..3 the outer (UPS) limbs. ``position``
is A0 (3,), ``orientation`` the platform's quaternion (x, y, z, w),
normalised here. ``rotation_matrix(quat)`` is R. Pure numpy; no ROS.
"""

import math

import numpy as np


def rotation_matrix(quat):
    """Return R (3, 3) of a quaternion (x, y, z, w), normalised first; ValueError if zero."""
    x, y, z, w = (float(v) for v in quat)
    n = math.sqrt(x * x + y * y + z * z + w * w)
    if not (n > 0.0 and math.isfinite(n)):
        raise ValueError(f'orientation {[x, y, z, w]!r} is not a usable quaternion')
    x, y, z, w = x / n, y / n, z / n, w / n
    return np.array([
        [1.0 - 2.0 * (y * y + z * z), 2.0 * (x * y - z * w), 2.0 * (x * z + y * w)],
        [2.0 * (x * y + z * w), 1.0 - 2.0 * (x * x + z * z), 2.0 * (y * z - x * w)],
        [2.0 * (x * z - y * w), 2.0 * (y * z + x * w), 1.0 - 2.0 * (x * x + y * y)]])


def joint_centres(model, position, orientation):
    """Return (b (4, 3), A (4, 3)) [m] in {B}: base and platform joint centres of each limb."""
    params = model.parameters
    b = np.array(params.base_points, dtype=float)
    a = np.array(params.platform_points, dtype=float)
    p = np.asarray(position, dtype=float).reshape(3)
    return b, p + a @ rotation_matrix(orientation).T


__all__ = ['joint_centres', 'rotation_matrix']
