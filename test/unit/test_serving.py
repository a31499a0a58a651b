"""
Unit tests of the node's serving decision (``serving.Server``, pure logic, no ROS).

Each case writes a setpoint into the server's state as the node's adapters
would and checks the outcome against the core and the watchdog, computed
here independently: what is published (nothing, the solution, on_error's
zero effort), the level, the reason, the counters and the latch.
"""

import math

import numpy as np
import pytest
from upspru_dynamics import PlatformState, RobotModel
from upspru_dynamics.core.state import Column, WIDTH
from upspru_dynamics.core.trajectory import euler_to_quaternion, reference_example
from upspru_dynamics.logic.serving import Server
from upspru_dynamics.logic.watchdog import ERROR, OK, WARN, Watchdog, WatchdogConfig

MODEL = RobotModel.default()
ROW = reference_example()(np.array([1.3])).data[0].copy()       # a good, moving setpoint


def server(**options):
    wd = Watchdog(WatchdogConfig(joint_limits=MODEL.joint_limits))
    return Server(MODEL, wd, PlatformState.zeros(), **options)


def put(srv, row, twist=True, accel=True):
    """Write a row as the adapters do (twist / accel not given: zero); return a copy."""
    data = srv.state.data
    data[:Column.JX] = row[:Column.JX]
    if not twist:
        data[Column.LINEAR_VELOCITY] = data[Column.ANGULAR_VELOCITY] = 0.0
    if not accel:
        data[Column.LINEAR_ACCELERATION] = data[Column.ANGULAR_ACCELERATION] = 0.0
    return data.copy()


def pose_row(z, yaw_deg, roll_deg=0.0):
    row = np.zeros(WIDTH)
    row[Column.Z] = z
    row[Column.ORIENTATION] = euler_to_quaternion(math.radians(roll_deg), 0.0,
                                                  math.radians(yaw_deg))
    return row


def test_a_good_setpoint_is_served_with_the_cores_numbers():
    srv = server()
    data = put(srv, ROW)
    out = srv.serve('base', 'base', 'base', now=1.0)
    sol = MODEL.solve(PlatformState.from_array(data), parts=False)
    assert out.command and out.served and not out.rejected
    np.testing.assert_allclose(out.position, sol.q, rtol=0, atol=1e-12)
    np.testing.assert_allclose(out.velocity, sol.qd, rtol=0, atol=1e-12)
    np.testing.assert_allclose(out.effort, sol.tau, rtol=0, atol=1e-12)
    wd = srv.watchdog
    assert (wd.setpoints_received, wd.commands_published, wd.setpoints_rejected) == (1, 1, 0)
    assert out.changed is False and wd.level == OK and out.reason == 'OK'


def test_joint_force_mode_publishes_the_axial_force():
    srv = server(effort_mode='joint_force')
    data = put(srv, ROW)
    out = srv.serve('base', 'base', 'base')
    sol = MODEL.solve(PlatformState.from_array(data), parts=False)
    np.testing.assert_allclose(out.effort, sol.force, rtol=0, atol=1e-12)
    assert not np.allclose(sol.force, sol.tau)


def test_parts_only_when_asked():
    put(srv := server(parts=True), ROW)
    assert srv.serve('base').solution.tau_parts is not None
    put(srv := server(), ROW)
    assert srv.serve('base').solution.tau_parts is None


@pytest.mark.parametrize('frames, wrench, named', [
    (('world', 'base', 'base'), None, "pose frame 'world'"),
    (('base', '', 'base'), None, "twist frame ''"),
    (('base', 'base', 'Base'), None, "accel frame 'Base'"),
    (('base', 'base', 'base'), 'map', "wrench frame 'map'"),
    (('world', 'x', 'y'), 'z', "pose frame 'world'"),            # the pose's first
])
def test_a_wrong_frame_rejects_naming_it(frames, wrench, named):
    srv = server()
    if wrench is not None:
        srv.hold_wrench(wrench)
    put(srv, ROW)
    out = srv.serve(*frames)
    assert out.rejected and not out.command and out.changed
    assert out.reason.startswith(named) and "base_frame 'base'" in out.reason
    assert srv.watchdog.level == ERROR and srv.watchdog.setpoints_rejected == 1
    assert not srv.watchdog.singular_latched


def test_a_twist_or_accel_not_given_has_no_frame_to_check():
    srv = server()
    put(srv, ROW, twist=False, accel=False)
    assert srv.serve('base', None, None).served


def test_screening_rejects_before_the_core():
    srv = server()
    row = ROW.copy()
    row[Column.WY] = math.nan
    put(srv, row)
    out = srv.serve('base', 'base', 'base')
    assert out.rejected and 'angular_velocity[y]' in out.reason
    assert math.isnan(srv.watchdog.inverse_condition)


def test_tolerated_errors_are_fixed_before_solving():
    srv = server()
    row = ROW.copy()
    row[Column.X] = 5e-5                          # inside position_tolerance
    row[Column.ORIENTATION] *= 1.0005             # inside quaternion_tolerance
    put(srv, row)
    out = srv.serve('base', 'base', 'base')
    clean = ROW.copy()
    sol = MODEL.solve(PlatformState.from_array(clean), parts=False)
    assert out.served
    np.testing.assert_allclose(out.effort, sol.tau, rtol=0, atol=1e-9)


def test_a_singular_pose_rejects_with_its_measures_and_latches():
    srv = server()
    put(srv, pose_row(0.45, 0.0))                 # zero yaw: singular
    out = srv.serve('base', 'base', 'base')
    assert out.rejected and 'singular' in out.reason and not out.command
    det, icond = MODEL.singularity((0, 0, 0.45), pose_row(0.45, 0.0)[Column.ORIENTATION])
    assert srv.watchdog.inverse_condition == pytest.approx(icond, abs=1e-15)
    assert srv.watchdog.singular_latched
    put(srv, pose_row(0.45, 1.35))                # icond ~ 0.0046: above error, in hysteresis
    out = srv.serve('base')
    assert out.rejected and 'hysteresis' in out.reason
    put(srv, pose_row(0.45, 10.0))
    out = srv.serve('base')
    assert out.served and srv.watchdog.level in (OK, WARN)


def test_a_joint_beyond_its_limit_is_judged_an_error():
    srv = server()
    put(srv, pose_row(0.60, 10.0))
    out = srv.serve('base')
    assert out.rejected and out.reason.startswith('joint 0')
    assert srv.watchdog.setpoints_received == 1 and srv.watchdog.commands_published == 0


def test_on_error_zero_effort_holds_the_last_served_positions():
    srv = server(on_error='zero_effort')
    put(srv, pose_row(0.60, 10.0))
    assert not srv.serve('base').command          # nothing before the first served
    put(srv, ROW)
    served = srv.serve('base', 'base', 'base')
    put(srv, pose_row(0.45, 0.0))
    out = srv.serve('base', 'base', 'base')
    assert out.command and not out.served and out.rejected
    np.testing.assert_array_equal(out.position, served.position)
    assert (out.velocity, out.effort) == (0.0, 0.0)
    assert srv.watchdog.commands_published == 1   # zero effort is not a served command
    out = srv.serve('world')
    assert out.command and out.reason.startswith('pose frame')


def test_notes_warn_and_changes_are_reported_once():
    srv = server()
    put(srv, ROW, twist=False)
    out = srv.serve('base', None, 'base', notes=('twist counted as zero',))
    assert out.served and out.changed and srv.watchdog.level == WARN
    assert out.reason == 'twist counted as zero'
    put(srv, ROW)
    assert srv.serve('base', 'base', 'base').changed          # back to OK
    assert not srv.serve('base', 'base', 'base').changed


def test_configure_changes_the_base_frame_and_keeps_the_counters():
    srv = server()
    put(srv, ROW)
    srv.serve('base', 'base', 'base')
    srv.configure(MODEL, 'odom', 'hold', 'motor_torque', False)
    assert srv.serve('base', 'base', 'base').rejected
    assert srv.serve('odom', 'odom', 'odom').served
    assert srv.watchdog.setpoints_received == 3


def test_a_held_wrench_beyond_the_cores_bound_is_refused_by_the_core():
    srv = server()
    put(srv, ROW)
    srv.state.data[Column.FZ] = 1e300             # finite: screening passes it
    out = srv.serve('base', 'base', 'base')
    assert out.rejected and not out.command and 'external_force' in out.reason
    assert math.isfinite(srv.watchdog.inverse_condition)      # the pose's measures


def _trajectory(rows, frame='base'):
    from types import SimpleNamespace
    times = np.arange(rows.shape[0], dtype=np.int64) * 10_000_000
    return SimpleNamespace(frame_id=frame, rows=rows.copy(), times_ns=times)


def test_a_trajectory_carries_the_held_wrench_and_is_counted():
    srv = server()
    rows = reference_example()(np.linspace(0.5, 3.5, 5)).data
    srv.state.data[Column.EXTERNAL_FORCE] = (0.0, 0.0, -3.0)
    sol, error = srv.trajectory(_trajectory(rows), 100)
    assert error is None
    loaded = rows.copy()
    loaded[:, Column.EXTERNAL_FORCE] = (0.0, 0.0, -3.0)
    assert np.allclose(sol.tau, MODEL.solve_batch(PlatformState.from_array(loaded)).tau,
                       rtol=1e-12, atol=1e-15)
    assert srv.watchdog.trajectories_converted == 1


def test_a_trajectory_in_another_frame_or_with_a_wrong_wrench_frame_is_refused():
    srv = server()
    rows = reference_example()(np.linspace(0.5, 3.5, 3)).data
    assert srv.trajectory(_trajectory(rows, 'world'), 100) == \
        (None, "trajectory frame 'world' is not base_frame 'base'")
    srv.hold_wrench('tool')
    assert srv.trajectory(_trajectory(rows), 100)[1] == \
        "wrench frame 'tool' is not base_frame 'base'"
    assert srv.trajectory_rejected('unreadable') == (None, 'unreadable')
    assert srv.watchdog.trajectories_rejected == 3
    assert srv.watchdog.trajectories_converted == 0


def test_a_set_found_late_once_solved_is_neither_judged_nor_served():
    srv = server()
    put(srv, ROW)
    asked = []

    def late():
        asked.append(srv.watchdog.setpoints_received)      # asked after the solve, not judged
        return True

    out = srv.serve('base', 'base', 'base', now=1.0, late=late)
    wd = srv.watchdog
    assert asked == [0]
    assert not out.command and not out.served and not out.rejected and not out.changed
    assert (wd.setpoints_received, wd.commands_published, wd.setpoints_rejected) == (0, 0, 0)
    assert wd.level == OK
    out = srv.serve('base', 'base', 'base', now=1.1, late=lambda: False)    # in time: served
    assert out.served and (wd.setpoints_received, wd.commands_published) == (1, 1)


def test_a_rejected_set_does_not_ask_whether_it_is_late():
    srv = server()
    put(srv, pose_row(0.45, 0.0))                       # the home pose: singular, rejected

    def late():
        raise AssertionError('asked')

    out = srv.serve('base', 'base', 'base', now=1.0, late=late)
    assert out.rejected and srv.watchdog.level == ERROR
