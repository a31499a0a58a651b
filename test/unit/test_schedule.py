"""
demo_setpoints' schedule without ROS (``logic.schedule``): the stamps and rows, the re-timing.

The stamps are checked against the rule written out here: the first row
held one period apart until the loop is closed and ``hold`` more, then each
row at its offset, cycle after cycle; the first answer moves a schedule far
behind the clock forward, only while it is at rest; a loop that fell
silent catches the schedule up to the clock (at rest it moves, in the
motion it skips to the row of the clock's time, counting the rows skipped);
the lag behind the clock is said once past its bound and again at each
doubling.
"""

import pytest
from upspru_dynamics.logic.schedule import LAG_WARN, LagWatch, Schedule, START_LAG_NS

MS = 1_000_000
OFFSETS = [0, 1 * MS, 2 * MS, 4 * MS]        # a cycle of four rows (the last 2 ms long)
CYCLE = 6 * MS
T0 = 1_000_000 * MS


def take(plan, n):
    """(stamp, row) of the next ``n`` setpoints."""
    out = []
    for _ in range(n):
        out.append((plan.stamp, plan.row))
        plan.advance()
    return out


def test_at_rest_until_the_loop_is_closed_and_the_hold_then_the_rows_cycle():
    plan = Schedule(OFFSETS, CYCLE, MS, 3 * MS, T0)
    assert take(plan, 3) == [(T0, 0), (T0 + MS, 0), (T0 + 2 * MS, 0)]
    plan.loop_closed()                          # the motion starts 3 ms from here
    plan.loop_closed()                          # once
    start = T0 + 3 * MS + 3 * MS
    assert plan.start == start
    assert take(plan, 3) == [(T0 + 3 * MS, 0), (T0 + 4 * MS, 0), (T0 + 5 * MS, 0)]
    assert take(plan, 9) == [(start, 0), (start + MS, 1), (start + 2 * MS, 2),
                             (start + 4 * MS, 3), (start + CYCLE, 0), (start + CYCLE + MS, 1),
                             (start + CYCLE + 2 * MS, 2), (start + CYCLE + 4 * MS, 3),
                             (start + 2 * CYCLE, 0)]
    clamp = Schedule(OFFSETS, CYCLE, 2 * MS, 3 * MS, T0)       # a hold not a whole period
    clamp.loop_closed()
    assert take(clamp, 4) == [(T0, 0), (T0 + 2 * MS, 0), (T0 + 3 * MS, 0), (T0 + 4 * MS, 1)]


def test_the_first_answer_moves_a_schedule_far_behind_the_clock_only_at_rest():
    plan = Schedule(OFFSETS, CYCLE, MS, 2000 * MS, T0)
    take(plan, 5)
    plan.loop_closed()
    stamp, start = plan.stamp, plan.start
    assert plan.retime(stamp + START_LAG_NS) == 0 and plan.stamp == stamp    # a lag kept
    shift = 1500 * MS
    assert plan.retime(stamp + shift) == shift
    assert (plan.stamp, plan.start, plan.row) == (stamp + shift, start + shift, 0)
    assert take(plan, 2) == [(stamp + shift, 0), (stamp + shift + MS, 0)]  # on from there
    late = Schedule(OFFSETS, CYCLE, MS, 0, T0)
    late.loop_closed()
    take(late, 2)                               # the motion has started: never moved
    assert not late.at_rest and late.retime(T0 + 10_000 * MS) == 0 and late.stamp == T0 + 2 * MS
    unclosed = Schedule(OFFSETS, CYCLE, MS, MS, T0)
    assert unclosed.retime(T0 + shift) == shift and unclosed.start is None


def test_catching_up_moves_the_rest_and_skips_rows_of_the_motion():
    plan = Schedule(OFFSETS, CYCLE, MS, 10 * MS, T0)
    plan.loop_closed()                          # the motion starts at T0 + 10 ms
    assert plan.catch_up(T0) == (0, 0) and plan.catch_up(T0 + MS, MS) == (0, 0)   # not behind
    assert plan.catch_up(T0 + 3 * MS) == (3 * MS, 0)                   # at rest: moved
    assert (plan.stamp, plan.start, plan.row) == (T0 + 3 * MS, T0 + 13 * MS, 0)
    take(plan, 10)                              # the rest held 10 ms, as before the move
    assert (plan.stamp, plan.row) == (T0 + 13 * MS, 0) and not plan.at_rest
    take(plan, 1)                               # row 1, at start + 1 ms, is next
    start = plan.start
    # the clock a cycle and 3.5 ms on: rows 1..3 of cycle 0 and 0..2 of cycle 1 skipped, the
    # next is row 3 of cycle 1 (its offset 4 ms the first >= 3.5 ms)
    now = start + CYCLE + 3 * MS + MS // 2
    assert plan.catch_up(now) == (start + CYCLE + 4 * MS - (start + MS), 6)
    assert (plan.stamp, plan.row, plan.cycle) == (start + CYCLE + 4 * MS, 3, 1)
    assert take(plan, 2) == [(start + CYCLE + 4 * MS, 3), (start + 2 * CYCLE, 0)]
    # past the last row of a cycle: the first row of the next
    assert plan.catch_up(start + 3 * CYCLE - 1) == (CYCLE - MS, 3)       # rows 1..3 skipped
    assert (plan.stamp, plan.row) == (start + 3 * CYCLE, 0)
    # exactly on a row: that row
    assert plan.catch_up(start + 3 * CYCLE + 2 * MS) == (2 * MS, 2)
    assert plan.row == 2


def test_the_lag_behind_the_clock_is_said_past_its_bound_and_at_each_doubling():
    watch = LagWatch()
    assert watch.bound == LAG_WARN == 0.1
    assert watch.observe(-0.0005) is None and watch.observe(0.09) is None
    severity, text = watch.observe(0.15)
    assert severity == 'warn' and '0.150 s behind the clock' in text and 'max_latency' in text
    assert watch.observe(0.29) is None                     # less than twice the last said
    assert watch.observe(0.31)[0] == 'warn'
    assert watch.observe(0.06) is None                     # not yet under half the bound
    severity, text = watch.observe(0.001)
    assert severity == 'info' and 'back within 1.0 ms' in text
    assert watch.observe(0.001) is None and watch.worst == 0.31
    assert watch.observe(0.12)[0] == 'warn'                # said again after coming back


def test_a_bad_schedule_says_why():
    with pytest.raises(ValueError, match='offsets from 0'):
        Schedule([MS], CYCLE, MS, 0, T0)
    with pytest.raises(ValueError, match='period_ns > 0'):
        Schedule(OFFSETS, CYCLE, 0, 0, T0)
