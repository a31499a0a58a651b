"""
judge_trajectory, MeasuredState / CommandHistory and the watchdog's new status (no ROS).

The judge must say of each point what the watchdog says of the same setpoint:
every point of a trajectory is also judged alone by a ``Watchdog`` here and
the first point it refuses must be the one named.
"""

import math

import numpy as np
import pytest
from upspru_dynamics import PlatformState, RobotModel
from upspru_dynamics.core.state import Column, WIDTH
from upspru_dynamics.core.trajectory import euler_to_quaternion, reference_example
from upspru_dynamics.logic.measured import CommandHistory, MeasuredState
from upspru_dynamics.logic.trajectory_judge import judge_trajectory
from upspru_dynamics.logic.watchdog import ERROR, OK, WARN, Watchdog, WatchdogConfig

MODEL = RobotModel.default()
CONFIG = WatchdogConfig(joint_limits=MODEL.joint_limits)
CURVE = reference_example()


def trajectory(n=50):
    times = np.linspace(0.0, 4.0, n)
    return np.ascontiguousarray(CURVE(times).data), np.round(times * 1e9).astype(np.int64)


def level_pose(z, yaw_deg):
    row = np.zeros(WIDTH)
    row[Column.Z] = z
    row[Column.ORIENTATION] = euler_to_quaternion(0.0, 0.0, np.radians(yaw_deg))
    return row


def watchdog_verdict(row):
    """Judge ``row`` as one setpoint, as the node would: None (served) or the reason."""
    dog = Watchdog(CONFIG)
    data = row.copy()
    reason = dog.screen(data)
    if reason is not None:
        return reason
    try:
        sol = MODEL.solve(PlatformState.from_array(data), parts=False)
    except ValueError as exc:
        return str(exc)
    dog.judge(sol.q, sol.qd, sol.tau, sol.det_jacobian, sol.inverse_condition)
    return dog.reason if dog.level == ERROR else None


def test_a_good_trajectory_equals_per_point_solves():
    rows, times = trajectory()
    raw = rows.copy()
    verdict = judge_trajectory(MODEL, rows, times, CONFIG, 1000)
    assert verdict.error is None and verdict.warning is None
    for k, row in enumerate(raw):
        sol = MODEL.solve(PlatformState.from_array(row.copy()), parts=False)
        for name in ('q', 'qd', 'qdd', 'tau', 'force'):
            np.testing.assert_allclose(getattr(verdict.solution, name)[k], getattr(sol, name),
                                       rtol=1e-12, atol=1e-12, err_msg=f'{name} {k}')


def _set(column, value):
    """Return an edit of the rows (N, 31) that sets state column(s) ``column`` to ``value``."""
    def edit(rows):
        rows[:, column] = value(rows) if callable(value) else value
    return edit


BAD = [
    (_set(Column.VZ, math.nan), 'non-finite input'),
    (_set(Column.Y, 3e-4), 'position.y'),
    (_set(Column.AX, -3e-4), 'linear_acceleration.x'),
    (_set(Column.ORIENTATION, lambda r: r[:, Column.ORIENTATION] * 1.01), 'quaternion norm'),
    (lambda r: r.__setitem__(slice(None), level_pose(0.45, 0.0)), 'singular'),
    (lambda r: r.__setitem__(slice(None), level_pose(0.45, 1.0)), 'singular'),
    (lambda r: r.__setitem__(slice(None), level_pose(0.60, 10.0)), 'joint 0'),
    (_set(Column.AZ, 500.0), 'motor torque'),
    (_set(Column.WZ, 1e300), 'too large'),
]


@pytest.mark.parametrize('spoil, words', BAD)
@pytest.mark.parametrize('k', [0, 17, 49])
def test_a_bad_point_is_named_as_the_watchdog_names_it(spoil, words, k):
    rows, times = trajectory()
    one = rows[k:k + 1]
    spoil(one)
    rows[k] = one[0]
    alone = watchdog_verdict(rows[k])
    assert alone is not None and words in alone
    verdict = judge_trajectory(MODEL, rows, times, CONFIG, 1000)
    assert verdict.solution is None
    assert verdict.error == f'point {k}: {alone}'


def test_the_first_bad_point_whatever_the_kinds():
    rows, times = trajectory()
    rows[30] = level_pose(0.45, 0.0)         # singular: refused before solving
    rows[20, Column.AZ] = 500.0              # effort: refused after solving
    rows[40, Column.VZ] = math.nan
    verdict = judge_trajectory(MODEL, rows, times, CONFIG, 1000)
    assert verdict.error.startswith('point 20: motor torque')
    rows[10] = level_pose(0.45, 0.0)
    assert judge_trajectory(MODEL, rows, times, CONFIG, 1000).error.startswith(
        'point 10: singular')


def test_counts_and_times():
    rows, times = trajectory(5)
    assert 'trajectory has 5 points; 1 to max_trajectory_points = 4' in judge_trajectory(
        MODEL, rows, times, CONFIG, 4).error
    assert 'trajectory has 0 points' in judge_trajectory(
        MODEL, rows[:0], times[:0], CONFIG, 4).error
    back = times.copy()
    back[3] = back[1]
    assert judge_trajectory(MODEL, rows, back, CONFIG, 9).error.startswith(
        'point 3: time_from_start 1 s is not after point 2')


def test_tolerated_offsets_are_fixed_like_screen():
    rows, times = trajectory(5)
    rows[2, Column.X] = 5e-5
    rows[3, Column.ORIENTATION] *= 1.0005
    verdict = judge_trajectory(MODEL, rows, times, CONFIG, 9)
    assert verdict.error is None
    assert rows[2, Column.X] == 0.0
    assert abs(np.linalg.norm(rows[3, Column.ORIENTATION]) - 1.0) < 1e-15


def test_warnings_name_the_first_point():
    rows, times = trajectory(5)
    rows[3] = level_pose(0.45, 2.0)          # inverse condition ~0.007: WARN
    verdict = judge_trajectory(MODEL, rows, times, CONFIG, 9)
    assert verdict.error is None and verdict.warning.startswith('point 3: near singular')


# ---------------------------------------------------------------------- measured
def test_command_history_nearest_and_wraps():
    history = CommandHistory(capacity=4)
    assert history.nearest(0) is None
    for k in range(6):
        history.add(k * 10, [k, 0, 0, 0])
    assert history.nearest(33)[0] == 30 and history.nearest(-5)[0] == 20    # 0, 10 gone
    assert history.nearest(1000)[1].tolist() == [5, 0, 0, 0]


def test_measured_state_follows_and_rate_limits():
    measured = MeasuredState(MODEL, max_rate=10.0)
    assert measured.due(0.0) and not measured.due(0.05) and measured.due(0.1001)
    assert (measured.received, measured.taken) == (3, 2)
    rows, _ = trajectory(9)
    for row in rows:
        sol = MODEL.solve(PlatformState.from_array(row.copy()), parts=False)
        state, icond = measured.solve(sol.q, sol.qd)
        np.testing.assert_allclose(state.orientation, row[Column.ORIENTATION], atol=1e-9)
        np.testing.assert_allclose(state.angular_velocity, row[Column.ANGULAR_VELOCITY], atol=1e-8)
        assert icond == pytest.approx(sol.inverse_condition, rel=1e-9)
    measured.history.add(100, sol.q)
    assert measured.tracking_error(90, sol.q + [0, 0, 0.003, 0]) == pytest.approx(0.003)
    with pytest.raises(ValueError, match='unreachable'):
        measured.solve(np.array([0.4, 5.0, 0.4, 0.4]))
    assert MeasuredState(MODEL).tracking_error(0, sol.q) != MeasuredState(MODEL).tracking_error(
        0, sol.q)                            # NaN: no command yet


# ---------------------------------------------------------------------- watchdog
def test_watchdog_trajectory_status_leaves_setpoint_counters():
    dog = Watchdog(CONFIG)
    assert dog.trajectory(error='point 3: bad') and dog.level == ERROR
    assert dog.reason == 'trajectory rejected: point 3: bad'
    assert dog.trajectory(warning='point 1: near singular') and dog.level == WARN
    assert dog.trajectory() and dog.level == OK
    keys = dict(dog.key_values())
    assert (keys['trajectories_converted'], keys['trajectories_rejected']) == ('2', '1')
    assert (keys['setpoints_received'], keys['setpoints_rejected']) == ('0', '0')


def test_watchdog_measured_problem_is_a_warn_note_until_cleared():
    dog = Watchdog(CONFIG)
    sol = MODEL.solve(PlatformState.from_array(CURVE(np.array([1.0])).data[0].copy()))
    dog.judge(sol.q, sol.qd, sol.tau, sol.det_jacobian, sol.inverse_condition)
    assert dog.level == OK
    assert dog.measured('measured state: lacks act2') and dog.level == WARN
    dog.judge(sol.q, sol.qd, sol.tau, sol.det_jacobian, sol.inverse_condition)
    assert dog.level == WARN and 'lacks act2' in dog.reason
    dog.measured(None, 0.05, 0.001)
    dog.judge(sol.q, sol.qd, sol.tau, sol.det_jacobian, sol.inverse_condition)
    assert dog.level == OK
    keys = dict(dog.key_values())
    assert keys['measured_inverse_condition'] == '0.05' and keys['tracking_error'] == '0.001'


def test_watchdog_measured_problem_shows_in_the_status_while_stale():
    dog = Watchdog(CONFIG)
    sol = MODEL.solve(PlatformState.from_array(CURVE(np.array([1.0])).data[0].copy()))
    dog.judge(sol.q, sol.qd, sol.tau, sol.det_jacobian, sol.inverse_condition, now=0.0)
    dog.published()
    assert dog.check_stale(CONFIG.stale_timeout + 1.0) and 'stale input' in dog.reason
    assert dict(dog.key_values())['measured_problem'] == ''
    assert not dog.measured('measured state: lacks act2')       # the reason stays stale
    assert 'stale input' in dog.reason
    assert dict(dog.key_values())['measured_problem'] == 'measured state: lacks act2'
    dog.measured(None, 0.05, 0.001)
    assert dict(dog.key_values())['measured_problem'] == ''
