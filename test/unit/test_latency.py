"""
The lateness bound (``max_latency``) without ROS: what is late, what is counted, the status.

A set is late when its stamp is older than now - max_latency when taken or once solved;
late sets are counted, WARN the status at once if it was OK and leave one
note for the next set served; 0 is off.
"""

import math

import numpy as np
import pytest
from upspru_dynamics.core.units import NS_PER_S
from upspru_dynamics.logic.dynamics_node_parameters import TABLE
from upspru_dynamics.logic.latency import LatenessBound
from upspru_dynamics.logic.watchdog import ERROR, OK, WARN, Watchdog

NOW = 1_800_000_000 * NS_PER_S + 123_456_789


def test_off_by_default_serves_every_stamp():
    bound = LatenessBound()
    assert bound.max_ns == 0
    for stamp in (0, NOW - 3600 * NS_PER_S, NOW, NOW + NS_PER_S):
        assert bound.check(stamp, NOW) is None
    assert bound.late == 0 and bound.take_notes() == ()


def test_a_set_older_than_now_minus_max_latency_is_late():
    bound = LatenessBound(0.1)
    assert bound.max_ns == 100_000_000
    assert bound.check(NOW - 100_000_000, NOW) is None          # exactly at the bound
    assert bound.check(NOW - 99_999_999, NOW) is None
    assert bound.check(NOW + NS_PER_S, NOW) is None             # from the future: not late
    reason = bound.check(NOW - 100_000_001, NOW)
    assert reason is not None and 'max_latency 0.1 s' in reason and 'not served' in reason
    assert bound.check(NOW - 5 * NS_PER_S, NOW).startswith('setpoint 5.000000 s old')
    assert bound.late == 2 and bound.pending == 2


def test_notes_say_the_count_once_and_reset():
    bound = LatenessBound(0.01)
    for k in range(3):
        bound.check(NOW - NS_PER_S - k, NOW)
    assert bound.take_notes() == ('3 setpoint(s) late (older than max_latency): '
                                  'not served',)
    assert bound.take_notes() == ()
    assert bound.late == 3


def test_reconfigure_keeps_the_counts_and_zero_turns_it_off():
    bound = LatenessBound(0.5)
    bound.check(NOW - NS_PER_S, NOW)
    bound.configure(0.0)
    assert bound.max_ns == 0 and bound.check(NOW - 9 * NS_PER_S, NOW) is None and bound.late == 1
    bound.configure(10.0)
    assert bound.max_ns == 10 * NS_PER_S and bound.check(NOW - 9 * NS_PER_S, NOW) is None


@pytest.mark.parametrize('max_latency', [1e-9, 0.1, 10.0])
def test_nanoseconds_round_not_truncate(max_latency):
    assert LatenessBound(max_latency).max_ns == round(max_latency * 1e9)


def test_warn_raises_ok_only_and_the_next_served_set_carries_the_note():
    watchdog = Watchdog()
    watchdog.judge(*_good_solution(), now=0.0)
    assert watchdog.level == OK
    bound = LatenessBound(0.1)
    reason = bound.check(NOW - NS_PER_S, NOW)
    assert watchdog.late(reason) is True
    assert (watchdog.level, watchdog.reason) == (WARN, reason)
    assert watchdog.late(reason) is False                       # already WARN
    received = watchdog.setpoints_received
    watchdog.judge(*_good_solution(), now=0.1, notes=bound.take_notes())
    assert watchdog.level == WARN and 'late' in watchdog.reason
    assert watchdog.setpoints_received == received + 1           # only the served one
    watchdog.judge(*_good_solution(), now=0.2, notes=bound.take_notes())
    assert watchdog.level == OK


def test_warn_leaves_an_error_alone():
    watchdog = Watchdog()
    watchdog.reject('bad', 0.0)
    assert watchdog.late('late') is False
    assert (watchdog.level, watchdog.reason) == (ERROR, 'bad')


def test_the_parameter_is_0_to_10_seconds_default_off():
    param = TABLE['max_latency']
    assert param.default == 0.0 and type(param.default) is float
    assert param.allowed == '[0, 10]'
    for value in (0.0, 1e-6, 10.0):
        assert param.check(value) is None, value
    for value in (-1e-9, 10.000001, math.inf, math.nan):
        problem = param.check(value)
        assert problem is not None and "'max_latency'" in problem, value


def _good_solution():
    """(q, qd, tau, det, inverse condition) of a setpoint well inside every limit."""
    return (np.full(4, 0.45), np.zeros(4), np.zeros(4), 1.0, 0.5)
