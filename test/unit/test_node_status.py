"""
dynamics_node's status without ROS.

``serving.status_values`` (keys and order), the loss attribution, and the
measured pose's singularity WARN (``Watchdog.measured_pose``).
"""

import math

from devkit import expected
import numpy as np
from upspru_dynamics.logic.losses import SequenceGaps
from upspru_dynamics.logic.marker_pose import MARKER_REACH, MarkerPose
from upspru_dynamics.logic.serving import loss_attribution, Server, status_values
from upspru_dynamics.logic.sync import configured_sync, ExactSync, LatestSync, partial_set_bound
from upspru_dynamics.logic.watchdog import OK, WARN, Watchdog, WatchdogConfig


def gaps_with(lost=0, unattributed=0, publishers=1):
    """Return a SequenceGaps that saw ``lost`` samples lost and ``unattributed`` gaps."""
    gaps = SequenceGaps(lambda: publishers)
    seq = 1
    gaps.take(seq)
    if lost:
        seq += lost + 1
        gaps.take(seq)
    for _ in range(unattributed):
        gaps.publishers = lambda: 2
        seq += 2
        gaps.take(seq)
    return gaps


def test_loss_attribution_says_when_the_count_cannot_be_trusted():
    one = [('pose', 1), ('twist', 1)]
    assert loss_attribution(False, one, [gaps_with(), gaps_with()]) == \
        'not counted (sequence numbers need the lean loop)'
    assert loss_attribution(True, [('pose', 2), ('twist', 1)], [gaps_with(), gaps_with()]) == \
        'cannot attribute gaps: publishers 2 on setpoint/pose'
    assert loss_attribution(True, one, [gaps_with(unattributed=3), gaps_with()]) == \
        '3 gap(s) not counted (several publishers were matched)'
    assert loss_attribution(True, one, [gaps_with(lost=4), gaps_with()]) == \
        'sequence gaps, one publisher per topic'


def test_status_values_in_order_after_the_watchdog_keys():
    watchdog = Watchdog()
    gaps = [gaps_with(lost=2), gaps_with(lost=5)]
    values = status_values(
        watchdog, late=7, partial_sets=3, joint_states_received=11, gaps=gaps, dds_lost=1,
        lean=True, publishers=[('pose', 1), ('twist', 1), ('joint_states', 0)],
        subscribers=[('actuator_command_subscribers', 2)], lifecycle_state='active',
        inactive=4, node='/ns/dynamics_node')
    head = watchdog.key_values()
    assert values[:len(head)] == head
    assert values[len(head):] == [
        ('setpoints_late', '7'), ('partial_sets', '3'), ('joint_states_received', '11'),
        ('messages_lost', '7'), ('loss_attribution', 'sequence gaps, one publisher per topic'),
        ('dds_messages_lost', '1'), ('pose_publishers', '1'), ('twist_publishers', '1'),
        ('joint_states_publishers', '0'), ('actuator_command_subscribers', '2'),
        ('lifecycle_state', 'active'), ('setpoints_inactive', '4'),
        ('node', '/ns/dynamics_node')]


def test_only_the_counted_topics_decide_the_attribution():
    """A second publisher on an input without sequence-gap counting does not matter."""
    values = dict(status_values(
        Watchdog(), late=0, partial_sets=0, joint_states_received=0, gaps=[gaps_with()],
        dds_lost=0, lean=True, publishers=[('pose', 1), ('joint_states', 2)], subscribers=[],
        lifecycle_state='active', inactive=0, node='/n'))
    assert values['loss_attribution'] == 'sequence gaps, one publisher per topic'


def test_measured_pose_below_warn_threshold_warns_and_clears():
    watchdog = Watchdog(WatchdogConfig(warn_threshold=0.05, error_threshold=0.02))
    assert watchdog.measured_pose(0.03, 1e-4)
    assert watchdog.level == WARN
    assert watchdog.reason == ('measured pose near singular: inverse condition 0.03 below '
                               'warn_threshold 0.05')
    assert watchdog.measured_inverse_condition == 0.03 and watchdog.tracking_error == 1e-4
    assert watchdog.measured_pose(0.2)                  # the pose is clear again: OK
    assert watchdog.level == OK and watchdog.measured_problem is None
    assert watchdog.measured_inverse_condition == 0.2 and math.isnan(watchdog.tracking_error)


def test_measured_pose_at_the_threshold_is_fine():
    watchdog = Watchdog(WatchdogConfig(warn_threshold=0.05, error_threshold=0.02))
    assert not watchdog.measured_pose(0.05, 0.0)
    assert watchdog.level == OK and watchdog.measured_problem is None


def test_marker_pose_keeps_the_last_drawable_pose():
    markers = MarkerPose()
    assert markers.take([0.0, 0.0, math.nan], [0.0, 0.0, 0.0, 1.0]) is None     # none yet
    good = ([0.0, 0.0, 0.45], [0.0, 0.0, 0.0, 1.0])
    assert markers.take(*good) == good
    for position, orientation in (([0.0, 0.0, math.inf], [0.0, 0.0, 0.0, 1.0]),
                                  ([0.0, 0.0, 0.45], [0.0, 0.0, 0.0, 0.49]),    # |q| < 0.5
                                  ([0.0, 0.0, 0.45], [0.0, 0.0, 0.0, 2.01]),    # |q| > 2
                                  ([0.0, MARKER_REACH + 1e-9, 0.45], [0.0, 0.0, 0.0, 1.0])):
        assert markers.take(position, orientation) == good, (position, orientation)
    edge = ([0.0, -MARKER_REACH, 0.45], [0.0, 0.0, 0.0, 2.0])      # on the bounds: drawn
    assert markers.take(*edge) == edge


def test_configured_sync_keeps_a_sync_of_its_policy():
    exact = configured_sync(None, 'exact', 100_000_000)
    assert type(exact) is ExactSync and exact.max_age == 100_000_000
    assert exact.capacity == partial_set_bound(100_000_000) == 32
    same = configured_sync(exact, 'exact', 1_000_000_000)       # a new max_setpoint_age
    assert same is exact and exact.max_age == 1_000_000_000 and exact.capacity == 320
    latest = configured_sync(exact, 'latest', 5)
    assert type(latest) is LatestSync and latest.max_age == 5
    assert configured_sync(latest, 'latest', 7) is latest and latest.max_age == 7


def test_effort_follows_effort_mode():
    model = expected.default_model()
    server = Server(model, Watchdog())
    sol = expected.owed(expected.reference_rows(count=3)[1])
    server.configure(model, 'base', 'hold', 'motor_torque', False)
    assert np.array_equal(server.effort_of(sol), sol.tau) and server.effort_scale == 1.0
    server.configure(model, 'base', 'hold', 'joint_force', False)
    assert np.array_equal(server.effort_of(sol), sol.force) and not np.allclose(sol.force, sol.tau)
    assert server.effort_scale == model.transmission
