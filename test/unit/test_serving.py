"""
Unit tests of the node's serving decision (``serving.Server``, pure logic, no ROS).

Each case hands the server a setpoint as the node's readers make it (the
parts of its messages) and checks the outcome against the core and the
watchdog, computed here independently: what is published (nothing, the
solution, on_error's zero effort), the level, the reason, the counters, the
latch and the lateness bound (``max_latency``, on a clock given).
"""

import math

import numpy as np
import pytest
from upspru_dynamics import PlatformState, RobotModel
from upspru_dynamics.core.state import Column, WIDTH
from upspru_dynamics.core.trajectory import euler_to_quaternion, reference_example
from upspru_dynamics.core.units import NS_PER_S
from upspru_dynamics.logic.serving import Server
from upspru_dynamics.logic.watchdog import ERROR, OK, WARN, Watchdog, WatchdogConfig

MODEL = RobotModel.default()
ROW = reference_example()(np.array([1.3])).data[0].copy()       # a good, moving setpoint
STAMP = 1_800_000_000 * NS_PER_S + 250


def server(**options):
    wd = Watchdog(WatchdogConfig(joint_limits=MODEL.joint_limits))
    return Server(MODEL, wd, **options)


def setpoint(row, frames=('base', 'base', 'base'), stamp=STAMP):
    """
    (pose, twist, accel) of ``row`` as the node's readers give them (stamp [ns]).

    A frame None: that message not given (None). The values are in the row's
    column order, as floats.
    """
    parts = []
    for frame, columns in zip(frames, (Column.POSE, Column.TWIST, Column.ACCEL)):
        parts.append(None if frame is None else (
            stamp, divmod(stamp, NS_PER_S), frame, tuple(row[columns].tolist())))
    return parts


def judged(row, twist=True, accel=True):
    """Return the state the server judges for ``row`` (a part not given: zero)."""
    data = np.zeros(WIDTH)
    data[:Column.JX] = row[:Column.JX]
    data[Column.WRENCH] = row[Column.WRENCH]
    if not twist:
        data[Column.TWIST] = 0.0
    if not accel:
        data[Column.ACCEL] = 0.0
    return PlatformState.from_array(data)


def pose_row(z, yaw_deg, roll_deg=0.0):
    row = np.zeros(WIDTH)
    row[Column.Z] = z
    row[Column.ORIENTATION] = euler_to_quaternion(math.radians(roll_deg), 0.0,
                                                  math.radians(yaw_deg))
    return row


def test_a_good_setpoint_is_served_with_the_cores_numbers():
    srv = server()
    out = srv.serve(*setpoint(ROW), now=1.0)
    sol = MODEL.solve(judged(ROW), parts=False)
    assert out.command and out.served and not out.rejected
    np.testing.assert_allclose(out.position, sol.q, rtol=0, atol=1e-12)
    np.testing.assert_allclose(out.velocity, sol.qd, rtol=0, atol=1e-12)
    np.testing.assert_allclose(out.effort, sol.tau, rtol=0, atol=1e-12)
    wd = srv.watchdog
    assert (wd.setpoints_received, wd.commands_published, wd.setpoints_rejected) == (1, 1, 0)
    assert out.changed is False and wd.level == OK and out.reason == 'OK'


def test_joint_force_mode_publishes_the_axial_force():
    srv = server(effort_mode='joint_force')
    out = srv.serve(*setpoint(ROW))
    sol = MODEL.solve(judged(ROW), parts=False)
    np.testing.assert_allclose(out.effort, sol.force, rtol=0, atol=1e-12)
    assert not np.allclose(sol.force, sol.tau)


def test_parts_only_when_asked():
    assert server(parts=True).serve(*setpoint(ROW)).solution.tau_parts is not None
    assert server().serve(*setpoint(ROW)).solution.tau_parts is None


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
    out = srv.serve(*setpoint(ROW, frames))
    assert out.rejected and not out.command and out.changed
    assert out.reason.startswith(named) and "base_frame 'base'" in out.reason
    assert srv.watchdog.level == ERROR and srv.watchdog.setpoints_rejected == 1
    assert not srv.watchdog.singular_latched


def test_a_twist_or_accel_not_given_has_no_frame_to_check_and_counts_as_zero():
    for frames, twist, accel in ((('base', None, None), False, False),
                                 (('base', None, 'base'), False, True),
                                 (('base', 'base', None), True, False)):
        out = server().serve(*setpoint(ROW, frames))
        assert out.served
        np.testing.assert_array_equal(
            out.effort, MODEL.solve(judged(ROW, twist, accel), parts=False).tau)


def test_screening_rejects_before_the_core():
    srv = server()
    row = ROW.copy()
    row[Column.WY] = math.nan
    out = srv.serve(*setpoint(row))
    assert out.rejected and 'angular_velocity[y]' in out.reason
    assert math.isnan(srv.watchdog.inverse_condition)


def test_tolerated_errors_are_fixed_before_solving():
    srv = server()
    row = ROW.copy()
    row[Column.X] = 5e-5                          # inside position_tolerance
    row[Column.ORIENTATION] *= 1.0005             # inside quaternion_tolerance
    out = srv.serve(*setpoint(row))
    clean = ROW.copy()
    sol = MODEL.solve(PlatformState.from_array(clean), parts=False)
    assert out.served
    np.testing.assert_allclose(out.effort, sol.tau, rtol=0, atol=1e-9)


def test_a_singular_pose_rejects_with_its_measures_and_latches():
    srv = server()
    out = srv.serve(*setpoint(pose_row(0.45, 0.0)))           # zero yaw: singular
    assert out.rejected and 'singular' in out.reason and not out.command
    det, icond = MODEL.singularity((0, 0, 0.45), pose_row(0.45, 0.0)[Column.ORIENTATION])
    assert srv.watchdog.inverse_condition == pytest.approx(icond, abs=1e-15)
    assert srv.watchdog.singular_latched
    out = srv.serve(setpoint(pose_row(0.45, 1.35))[0])      # icond ~ 0.0046: hysteresis
    assert out.rejected and 'hysteresis' in out.reason
    out = srv.serve(setpoint(pose_row(0.45, 10.0))[0])
    assert out.served and srv.watchdog.level in (OK, WARN)


def test_a_joint_beyond_its_limit_is_judged_an_error():
    srv = server()
    out = srv.serve(setpoint(pose_row(0.60, 10.0))[0])
    assert out.rejected and out.reason.startswith('joint 0')
    assert srv.watchdog.setpoints_received == 1 and srv.watchdog.commands_published == 0


def test_on_error_zero_effort_holds_the_last_served_positions():
    srv = server(on_error='zero_effort')
    assert not srv.serve(setpoint(pose_row(0.60, 10.0))[0]).command   # nothing before
    served = srv.serve(*setpoint(ROW))
    out = srv.serve(*setpoint(pose_row(0.45, 0.0)))
    assert out.command and not out.served and out.rejected
    np.testing.assert_array_equal(out.position, served.position)
    assert (out.velocity, out.effort) == (0.0, 0.0)
    assert srv.watchdog.commands_published == 1   # zero effort is not a served command
    out = srv.serve(setpoint(ROW, ('world', None, None))[0])
    assert out.command and out.reason.startswith('pose frame')


def test_notes_warn_and_changes_are_reported_once():
    srv = server()
    out = srv.serve(*setpoint(ROW, ('base', None, 'base')), notes=('twist counted as zero',))
    assert out.served and out.changed and srv.watchdog.level == WARN
    assert out.reason == 'twist counted as zero'
    assert srv.serve(*setpoint(ROW)).changed          # back to OK
    assert not srv.serve(*setpoint(ROW)).changed


def test_configure_changes_the_base_frame_and_keeps_the_counters():
    srv = server()
    srv.serve(*setpoint(ROW))
    srv.configure(MODEL, 'odom', 'hold', 'motor_torque', False)
    assert srv.serve(*setpoint(ROW)).rejected
    assert srv.serve(*setpoint(ROW, ('odom', 'odom', 'odom'))).served
    assert srv.watchdog.setpoints_received == 3


def test_a_held_wrench_beyond_the_cores_bound_is_refused_by_the_core():
    srv = server()
    srv.hold_wrench('base', (0.0, 0.0, 1e300, 0.0, 0.0, 0.0))   # finite: screening passes it
    out = srv.serve(*setpoint(ROW))
    assert out.rejected and not out.command and 'external_force' in out.reason
    assert math.isfinite(srv.watchdog.inverse_condition)      # the pose's measures


def _trajectory(rows, frame='base'):
    from types import SimpleNamespace
    times = np.arange(rows.shape[0], dtype=np.int64) * 10_000_000
    return SimpleNamespace(frame_id=frame, rows=rows.copy(), times_ns=times)


def test_a_trajectory_carries_the_held_wrench_and_is_counted():
    srv = server()
    rows = reference_example()(np.linspace(0.5, 3.5, 5)).data
    srv.hold_wrench('base', (0.0, 0.0, -3.0, 0.0, 0.0, 0.0))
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


class Clock:
    """A clock [ns] that reads ``times`` one after the other (then the last one), counted."""

    def __init__(self, *times):
        self.times, self.reads = list(times), 0

    def __call__(self):
        self.reads += 1
        return self.times.pop(0) if len(self.times) > 1 else self.times[0]


def test_a_wrench_held_acts_on_every_later_setpoint_and_none_releases_it():
    srv = server()
    srv.hold_wrench('base', (1.0, -2.0, -30.0, 0.1, 0.0, 0.2))
    row = ROW.copy()
    row[Column.WRENCH] = (1.0, -2.0, -30.0, 0.1, 0.0, 0.2)
    for _ in range(2):
        out = srv.serve(*setpoint(ROW))
        np.testing.assert_array_equal(out.effort, MODEL.solve(judged(row), parts=False).tau)
    srv.hold_wrench(None)
    np.testing.assert_array_equal(srv.serve(*setpoint(ROW)).effort,
                                  MODEL.solve(judged(ROW), parts=False).tau)
    assert srv.last_pose() == (ROW[Column.POSITION].tolist(), ROW[Column.ORIENTATION].tolist())


def test_a_set_late_when_it_comes_is_neither_judged_nor_served():
    clock = Clock(STAMP + 100_000_001)
    srv = server(max_latency=0.1, clock=clock)
    out = srv.serve(*setpoint(ROW), now=1.0)
    wd = srv.watchdog
    assert out.late and not out.command and not out.served and not out.rejected
    assert out.reason == ('setpoint 0.100000 s old, older than max_latency 0.1 s: not '
                          'served') and out.changed
    assert (wd.setpoints_received, wd.commands_published, wd.setpoints_rejected) == (0, 0, 0)
    assert (wd.level, wd.reason) == (WARN, out.reason) and srv.lateness.late == 1
    clock.times = [STAMP + 100_000_000]                     # exactly at the bound: served
    out = srv.serve(*setpoint(ROW), now=1.1)
    assert out.served and not out.late and clock.reads == 3  # asked again once solved
    assert wd.level == WARN and out.reason == ('1 setpoint(s) late (older than max_latency): '
                                               'not served')
    assert srv.serve(*setpoint(ROW), now=1.2).changed and wd.level == OK     # noted once


def test_a_set_found_late_once_solved_is_neither_judged_nor_served():
    clock = Clock(STAMP, STAMP + 200_000_000)               # the solve took 0.2 s
    srv = server(max_latency=0.1, clock=clock)
    wd = srv.watchdog
    wd.reject('an earlier ERROR', 0.5)
    out = srv.serve(*setpoint(ROW), now=1.0)
    assert clock.reads == 2 and out.late and not out.command and not out.changed
    assert (wd.setpoints_received, wd.commands_published) == (1, 0)   # the earlier one only
    assert (wd.level, wd.reason) == (ERROR, 'an earlier ERROR')        # an ERROR stays
    clock.times = [STAMP]
    out = srv.serve(*setpoint(ROW), now=1.1)                # in time: served
    assert out.served and (wd.setpoints_received, wd.commands_published) == (2, 1)


def test_a_rejected_set_is_not_asked_again_whether_it_is_late():
    clock = Clock(STAMP)
    srv = server(max_latency=0.1, clock=clock)
    out = srv.serve(*setpoint(pose_row(0.45, 0.0)), now=1.0)   # the home pose: singular
    assert out.rejected and srv.watchdog.level == ERROR and clock.reads == 1
    off = server()                                          # max_latency 0: no clock asked
    assert off.serve(*setpoint(ROW, stamp=0)).served
    with pytest.raises(ValueError, match='max_latency needs a clock'):
        off.configure(MODEL, 'base', 'hold', 'motor_torque', False, 0.1)
