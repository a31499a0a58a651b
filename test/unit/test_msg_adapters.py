"""msg_adapters alone: messages -> PlatformState data; results -> JointState, breakdown, status."""

from builtin_interfaces.msg import Time
import geometry_msgs.msg as geometry_msgs
import msg_adapters as adapt
import numpy as np
from upspru_dynamics import BODIES, CAUSES, RobotModel
from upspru_dynamics.core.state import Column, PlatformState, WIDTH
from upspru_dynamics.core.trajectory import reference_example


def _vec(v, values):
    v.x, v.y, v.z = (float(x) for x in values)


def test_fill_setpoint_is_the_inverse_of_the_into_functions():
    row = np.arange(1.0, WIDTH + 1.0)
    msgs = geometry_msgs.PoseStamped(), geometry_msgs.TwistStamped(), geometry_msgs.AccelStamped()
    adapt.fill_setpoint(row, *msgs)
    data = np.zeros(WIDTH)
    for into, msg in zip((adapt.pose_into, adapt.twist_into, adapt.accel_into), msgs):
        into(msg, data)
    setpoint = slice(Column.POSE.start, Column.ACCEL.stop)
    assert data[setpoint].tolist() == row[setpoint].tolist()
    assert not data[setpoint.stop:].any()       # jerk and wrench are not setpoint fields


def test_setpoints_fill_the_state_layout():
    pose, twist = geometry_msgs.PoseStamped(), geometry_msgs.TwistStamped()
    accel, wrench = geometry_msgs.AccelStamped(), geometry_msgs.WrenchStamped()
    _vec(pose.pose.position, (1, 2, 3))
    o = pose.pose.orientation
    o.x, o.y, o.z, o.w = 4.0, 5.0, 6.0, 7.0
    _vec(twist.twist.linear, (8, 9, 10))
    _vec(twist.twist.angular, (11, 12, 13))
    _vec(accel.accel.linear, (14, 15, 16))
    _vec(accel.accel.angular, (17, 18, 19))
    _vec(wrench.wrench.force, (26, 27, 28))
    _vec(wrench.wrench.torque, (29, 30, 31))
    data = np.full(WIDTH, -1.0)
    adapt.pose_into(pose, data)
    adapt.twist_into(twist, data)
    adapt.accel_into(accel, data)
    adapt.wrench_into(wrench, data)
    state = PlatformState.from_array(data)
    assert state.position.tolist() == [1, 2, 3]
    assert state.orientation.tolist() == [4, 5, 6, 7]
    assert state.linear_velocity.tolist() == [8, 9, 10]
    assert state.angular_velocity.tolist() == [11, 12, 13]
    assert state.linear_acceleration.tolist() == [14, 15, 16]
    assert state.angular_acceleration.tolist() == [17, 18, 19]
    assert state.external_force.tolist() == [26, 27, 28]
    assert state.external_moment.tolist() == [29, 30, 31]
    assert np.all(data[Column.JERK] == -1.0)      # jerk columns untouched
    adapt.zero_twist(data)
    adapt.zero_accel(data)
    assert not data[Column.TWIST].any() and not data[Column.ACCEL].any()
    assert data[Column.POSE].tolist() == [1, 2, 3, 4, 5, 6, 7]


def test_stamp_ns():
    assert adapt.stamp_ns(Time(sec=12, nanosec=345)) == 12_000_000_345


def test_joint_state_is_refilled_in_place():
    msg = adapt.new_joint_state(['a', 'b', 'c', 'd'])
    buffers = (msg.position, msg.velocity, msg.effort)
    adapt.fill_joint_state(msg, Time(sec=3, nanosec=7), np.arange(4.0), np.ones(4), 2.5)
    assert msg.name == ['a', 'b', 'c', 'd']
    assert (msg.header.stamp.sec, msg.header.stamp.nanosec) == (3, 7)
    assert list(msg.position) == [0, 1, 2, 3] and list(msg.velocity) == [1, 1, 1, 1]
    assert list(msg.effort) == [2.5] * 4
    assert all(a is b for a, b in zip(buffers, (msg.position, msg.velocity, msg.effort)))


def test_breakdown_layout_and_rows():
    model = RobotModel.default()
    sol = model.solve(reference_example()(np.array([1.7]))[0], parts=True)
    msg = adapt.new_breakdown()
    adapt.fill_breakdown(msg, sol.tau_by_body, sol.tau_by_cause, model.transmission)
    d0, d1 = msg.layout.dim
    assert (d0.label, d0.size, d0.stride) == ('component', 8, 32)
    assert (d1.label, d1.size, d1.stride) == ('actuator', 4, 4)
    assert adapt.BREAKDOWN_ROWS == tuple(BODIES) + tuple(CAUSES)
    rows = np.array(msg.data).reshape(8, 4)
    np.testing.assert_allclose(rows[:4].sum(0), sol.force, rtol=0, atol=1e-9)
    np.testing.assert_allclose(rows[4:].sum(0), sol.force, rtol=0, atol=1e-9)
    np.testing.assert_allclose(rows[0], sol.tau_by_body[0] * model.transmission)


def test_watchdog_status():
    status = adapt.watchdog_status('dyn', 1, 'near singular', [('reason', 'near singular'),
                                                               ('q_min', '0.4')])
    assert status.name == 'dyn: singularity watchdog'
    assert status.hardware_id == 'upspru' and status.level == b'\x01'
    assert status.message == 'near singular'
    assert [(kv.key, kv.value) for kv in status.values] == [('reason', 'near singular'),
                                                            ('q_min', '0.4')]
    array = adapt.diagnostic_array(Time(sec=1), [status])
    assert array.status[0] is status and array.header.stamp.sec == 1


def test_setpoint_into_zeroes_a_missing_twist_or_accel():
    pose, twist = geometry_msgs.PoseStamped(), geometry_msgs.TwistStamped()
    accel = geometry_msgs.AccelStamped()
    pose.pose.position.z = 0.45
    _vec(twist.twist.angular, (0.1, 0.2, 0.3))
    _vec(accel.accel.linear, (0.0, 0.0, 2.0))
    data = np.full(WIDTH, -1.0)
    adapt.setpoint_into(pose, twist, None, data)
    assert data[Column.Z] == 0.45 and data[Column.ANGULAR_VELOCITY].tolist() == [0.1, 0.2, 0.3]
    assert not data[Column.ACCEL].any() and np.all(data[Column.ACCEL.stop:] == -1.0)
    adapt.setpoint_into(pose, None, accel, data)
    assert not data[Column.TWIST].any() and data[Column.AZ] == 2.0
