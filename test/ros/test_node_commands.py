"""
dynamics_node at topic level, default parameters: commands, watchdog, bad input.

One node process (built by colcon, started as ``ros2 run`` would, with the
installed params file, a namespace and a remap of actuator/command) serves
every case of this module, in its own domain.
"""

import math
import time

from devkit import expected, harness
from devkit.expected import owed        # the command the node owes a raw row
import numpy as np
import pytest
from rcl_interfaces.srv import SetParameters
from rclpy.parameter import Parameter
from upspru_dynamics.core.state import Column

DOMAIN = 'node_commands'
NS = '/test_node_commands'
MODEL = expected.default_model()
ROWS = expected.reference_rows()
next_stamp = expected.stamp_counter().__next__      # increasing stamps [ns], 1 ms apart


@pytest.fixture(scope='module')
def peer():
    prefix = harness.install_prefix()
    exe = harness.executable(prefix, 'dynamics_node')
    params = prefix / 'share' / 'upspru_dynamics' / 'config' / 'dynamics_node.yaml'
    proc = harness.NodeProcess([exe, '--ros-args', '--params-file', params,
                                '-r', f'__ns:={NS}', '-r', 'actuator/command:=command_out'],
                               env=harness.ros_env(DOMAIN, prefix))
    with harness.peer_of(proc, DOMAIN, NS, command_topic='command_out') as client:
        yield client


def serve(peer, row, timeout=5.0):
    stamp = next_stamp()
    peer.send(row, stamp)
    return stamp, peer.wait_command(stamp, timeout)


def assert_served(peer, row):
    stamp, cmd = serve(peer, row)
    assert cmd is not None, f'no command for stamp {stamp}:\n{peer.explain(peer.proc)}'
    sol = owed(row)
    assert (cmd.header.stamp.sec, cmd.header.stamp.nanosec) == divmod(stamp, 1_000_000_000)
    assert list(cmd.name) == ['act0', 'act1', 'act2', 'act3']
    expected.assert_command(cmd, sol, f'for stamp {stamp}')
    return cmd


def assert_rejected(peer, row, reason=None, send=None):
    """Check a bad setpoint: ERROR status, no command; the next good one is served."""
    mark = peer.status_mark()
    stamp = next_stamp()
    (send or peer.send)(row, stamp)
    status = peer.wait_status(lambda s: harness.level(s) == 2, start=mark)
    assert status is not None, 'no ERROR status'
    if reason is not None:
        assert reason in status.message, status.message
    assert harness.key_values(status)['reason'] == status.message
    assert_served(peer, ROWS[20])
    assert stamp not in peer.commands
    return status


# ------------------------------------------------------------------------ commands
def test_commands_match_solve_and_carry_the_stamp(peer):
    for row in ROWS[::4]:
        assert_served(peer, row)


def test_status_names_and_keys(peer):
    assert_served(peer, ROWS[10])
    status = peer.wait_status(lambda s: True, start=peer.status_mark(), timeout=2.0)
    assert status.name == 'dynamics_node: singularity watchdog'
    assert status.hardware_id == 'upspru'
    keys = harness.key_values(status)
    for key in ('inverse_condition', 'det_jacobian', 'q_min', 'q_max', 'reason',
                'setpoints_received', 'commands_published', 'setpoints_rejected'):
        assert key in keys
    assert int(keys['commands_published']) >= 1
    for topic in ('pose', 'twist', 'accel', 'wrench'):       # this peer, seen by the node
        assert int(keys[f'{topic}_publishers']) == 1, keys


def test_external_wrench_holds(peer):
    force, moment = (1.0, -2.0, -30.0), (0.1, 0.0, 0.2)
    peer.send_wrench(force, moment)
    try:
        row = ROWS[15].copy()
        stamp, cmd = serve(peer, row)
        row[Column.EXTERNAL_FORCE], row[Column.EXTERNAL_MOMENT] = force, moment
        np.testing.assert_allclose(cmd.effort, owed(row).tau, rtol=0, atol=1e-9)
        stamp, cmd = serve(peer, ROWS[16])                 # the latest wrench still holds
        row = ROWS[16].copy()
        row[Column.EXTERNAL_FORCE], row[Column.EXTERNAL_MOMENT] = force, moment
        np.testing.assert_allclose(cmd.effort, owed(row).tau, rtol=0, atol=1e-9)
    finally:
        peer.send_wrench((0, 0, 0), (0, 0, 0))
    assert_served(peer, ROWS[16])


def test_quaternion_slightly_off_unit_is_normalised(peer):
    row = ROWS[12].copy()
    row[Column.ORIENTATION] *= 1.000001
    assert_served(peer, row)


def test_quaternion_of_norm_two_is_rejected(peer):
    row = ROWS[12].copy()
    row[Column.ORIENTATION] *= 2.0
    assert_rejected(peer, row, 'quaternion')


@pytest.mark.parametrize('column', [Column.X, Column.Y, Column.VX, Column.VY, Column.AX,
                                    Column.AY])
def test_planar_offsets(peer, column):
    row = ROWS[8].copy()
    row[column] = 5e-5                                     # within position_tolerance
    assert_served(peer, row)
    row[column] = -2e-4
    assert_rejected(peer, row, 'off zero')


@pytest.mark.parametrize('which', [0, 1, 2])
def test_wrong_frame_on_any_header(peer, which):
    frames = ['base'] * 3
    frames[which] = 'world'
    assert_rejected(peer, ROWS[9], 'frame',
                    send=lambda row, stamp: peer.send(row, stamp, frames=frames))


def test_wrong_frame_on_the_wrench(peer):
    def send(row, stamp):
        peer.send_wrench((0, 0, 0), (0, 0, 0), frame='world')
        peer.send(row, stamp)
        peer.wait_status(lambda s: harness.level(s) == 2, start=mark)
        peer.send_wrench((0, 0, 0), (0, 0, 0))

    mark = peer.status_mark()
    assert_rejected(peer, ROWS[9], 'wrench frame', send=send)


BAD_VALUES = [math.nan, math.inf, -math.inf, 1e308, -1e308]


@pytest.mark.parametrize('column', list(range(Column.ACCEL.stop)))
def test_non_finite_and_huge_values_in_any_setpoint_field(peer, column):
    for value in BAD_VALUES:
        row = ROWS[14].copy()
        row[column] = value
        assert_rejected(peer, row)


@pytest.mark.parametrize('column', list(range(Column.WRENCH.start, Column.WRENCH.stop)))
def test_non_finite_and_huge_values_in_the_wrench(peer, column):
    def send(row, stamp):
        peer.send_wrench(wrench[:3], wrench[3:])
        peer.send(row, stamp)
        peer.wait_status(lambda s: harness.level(s) == 2, start=mark)
        peer.send_wrench((0, 0, 0), (0, 0, 0))

    try:
        for value in BAD_VALUES:
            wrench = np.zeros(6)
            wrench[column - Column.WRENCH.start] = value
            mark = peer.status_mark()
            assert_rejected(peer, ROWS[14], send=send)
    finally:
        peer.send_wrench((0, 0, 0), (0, 0, 0))


@pytest.mark.parametrize('topic', ['pose', 'twist', 'accel', 'wrench'])
@pytest.mark.parametrize('bad', ['truncated', 'big_endian'])
def test_malformed_serialized_setpoint_is_rejected_naming_its_topic(peer, topic, bad):
    """A publisher of the topic's type sending bytes that are no such message (raw)."""
    from rclpy.serialization import serialize_message
    k = ('pose', 'twist', 'accel', 'wrench').index(topic)
    msg = (peer.messages(ROWS[20], next_stamp())[k] if k < 3 else
           peer.pubs[3].msg_type())
    data = serialize_message(msg)
    data = data[:-8] if bad == 'truncated' else b'\x00\x00' + data[2:]     # a double short

    def send(row, stamp):
        peer.pubs[k].publish(data)

    status = assert_rejected(peer, ROWS[20], f'setpoint/{topic}: ', send=send)
    assert ('truncated' if bad == 'truncated' else 'not little-endian CDR') in status.message


# ------------------------------------------------------------------------ watchdog
def test_home_pose_is_singular(peer):
    status = assert_rejected(peer, expected.pose_row(0.45, 0.0), 'singular')
    assert float(harness.key_values(status)['inverse_condition']) < 1e-6


def test_approach_to_singularity_ok_warn_error_and_back_past_hysteresis(peer):
    def level_after(icond):
        """Send a level pose of inverse condition ~icond: its command (or None) and status."""
        row = expected.pose_row(0.45, expected.yaw_for(MODEL, icond))
        actual = MODEL.singularity(row[Column.POSITION], row[Column.ORIENTATION])[1]

        def judged(status):
            value = float(harness.key_values(status)['inverse_condition'])
            return abs(value - actual) <= 1e-5 * actual and 'stale' not in status.message

        mark = peer.status_mark()
        stamp = next_stamp()
        peer.send(row, stamp)
        status = peer.wait_status(judged, start=mark)
        assert status is not None
        return peer.wait_command(stamp, 0.2 if harness.level(status) == 2 else 5.0), status

    assert_served(peer, expected.pose_row(0.45, expected.yaw_for(MODEL, 0.03)))
    cmd, status = level_after(0.007)
    assert cmd is not None and harness.level(status) == 1 and 'near singular' in status.message
    cmd, status = level_after(0.003)
    assert cmd is None and harness.level(status) == 2 and 'singular' in status.message
    cmd, status = level_after(0.0044)                      # above error, below 0.004 * 1.2
    assert cmd is None and harness.level(status) == 2 and 'hysteresis' in status.message
    cmd, status = level_after(0.0052)                      # past the hysteresis: WARN
    assert cmd is not None and harness.level(status) == 1
    cmd, status = level_after(0.03)
    assert cmd is not None and harness.level(status) == 0


def test_joint_beyond_its_limit(peer):
    assert_rejected(peer, expected.pose_row(0.60, 10.0), 'joint 0')


def test_joint_within_the_margin_warns(peer):
    mark = peer.status_mark()
    stamp, cmd = serve(peer, expected.pose_row(0.577, 10.0))
    assert cmd is not None
    status = peer.wait_status(lambda s: harness.level(s) == 1, start=mark)
    assert 'joint_margin' in status.message
    assert_served(peer, ROWS[20])


def test_torque_above_effort_limit(peer):
    row = ROWS[20].copy()
    row[Column.AZ] = 400.0                                 # a_z [m/s^2]
    assert abs(owed(row).tau).max() > 1.0
    assert_rejected(peer, row, 'effort_limit')


def test_stale_input_warns_then_recovers(peer):
    assert_served(peer, ROWS[20])
    mark = peer.status_mark()
    status = peer.wait_status(lambda s: 'stale' in s.message, start=mark, timeout=3.0)
    assert status is not None and harness.level(status) == 1
    assert harness.key_values(status)['stale'] == 'true'
    mark = peer.status_mark()
    assert_served(peer, ROWS[21])
    assert harness.level(peer.wait_status(lambda s: True, start=mark)) == 0


# ---------------------------------------------------------------------- parameters
def _set_parameters(peer, *params):
    client = peer.node.create_client(SetParameters, f'{NS}/dynamics_node/set_parameters')
    try:
        assert client.wait_for_service(timeout_sec=5.0)
        future = client.call_async(SetParameters.Request(
            parameters=[p.to_parameter_msg() for p in params]))
        end = time.monotonic() + 5.0
        while not future.done() and time.monotonic() < end:
            time.sleep(0.01)
        return future.result().results
    finally:
        peer.node.destroy_client(client)


def test_invalid_runtime_parameter_is_rejected_with_reason(peer):
    (result,) = _set_parameters(peer, Parameter('watchdog.error_threshold', value=0.02))
    assert not result.successful and 'watchdog.error_threshold' in result.reason
    (result,) = _set_parameters(peer, Parameter('sync_policy', value='sometimes'))
    assert not result.successful and 'sync_policy' in result.reason
    (result,) = _set_parameters(peer, Parameter('max_setpoint_age', value=-1.0))
    assert not result.successful and 'max_setpoint_age' in result.reason
    assert_served(peer, ROWS[22])                          # nothing changed


def test_valid_runtime_parameter_applies(peer):
    (result,) = _set_parameters(peer, Parameter('effort_limit', value=0.01))
    assert result.successful, result.reason
    try:
        stamp, cmd = serve(peer, ROWS[22], timeout=1.0)
        assert cmd is None
    finally:
        (result,) = _set_parameters(peer, Parameter('effort_limit', value=1.0))
        assert result.successful
    assert_served(peer, ROWS[22])


def test_never_a_non_finite_command(peer):
    assert peer.command_log
    for cmd in peer.command_log:
        values = np.concatenate([cmd.position, cmd.velocity, cmd.effort])
        assert values.shape == (12,) and np.isfinite(values).all()
