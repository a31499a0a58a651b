"""
The payload fed forward and its ramp, against the core's loaded robots.

During a ramp the torque must be the robot carrying the payload whose
standard parameters lie on the straight line from the old to the new one,
at the ramp's share: checked against ``RobotModel.with_payload`` of that
payload, solved on its own.
"""

import numpy as np
import pytest
from upspru_dynamics import RobotModel
from upspru_dynamics.core.payload import NONE, Payload
from upspru_dynamics.core.trajectory import reference_example
from upspru_dynamics.logic.payload_feed import PayloadFeed

LOAD = Payload.of(1.5, (0.03, -0.02, 0.05), [0.01, 0.012, 0.015])
OTHER = Payload.of(0.6, (-0.02, 0.04, 0.1), [0.004, 0.003, 0.002])
MS = 1_000_000


@pytest.fixture(scope='module')
def states():
    """Return the reference example at 1 kHz (a batch)."""
    return reference_example().sample(1000.0)[1]


def test_no_change_is_bit_for_bit(states):
    """Check the feed without a change solves exactly as the model does."""
    robot = RobotModel.default()
    feed = PayloadFeed(robot.with_payload(0.0), LOAD, 0.5)
    for k in (0, 100, 700):
        a = feed.solve(states[k], k * MS, True)
        b = robot.with_payload(LOAD).solve(states[k], parts=True)
        assert np.array_equal(a.flat, b.flat)


@pytest.mark.parametrize('parts', [False, True])
def test_a_ramp_is_the_payload_on_the_straight_line(states, parts):
    """Check the torque at each share against the interpolated payload's robot."""
    robot = RobotModel.default()
    feed = PayloadFeed(robot, NONE, 0.5)
    feed.solve(states[0], 0, parts)
    feed.change(LOAD)
    for k in (10, 100, 260, 509, 510, 800):
        stamp = k * MS
        sol = feed.solve(states[k], stamp, parts)
        share = min((k - 10) / 500.0, 1.0)
        between = Payload.from_standard(share * LOAD.standard())
        want = robot.with_payload(between).solve(states[k], parts=parts)
        np.testing.assert_allclose(sol.tau, want.tau, rtol=1e-12, atol=1e-15)
        assert np.array_equal(sol.q, want.q)
        assert feed.carried(stamp).mass == pytest.approx(1.5 * share)
        if parts:
            np.testing.assert_allclose(sol.tau_parts['platform']['gravity'],
                                       want.tau_parts['platform']['gravity'], rtol=1e-12,
                                       atol=1e-15)
    assert not feed.ramping


def test_no_command_jumps_more_than_the_ramp_allows(states):
    """Check every step of the torque during a ramp is the motion's plus share x the change."""
    robot = RobotModel.default()
    feed = PayloadFeed(robot, NONE, 0.5)
    before = [feed.solve(states[k], k * MS, False).tau for k in range(100)]
    feed.change(LOAD)
    during = [feed.solve(states[k], k * MS, False).tau for k in range(100, 700)]
    bare = robot.solve_batch(states[100:700], parts=False).tau
    loaded = robot.with_payload(LOAD).solve_batch(states[100:700], parts=False).tau
    step = np.abs(np.diff(np.array(during), axis=0))
    allowed = np.abs(np.diff(bare, axis=0)) + np.abs(np.diff(loaded, axis=0)) \
        + np.abs(loaded - bare).max(axis=0) / 500.0 * 1.0001
    assert np.all(step <= allowed + 1e-15)
    # without the ramp (transition_time 0) the first command steps by the payload's torque
    feed = PayloadFeed(robot, NONE, 0.0)
    feed.solve(states[99], 99 * MS, False)
    feed.change(LOAD)
    jump = np.abs(feed.solve(states[100], 100 * MS, False).tau - before[-1])
    assert jump.max() > 100 * step.max()


def test_a_change_during_a_ramp_starts_where_it_is(states):
    """Check a second change mid-ramp goes on from the payload then carried."""
    robot = RobotModel.default()
    feed = PayloadFeed(robot, NONE, 0.2)
    feed.solve(states[0], 0, False)
    feed.change(LOAD)
    feed.solve(states[1], 1 * MS, False)
    feed.solve(states[101], 101 * MS, False)               # halfway
    middle = feed.carried(101 * MS)
    assert middle.mass == pytest.approx(0.75)
    feed.change(OTHER)
    sol = feed.solve(states[102], 102 * MS, False)
    want = robot.with_payload(middle).solve(states[102], parts=False)
    np.testing.assert_allclose(sol.tau, want.tau, rtol=1e-12, atol=1e-15)
    sol = feed.solve(states[402], 402 * MS, False)
    np.testing.assert_allclose(sol.tau, robot.with_payload(OTHER).solve(
        states[402], parts=False).tau, rtol=1e-12, atol=1e-15)
    assert feed.changes == 2
