"""
robot_markers (dynamics_node) and sim/robot_markers (plant_node) over DDS.

The joint centres are computed here from the robot YAML alone (b_i and
a_i of ``config/robot.yaml``, A_i = p + R a_i with R from the quaternion),
not with the package's geometry: each limb cylinder must run from b_i to
A_i of the commanded pose to 1e-9 m; the colour follows the watchdog's
level (OK green, WARN yellow, ERROR red on a singular setpoint).
"""

import math
from pathlib import Path
import time

from devkit import expected, harness
import numpy as np
import pytest
from upspru_dynamics import RobotModel
from upspru_dynamics.core.state import Column
from upspru_dynamics.testing import reliable
from visualization_msgs.msg import Marker, MarkerArray
import yaml

DOMAIN = 'markers'
NS = '/test_markers'
ROBOT_YAML = Path(__file__).resolve().parents[2] / 'config' / 'robot.yaml'
LIMB_IDS, BASE_JOINTS, PLATFORM_JOINTS, TEXT_ID = (2, 3, 4, 5), (6, 7, 8, 9), \
    (10, 11, 12, 13), 14


@pytest.fixture(scope='module')
def prefix():
    return harness.install_prefix()


def rotation(q):
    x, y, z, w = np.asarray(q, float) / np.linalg.norm(q)
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                     [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                     [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]])


def expected_joints(z, quat):
    """(b (4, 3), A (4, 3)) from the robot YAML: the test's own geometry."""
    geometry = yaml.safe_load(ROBOT_YAML.read_text())['geometry']
    b = np.array(geometry['base_points'], float)
    a = np.array(geometry['platform_points'], float)
    return b, np.array([0.0, 0.0, z]) + a @ rotation(quat).T


def check_limbs(msg, z, quat, tol=1e-9):
    """Every limb cylinder from b_i to A_i, spheres at the joint centres; the worst error."""
    b, A = expected_joints(z, quat)
    by_id = {m.id: m for m in msg.markers}
    assert sorted(by_id) == list(range(15)) and {m.ns for m in msg.markers} == {'upspru'}
    worst = 0.0
    for i, marker_id in enumerate(LIMB_IDS):
        m = by_id[marker_id]
        assert m.type == Marker.CYLINDER and m.header.frame_id == 'base'
        p, o = m.pose.position, m.pose.orientation
        axis = rotation([o.x, o.y, o.z, o.w]) @ np.array([0.0, 0.0, 1.0])
        mid = np.array([p.x, p.y, p.z])
        ends = mid - 0.5 * m.scale.z * axis, mid + 0.5 * m.scale.z * axis
        worst = max(worst, np.abs(ends[0] - b[i]).max(), np.abs(ends[1] - A[i]).max())
    for ids, points in ((BASE_JOINTS, b), (PLATFORM_JOINTS, A)):
        for k, marker_id in enumerate(ids):
            m = by_id[marker_id]
            assert m.type == Marker.SPHERE
            p = m.pose.position
            worst = max(worst, np.abs(np.array([p.x, p.y, p.z]) - points[k]).max())
    assert by_id[0].type == by_id[1].type == Marker.CYLINDER
    assert by_id[TEXT_ID].type == Marker.TEXT_VIEW_FACING
    assert worst <= tol, worst
    return worst


class MarkerLog:
    """MarkerArrays of one topic on the peer's node."""

    def __init__(self, peer, topic):
        self.peer, self.messages = peer, []
        self.sub = peer.node.create_subscription(MarkerArray, topic, self.messages.append, 10)

    def mark(self):
        return len(self.messages)

    def wait(self, predicate, since, timeout=5.0):
        """Return the first message from index ``since`` on satisfying ``predicate``."""
        found = []
        harness.wait_for(lambda: bool(found) or any(
            predicate(m) and not found.append(m) for m in self.messages[since:]), timeout)
        return found[0] if found else None


def colour(msg):
    c = {m.id: m for m in msg.markers}[LIMB_IDS[1]].color
    return (c.r, c.g, c.b)


def text(msg):
    return {m.id: m for m in msg.markers}[TEXT_ID].text


def test_commanded_robot_markers_follow_pose_and_level(prefix, tmp_path):
    model = RobotModel.default()
    with harness.serving(tmp_path, DOMAIN, f'{NS}_dynamics') as peer:
        log = MarkerLog(peer, 'robot_markers')
        assert harness.wait_for(lambda: log.sub.get_publisher_count() > 0, 10.0)
        stamp = 2_000_000_000_000
        row = expected.pose_row(0.45, 12.0, roll_deg=4.0, pitch_deg=-3.0)
        mark = log.mark()
        peer.send(row, stamp)
        assert peer.wait_command(stamp) is not None
        quat = row[Column.ORIENTATION]
        msg = log.wait(lambda m: text(m).startswith('OK'), mark)
        assert msg is not None, peer.explain(peer.proc)
        worst = check_limbs(msg, 0.45, quat)
        print(f'robot_markers: limb ends and joint spheres within {worst:.2e} m of b_i, A_i')
        r, g, b = colour(msg)
        assert g > 0.5 and r < 0.5 and b < 0.5, 'OK is green'
        # WARN: near singular (yellow), ERROR: singular (red, nothing commanded)
        for level, icond, check in (
                ('WARN', 0.007, lambda c: c[0] > 0.8 and c[1] > 0.6 and c[2] < 0.3),
                ('ERROR', 0.002, lambda c: c[0] > 0.8 and c[1] < 0.3 and c[2] < 0.3)):
            stamp += 1_000_000
            row = expected.pose_row(0.45, expected.yaw_for(model, icond))
            mark = log.mark()
            peer.send(row, stamp)
            msg = log.wait(lambda m: text(m).startswith(level), mark)
            assert msg is not None, (level, peer.explain(peer.proc))
            assert check(colour(msg)), (level, colour(msg))
            check_limbs(msg, 0.45, row[Column.ORIENTATION])
        assert peer.wait_command(stamp, timeout=0.3) is None        # ERROR: no command
        # markers.rate: refused out of [0, 100]; 0 stops the markers
        client = harness.ParameterClient(peer, f'{NS}_dynamics')
        result = client.try_set('markers.rate', 101.0)
        assert not result.successful and 'markers.rate' in result.reason
        client.set_ok('markers.rate', 0.0)
        count = len(log.messages)
        stamp += 1_000_000
        peer.send(expected.pose_row(0.45, 12.0), stamp)
        assert peer.wait_command(stamp) is not None
        assert not harness.wait_for(lambda: len(log.messages) > count, 0.5)


def test_at_most_markers_rate(prefix, tmp_path):
    with harness.serving(tmp_path, DOMAIN, f'{NS}_rate', {'markers': {'rate': 5.0}}) as peer:
        log = MarkerLog(peer, 'robot_markers')
        assert harness.wait_for(lambda: log.sub.get_publisher_count() > 0, 10.0)
        stamp = 3_000_000_000_000
        start, began = len(log.messages), time.monotonic()
        for k in range(200):                         # 200 setpoints over >= 1 s
            peer.send(expected.pose_row(0.45, 10.0 + 0.01 * k), stamp + k * 1_000_000)
            time.sleep(0.005)
        assert peer.wait_command(stamp + 199 * 1_000_000) is not None
        time.sleep(0.3)
        n, elapsed = len(log.messages) - start, time.monotonic() - began
        assert 1 <= n <= 5.0 * elapsed + 2, (n, elapsed)     # at most 5 Hz


def test_markers_rate_out_of_range_at_start_up(prefix, tmp_path):
    for exe in ('dynamics_node', 'plant_node'):
        code, output = harness.run_with_params(prefix, exe, {'markers': {'rate': 150.0}},
                                               tmp_path, DOMAIN, f'{NS}_startup')
        assert code == 2 and "'markers.rate'" in output and 'allowed' in output, output


def test_sim_robot_markers_are_the_plant(prefix):
    ns = f'{NS}_plant'
    proc = harness.NodeProcess([harness.executable(prefix, 'plant_node'), '--ros-args', '-r',
                                f'__ns:={ns}'], env=harness.ros_env(DOMAIN, prefix))
    peer = harness.Peer(DOMAIN, ns, command_topic='joint_states')
    try:
        from geometry_msgs.msg import PoseStamped
        from sensor_msgs.msg import JointState
        poses = {}
        peer.node.create_subscription(PoseStamped, 'sim/platform_pose',
                                      lambda m: poses.__setitem__('last', m), reliable(10))
        log = MarkerLog(peer, 'sim/robot_markers')
        pub = peer.node.create_publisher(JointState, 'actuator/command', reliable(100))
        assert harness.wait_for(lambda: pub.get_subscription_count() > 0
                                and log.sub.get_publisher_count() > 0
                                and harness.plant_sees_peer(peer.statuses), 15.0), \
            proc.output()
        model = RobotModel.default()
        state = expected.pose_row(0.45, 10.0)
        sol = expected.solve_row(model, state)
        t0 = 4_000_000_000_000
        for k in range(5):
            msg = JointState(name=['act0', 'act1', 'act2', 'act3'],
                             position=[float(v) for v in sol.q], velocity=[0.0] * 4,
                             effort=[float(v) for v in sol.tau])
            msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(t0 + k * 1_000_000,
                                                                    10 ** 9)
            pub.publish(msg)
            assert peer.wait_command(t0 + k * 1_000_000) is not None
        harness.wait_for(lambda: False, 0.3)          # the last markers out (at 20 Hz)
        pose = poses['last'].pose
        z, quat = pose.position.z, [pose.orientation.x, pose.orientation.y,
                                    pose.orientation.z, pose.orientation.w]
        markers = log.wait(lambda m: math.isclose(
            {x.id: x for x in m.markers}[10].pose.position.z, z, abs_tol=1e-12), 0, 3.0)
        assert markers is not None, proc.output()
        check_limbs(markers, z, quat)
        assert text(markers).startswith('plant ')
    finally:
        peer.close()
        code = proc.stop()
    assert code == 0 and 'Traceback' not in proc.output(), proc.output()
