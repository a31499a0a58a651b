"""
demo_setpoints' schedule without ROS (``logic.schedule``): the stamps and rows, the re-timing.

The stamps are checked against the rule written out here: the first row
held one period apart until the loop is closed and ``hold`` more, then each
row at its offset, cycle after cycle; the first answer moves a schedule far
behind the clock forward, only while it is at rest.
"""

import pytest
from upspru_dynamics.logic.schedule import Schedule, START_LAG_NS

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


def test_a_bad_schedule_says_why():
    with pytest.raises(ValueError, match='offsets from 0'):
        Schedule([MS], CYCLE, MS, 0, T0)
    with pytest.raises(ValueError, match='period_ns > 0'):
        Schedule(OFFSETS, CYCLE, 0, 0, T0)
