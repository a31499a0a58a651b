"""msg_adapters.joint_state: JointState commands by name; fill_pose: a pose into a PoseStamped."""

from functools import partial

from devkit.integration_topics import joint_state
from geometry_msgs.msg import PoseStamped
import msg_adapters as adapt
from msg_adapters.trajectory import fill_pose
import pytest

NAMES = ('act0', 'act1', 'act2', 'act3')


_msg = partial(joint_state, stamp=(12, 345))


def values(cmd):
    return cmd.stamp_ns, cmd.stamp, cmd.q, cmd.qd, cmd.effort


def test_in_order_and_reordered_by_name():
    got = adapt.command_values(_msg(NAMES, [1, 2, 3, 4], [5, 6, 7, 8], [9, 10, 11, 12]), NAMES)
    assert values(got) == (12_000_000_345, (12, 345), [1, 2, 3, 4], [5, 6, 7, 8],
                           [9, 10, 11, 12])
    names = ('act2', 'act0', 'act3', 'act1')
    got = adapt.command_values(_msg(names, [3, 1, 4, 2], [7, 5, 8, 6], [11, 9, 12, 10]), NAMES)
    assert values(got)[2:] == ([1, 2, 3, 4], [5, 6, 7, 8], [9, 10, 11, 12])


def test_empty_velocity_and_effort_are_zero():
    got = adapt.command_values(_msg(NAMES, [1, 2, 3, 4]), NAMES)
    assert got.qd == [0.0] * 4 and got.effort == [0.0] * 4


@pytest.mark.parametrize('msg, reason', [
    (_msg(('act0', 'act1', 'act2', 'x'), [1, 2, 3, 4]), 'are not the joints'),
    (_msg(NAMES[:3], [1, 2, 3]), 'are not the joints'),
    (_msg(('act0', 'act0', 'act1', 'act2'), [1, 2, 3, 4]), 'are not the joints'),
    (_msg(NAMES, [1, 2, 3]), '^position has 3 values for 4 names$'),
    (_msg(NAMES, [1, 2, 3, 4], effort=[1, 2]), '^effort has 2 values for 4 names$'),
    (_msg(NAMES, []), '^position has 0 values for 4 names$'),
])
def test_wrong_names_or_lengths_say_why(msg, reason):
    with pytest.raises(ValueError, match=reason):
        adapt.command_values(msg, NAMES)


def test_fill_pose():
    msg = PoseStamped()
    msg.pose.position.x = 5.0
    fill_pose(msg, (7, 8), 'base', (0.0, 0.0, 0.42), (0.1, -0.2, 0.3, 0.9))
    p, o = msg.pose.position, msg.pose.orientation
    assert (p.x, p.y, p.z) == (0.0, 0.0, 0.42)
    assert (o.x, o.y, o.z, o.w) == (0.1, -0.2, 0.3, 0.9)
    assert (msg.header.stamp.sec, msg.header.stamp.nanosec, msg.header.frame_id) == \
        (7, 8, 'base')
