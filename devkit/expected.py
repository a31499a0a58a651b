"""
What dynamics_node owes a setpoint: the core's answer, computed as the node judges its input.

One place for the tests' and benches' expected commands (rows are state rows
of ``core.state``'s layout, read by ``Column`` names).
"""

import numpy as np
from upspru_dynamics import PlatformState
from upspru_dynamics.core.state import Column, PLANAR_COLUMNS, WIDTH
from upspru_dynamics.core.trajectory import euler_to_quaternion


def pose_row(z, yaw_deg, roll_deg=0.0, pitch_deg=0.0):
    """Return a state row (31,) at rest: A0 at height z [m], R = Rz(yaw) Ry(pitch) Rx(roll)."""
    row = np.zeros(WIDTH)
    row[Column.Z] = z
    row[Column.ORIENTATION] = euler_to_quaternion(
        np.radians(roll_deg), np.radians(pitch_deg), np.radians(yaw_deg))
    return row


def solve_row(model, row, twist=True, accel=True):
    """
    Return the command dynamics_node owes a raw state row (31,): ``model.solve`` totals.

    The row is taken as the node judges it: the quaternion normalised and the
    planar components (x, y of A0 and of its rates) set to zero (both within
    the node's tolerances, or the row is rejected). ``twist`` / ``accel``
    False: that part counted as zero (a ``latest`` node without one).
    """
    data = np.array(row, dtype=float)
    data[Column.ORIENTATION] /= np.linalg.norm(data[Column.ORIENTATION])
    data[PLANAR_COLUMNS] = 0.0
    if not twist:
        data[Column.TWIST] = 0.0
    if not accel:
        data[Column.ACCEL] = 0.0
    return model.solve(PlatformState.from_array(data), parts=False)


def assert_command(cmd, sol, what=''):
    """Check a JointState command against a Solution: q, qd, tau to 1e-9."""
    assert cmd is not None, f'no command {what}'
    np.testing.assert_allclose(cmd.position, sol.q, rtol=0, atol=1e-9, err_msg=what)
    np.testing.assert_allclose(cmd.velocity, sol.qd, rtol=0, atol=1e-9, err_msg=what)
    np.testing.assert_allclose(cmd.effort, sol.tau, rtol=0, atol=1e-9, err_msg=what)


def yaw_for(model, icond, z=0.45):
    """Return the yaw [deg] at which a level platform at z has the inverse condition icond."""
    lo, hi = 0.0, 30.0
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        if model.singularity((0, 0, z), pose_row(z, mid)[Column.ORIENTATION])[1] < icond:
            lo = mid
        else:
            hi = mid
    return hi
