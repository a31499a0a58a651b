"""
What dynamics_node owes a setpoint: the core's answer, computed as the node judges its input.

One place for the tests' and benches' expected commands (rows are state rows
of ``core.state``'s layout, read by ``Column`` names), and the setup the
topic tests of a node with default parameters share: ``default_model()``,
``owed(row)`` (its command for a row), ``reference_rows()`` (rows to send)
and ``stamp_counter()`` (their stamps).
"""

import functools
import itertools
import math
import time

import numpy as np
from upspru_dynamics import PlatformState, RobotModel
from upspru_dynamics.core.state import Column, PLANAR_COLUMNS, WIDTH
from upspru_dynamics.core.trajectory import euler_to_quaternion, reference_example

#: [ns] the default step of ``stamp_counter``: 1 ms.
MS = 1_000_000


def pose_row(z, yaw_deg, roll_deg=0.0, pitch_deg=0.0):
    """Return a state row (31,) at rest: A0 at height z [m], R = Rz(yaw) Ry(pitch) Rx(roll)."""
    row = np.zeros(WIDTH)
    row[Column.Z] = z
    row[Column.ORIENTATION] = euler_to_quaternion(
        np.radians(roll_deg), np.radians(pitch_deg), np.radians(yaw_deg))
    return row


def solve_row(model, row, twist=True, accel=True, parts=False):
    """
    Return the command dynamics_node owes a raw state row (31,): ``model.solve`` totals.

    The row is taken as the node judges it: the quaternion normalised (by its
    norm summed in x, y, z, w order, as the watchdog does: the same bits) and
    the planar components (x, y of A0 and of its rates) set to zero (both
    within the node's tolerances, or the row is rejected). ``twist`` /
    ``accel`` False: that part counted as zero (a ``latest`` node without one).
    ``parts`` True: with the breakdown (``tau_by_body``, ``tau_by_cause``).
    """
    data = np.array(row, dtype=float)
    qx, qy, qz, qw = data[Column.ORIENTATION].tolist()
    norm = math.sqrt(qx * qx + qy * qy + qz * qz + qw * qw)
    if norm != 1.0:
        data[Column.ORIENTATION] /= norm
    data[PLANAR_COLUMNS] = 0.0
    if not twist:
        data[Column.TWIST] = 0.0
    if not accel:
        data[Column.ACCEL] = 0.0
    return model.solve(PlatformState.from_array(data), parts=parts)


@functools.lru_cache(maxsize=None)
def default_model():
    """Return ``RobotModel.default()``, built once: the model of a node with default parameters."""
    return RobotModel.default()


def owed(row, twist=True, accel=True):
    """Return the command a node with the default model owes a raw row: ``solve_row``."""
    return solve_row(default_model(), row, twist, accel)


def reference_rows(start=0.0, stop=4.0, count=41):
    """Return state rows (count, 31) of ``reference_example`` at count times start..stop [s]."""
    return reference_example()(np.linspace(start, stop, count)).data


def stamp_counter(step_ns=MS):
    """Return an iterator of increasing stamps [ns], ``step_ns`` apart from now (rounded down)."""
    return itertools.count(time.time_ns() // step_ns * step_ns, step_ns)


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
