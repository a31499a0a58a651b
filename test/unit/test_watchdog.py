"""Unit tests of the singularity watchdog (pure logic) and the two syncs (exact, latest)."""

import math

import numpy as np
import pytest
from upspru_dynamics.core.state import Column, PlatformState
from upspru_dynamics.logic.losses import SequenceGaps
from upspru_dynamics.logic.sync import ACCEL, ExactSync, LatestSync, POSE, TWIST
from upspru_dynamics.logic.watchdog import ERROR, OK, WARN, Watchdog, WatchdogConfig

Q_MID = np.array([0.45, 0.45, 0.45, 0.45])
TAU = np.array([0.05, 0.001, 0.001, 0.001])
ZERO = np.zeros(4)


def judge(wd, icond, q=Q_MID, tau=TAU, now=0.0, notes=()):
    wd.judge(q, ZERO, tau, 1e-3, icond, now=now, notes=notes)
    return wd.level


def test_levels_by_inverse_condition():
    wd = Watchdog()
    assert judge(wd, 0.05) == OK
    assert judge(wd, 0.009) == WARN
    assert judge(wd, 0.003) == ERROR
    assert 'singular' in wd.reason
    assert wd.setpoints_rejected == 1 and wd.setpoints_received == 3


def test_singular_error_clears_only_past_hysteresis():
    wd = Watchdog(WatchdogConfig(error_threshold=0.004, hysteresis=0.2))
    assert judge(wd, 0.0039) == ERROR
    assert judge(wd, 0.0045) == ERROR          # above error, below 0.0048
    assert 'hysteresis' in wd.reason
    assert judge(wd, 0.0047) == ERROR
    assert judge(wd, 0.0049) == WARN           # past 0.004 * 1.2, still below warn
    assert judge(wd, 0.0045) == WARN           # no latch when approaching from above
    assert judge(wd, 0.02) == OK


def test_reject_latches_singular_pose():
    wd = Watchdog()
    assert wd.reject('singular pose', det_jacobian=0.0, inverse_condition=1e-17)
    assert wd.singular_latched
    assert judge(wd, 0.0045) == ERROR
    rejected = wd.setpoints_rejected
    assert not wd.reject('non-finite input: position[z] = nan')     # ERROR already
    assert wd.level == ERROR and wd.reason == 'non-finite input: position[z] = nan'
    assert wd.setpoints_rejected == rejected + 1 and wd.setpoints_received == 3
    assert math.isnan(wd.inverse_condition) and math.isnan(wd.q_min)


def test_reject_from_ok_is_a_change_and_counts():
    wd = Watchdog()
    assert judge(wd, 0.05) == OK
    assert wd.reject('wrong frame', now=1.0) is True
    assert (wd.level, wd.reason) == (ERROR, 'wrong frame')
    assert (wd.setpoints_received, wd.setpoints_rejected) == (2, 1)
    assert not wd.singular_latched                 # no singularity measure: no latch
    assert judge(wd, 0.05) == OK


def test_joint_limits_and_margin():
    wd = Watchdog()
    assert judge(wd, 0.05, q=np.array([0.45, 0.59, 0.45, 0.45])) == ERROR
    assert 'joint 1' in wd.reason
    assert judge(wd, 0.05, q=np.array([0.45, 0.45, 0.324, 0.45])) == WARN
    assert 'joint 2' in wd.reason and 'joint_margin' in wd.reason
    assert judge(wd, 0.05, q=np.array([0.326, 0.45, 0.45, 0.574])) == OK


def test_effort_limit_and_non_finite_result():
    wd = Watchdog(WatchdogConfig(effort_limit=1.0))
    assert judge(wd, 0.05, tau=np.array([0.0, -1.5, 0.0, 0.0])) == ERROR
    assert 'effort_limit' in wd.reason
    assert judge(wd, 0.05, tau=np.array([0.0, math.nan, 0.0, 0.0])) == ERROR
    assert 'non-finite' in wd.reason
    assert judge(wd, math.nan) == ERROR


def test_notes_and_drops_warn():
    wd = Watchdog()
    assert judge(wd, 0.05, notes=('twist counted as zero',)) == WARN
    assert judge(wd, 0.05) == OK
    assert wd.dropped(2) is True and wd.level == WARN
    assert judge(wd, 0.05) == WARN and '2 partial' in wd.reason
    assert judge(wd, 0.05) == OK
    assert wd.setpoints_dropped == 2


def test_losses_warn_until_a_setpoint_without_new_losses():
    wd = Watchdog()
    assert judge(wd, 0.05) == OK
    assert wd.lost(3) is True and wd.level == WARN and '3 setpoint(s) lost' in wd.reason
    assert not wd.lost(2)                          # WARN already
    assert judge(wd, 0.05) == WARN and '5 setpoint(s) lost' in wd.reason
    assert judge(wd, 0.05) == OK
    assert dict(wd.key_values())['setpoints_lost'] == '5'
    assert judge(wd, 0.003) == ERROR
    assert not wd.lost(1) and wd.level == ERROR    # an ERROR stays; the loss is counted
    assert wd.setpoints_lost == 6


def test_stale_only_after_commands_flowed():
    wd = Watchdog(WatchdogConfig(stale_timeout=0.5))
    assert not wd.check_stale(10.0)
    judge(wd, 0.05, now=1.0)
    assert not wd.check_stale(2.0)             # no command published yet
    wd.published()
    assert not wd.check_stale(1.4)
    assert wd.check_stale(1.6) and wd.level == WARN and 'stale' in wd.reason
    assert dict(wd.key_values())['stale'] == 'true'
    assert not wd.check_stale(5.0)             # reported once
    assert judge(wd, 0.05, now=5.1) == OK and not wd.stale


def _row(**fields):
    state = PlatformState(position=(0, 0, 0.45), orientation=(0, 0, 0.0871557, 0.9961947),
                          **fields)
    return state.data.copy()


@pytest.mark.parametrize('column', [Column.X, Column.Y, Column.VX, Column.VY, Column.AX,
                                    Column.AY])
def test_screen_planar_offsets(column):
    wd = Watchdog(WatchdogConfig(position_tolerance=1e-4))
    data = _row()
    data[column] = 5e-5
    assert wd.screen(data) is None and data[column] == 0.0
    data[column] = -2e-4
    assert 'off zero' in wd.screen(data)


def test_screen_quaternion_and_non_finite():
    wd = Watchdog()
    data = _row()
    data[Column.ORIENTATION] *= 1.000001
    assert wd.screen(data) is None
    assert abs(np.linalg.norm(data[Column.ORIENTATION]) - 1.0) < 1e-15
    data[Column.ORIENTATION] *= 2.0
    assert 'norm' in wd.screen(data)
    for value in (math.nan, math.inf, -math.inf):
        data = _row()
        data[Column.MX] = value
        assert 'external_moment[x]' in wd.screen(data)


def test_key_values_carry_the_interface_keys():
    keys = dict(Watchdog().key_values())
    for key in ('inverse_condition', 'det_jacobian', 'q_min', 'q_max', 'reason',
                'setpoints_received', 'commands_published', 'setpoints_rejected'):
        assert key in keys


def test_configure_keeps_counters():
    wd = Watchdog()
    judge(wd, 0.05)
    wd.configure(warn_threshold=0.1)
    assert judge(wd, 0.05) == WARN and wd.setpoints_received == 2


# ------------------------------------------------------------------- ExactSync
def test_sync_completes_on_same_stamp_in_any_order():
    sync = ExactSync(100)
    assert sync.add(TWIST, 10, 't') is None
    assert sync.add(ACCEL, 10, 'a') is None
    assert sync.add(POSE, 10, 'p') == ['p', 't', 'a']
    assert not sync.pending and sync.take_dropped() == 0


def test_sync_drops_old_and_mismatched_partial_sets():
    sync = ExactSync(100)
    sync.add(POSE, 10, 'p')
    sync.add(TWIST, 11, 't')                     # mismatched stamp
    sync.add(ACCEL, 10, 'a')                     # 10 incomplete: no twist at 10
    assert len(sync.pending) == 2
    for slot in (POSE, TWIST, ACCEL):
        done = sync.add(slot, 20, slot)
    assert done == [POSE, TWIST, ACCEL]
    assert sync.take_dropped() == 2 and not sync.pending   # 10 and 11 are older than served
    assert sync.add(POSE, 15, 'late') is None and sync.take_dropped() == 1
    sync.add(POSE, 30, 'p')
    sync.add(POSE, 200, 'p')                     # 30 is now > 100 ns behind the newest
    assert list(sync.pending) == [200] and sync.take_dropped() == 1
    assert sync.add(TWIST, 50, 't') is None and sync.take_dropped() == 1


def test_sync_is_bounded():
    sync = ExactSync(10 ** 12, capacity=8)
    for stamp in range(100):
        sync.add(POSE, stamp, 'p')
    assert len(sync.pending) == 8
    assert sync.take_dropped() == 92


def test_sync_exact_has_no_notes_and_counts_partial_sets():
    sync = ExactSync(100)
    sync.add(POSE, 10, 'p')
    sync.add(TWIST, 11, 't')
    assert sync.partial_sets == 2 and sync.notes == ()


# ------------------------------------------------------------------ LatestSync
def test_latest_serves_each_pose_with_what_is_held():
    sync = LatestSync(100)
    assert sync.add(TWIST, 5, 't5') is None and sync.add(ACCEL, 7, 'a7') is None
    assert sync.add(POSE, 50, 'p50') == ['p50', 't5', 'a7'] and sync.notes == ()
    assert sync.add(POSE, 50, 'again') == ['again', 't5', 'a7']       # every pose is served
    sync.add(TWIST, 60, 't60')
    assert sync.add(POSE, 55, 'p55') == ['p55', 't60', 'a7']          # from the future: used
    assert sync.partial_sets == 0 and sync.take_dropped() == 0 and sync.dropped == 0


def test_latest_counts_missing_or_old_as_zero_with_a_note():
    sync = LatestSync(100)
    assert sync.add(POSE, 0, 'p') == ['p', None, None]
    assert len(sync.notes) == 2 and 'twist' in sync.notes[0] and 'accel' in sync.notes[1]
    sync.add(TWIST, 1000, 't')
    sync.add(ACCEL, 1000, 'a')
    assert sync.add(POSE, 1100, 'p') == ['p', 't', 'a'] and sync.notes == ()   # age = max
    assert sync.add(POSE, 1101, 'p') == ['p', None, None]                      # 1 ns beyond
    sync.add(ACCEL, 1101, 'a2')
    assert sync.add(POSE, 1101, 'p') == ['p', None, 'a2']
    assert sync.notes == ('twist missing or older than max_setpoint_age: counted as zero',)
    sync.reset()
    assert sync.add(POSE, 1101, 'p') == ['p', None, None]


# ---------------------------------------------------------------- SequenceGaps
def test_sequence_gaps_count_what_one_publisher_skipped():
    publishers = [1]
    gaps = SequenceGaps(lambda: publishers[0])
    assert [gaps.take(s) for s in (1, 2, 3, 7, 8, 10)] == [0, 0, 0, 3, 0, 1]
    assert gaps.lost == 4
    assert gaps.take(1) == 0 and gaps.take(5) == 3          # a restarted publisher
    assert gaps.lost == 7 and gaps.unattributed == 0


def test_sequence_gaps_with_two_publishers_are_not_guessed():
    gaps = SequenceGaps(lambda: 2)
    assert [gaps.take(s) for s in (40, 3, 41, 4, 50)] == [0, 0, 0, 0, 0]
    assert gaps.lost == 0 and gaps.unattributed == 2       # 3 -> 41 and 4 -> 50
