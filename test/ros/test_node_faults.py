"""
dynamics_node under faults, at topic level.

The setpoint publisher (demo_setpoints, a separate process) killed
mid-stream and restarted; the node started before and after the publisher;
SIGINT and SIGTERM under load; run-time parameter changes through the
node's parameter services; every kind of broken robot.yaml through
``model_file``.
"""

import copy
import functools
import math
from pathlib import Path
import signal
import subprocess
import time

from devkit import expected, harness
import numpy as np
import pytest
from rclpy.parameter import Parameter
from upspru_dynamics import RobotModel
from upspru_dynamics.core.state import Column
from upspru_dynamics.core.trajectory import reference_example
from upspru_dynamics.core.units import NS_PER_S
import yaml

MODEL = RobotModel.default()
owed = functools.partial(expected.solve_row, MODEL)     # the command the node owes a raw row


GOOD = reference_example()(np.linspace(0.0, 4.0, 41)).data
STALE_TIMEOUT = 0.5                  # the default
YAML_DOMAIN = 'faults_yaml'          # every broken robot.yaml case shares it


@pytest.fixture(scope='module')
def prefix():
    return harness.install_prefix()


def start(prefix, name, domain, ns, *ros_args):
    return harness.NodeProcess([harness.executable(prefix, name), '--ros-args',
                                '-r', f'__ns:={ns}', *ros_args],
                               env=harness.ros_env(domain, prefix))


wait_for = harness.wait_for


def stamp_of(msg):
    return msg.header.stamp.sec * NS_PER_S + msg.header.stamp.nanosec


# ------------------------------------------------------------------ the publisher dies
def test_publisher_killed_then_restarted(prefix):
    domain, ns = 'faults_killed', '/test_faults_killed'
    node = start(prefix, 'dynamics_node', domain, ns)
    demo = peer = None
    try:
        peer = harness.Peer(domain, ns)
        demo = start(prefix, 'demo_setpoints', domain, ns, '-p', 'rate:=200.0')
        assert wait_for(lambda: len(peer.command_log) >= 50, 20.0), node.output() + \
            demo.output()
        pid = node.proc.pid
        mark = peer.status_mark()
        demo.proc.kill()                                     # SIGKILL: no goodbye
        killed = time.monotonic()
        killed_wall = time.time_ns()
        demo.stop()
        # stale_timeout after the last setpoint, then the next status tick (0.1 s): on a
        # loaded machine the tick and the kill's own delivery can add half a second
        stale = peer.wait_status(lambda s: 'stale' in s.message, start=mark,
                                 timeout=3 * STALE_TIMEOUT)
        assert stale is not None, f'no stale WARN within {3 * STALE_TIMEOUT} s of the kill'
        took = time.monotonic() - killed
        assert harness.level(stale) == 1, stale.message
        assert harness.key_values(stale)['stale'] == 'true'
        assert took <= 3 * STALE_TIMEOUT, took
        time.sleep(0.2)
        count = len(peer.command_log)
        time.sleep(1.0)                                      # nothing after the last setpoint
        assert len(peer.command_log) == count
        assert all(stamp_of(m) < killed_wall for m in peer.command_log)
        demo = start(prefix, 'demo_setpoints', domain, ns, '-p', 'rate:=200.0')
        assert wait_for(lambda: len(peer.command_log) >= count + 50, 20.0), demo.output()
        assert node.alive() and node.proc.pid == pid         # the same node serves again
        assert stamp_of(peer.command_log[-1]) > killed_wall
        mark = peer.status_mark()
        status = peer.wait_status(lambda s: True, start=mark, timeout=2.0)
        assert 'stale' not in status.message and harness.level(status) == 0, status.message
    finally:
        if peer is not None:
            peer.close()
        if demo is not None:
            demo.stop()
        code = node.stop()
    assert code == 0 and 'Traceback' not in node.output(), node.output()


# ----------------------------------------------------------- start order and signals
class SplitProcess:
    """A child with stdout and stderr in separate files (to look at stderr alone)."""

    def __init__(self, argv, env, tmp_path, name):
        self.out, self.err = tmp_path / f'{name}.out', tmp_path / f'{name}.err'
        with open(self.out, 'w') as out, open(self.err, 'w') as err:
            self.proc = subprocess.Popen([str(a) for a in argv], env=env, stdout=out,
                                         stderr=err)

    def kill(self):
        if self.proc.poll() is None:
            self.proc.kill()
            self.proc.wait()

    def output(self):
        return self.out.read_text() + self.err.read_text()


@pytest.mark.parametrize('sig, domain', [(signal.SIGINT, 'faults_sigint'),
                                         (signal.SIGTERM, 'faults_sigterm')])
def test_node_after_the_publisher_then_signal_exits_0_within_2_s(
        prefix, tmp_path, sig, domain):
    ns = f'/test_faults_{sig.name.lower()}'
    demo = start(prefix, 'demo_setpoints', domain, ns, '-p', 'rate:=500.0')
    node = peer = None
    try:
        peer = harness.Peer(domain, ns)
        assert wait_for(lambda: peer.pubs[0].get_subscription_count() == 0 and
                        peer.node.count_publishers(f'{ns}/setpoint/pose') >= 2, 10.0)
        time.sleep(0.5)                                      # the publisher runs already
        node = SplitProcess([harness.executable(prefix, 'dynamics_node'), '--ros-args',
                             '-r', f'__ns:={ns}'], harness.ros_env(domain, prefix),
                            tmp_path, 'node')
        assert wait_for(lambda: len(peer.command_log) >= 100, 20.0), node.output()
        time.sleep(0.3)                                      # under load when signalled
        node.proc.send_signal(sig)
        sent = time.monotonic()
        try:
            code = node.proc.wait(5.0)
        except subprocess.TimeoutExpired:
            code = None
        took = time.monotonic() - sent
    finally:
        if peer is not None:
            peer.close()
        demo.stop()
        if node is not None:
            node.kill()
    assert code == 0, node.output()
    assert took <= 2.0, f'exit took {took:.2f} s'
    assert 'Traceback' not in node.err.read_text(), node.err.read_text()
    assert 'Traceback' not in node.output()


# ------------------------------------------------------------ run-time parameters


@pytest.fixture(scope='module')
def served(prefix):
    domain, ns = 'faults_params', '/test_faults_params'
    node = start(prefix, 'dynamics_node', domain, ns)
    peer = None
    try:
        peer = harness.Peer(domain, ns)
        assert peer.wait_matched(), node.output()
        peer.proc, peer.params = node, harness.ParameterClient(peer, ns)
        yield peer
    finally:
        if peer is not None:
            peer.close()
        node.stop()


_stamps = iter(range(1_800_000_000 * NS_PER_S, 1_900_000_000 * NS_PER_S, 1_000_000))


def judged_count(status):
    """Setpoints the status says were judged: served or rejected."""
    kv = harness.key_values(status)
    return int(kv.get('setpoints_received', 0)) + int(kv.get('setpoints_rejected', 0))


def send(peer, row, timeout=3.0):
    """
    Send one setpoint; its command (or None) and the status judging it.

    That status shows this setpoint's inverse condition and has counted it
    (served or rejected, one more than the last status before it): a periodic
    status still showing the same pose sent before is not it.
    """
    mark = peer.status_mark()
    before = judged_count(peer.statuses[-1]) if peer.statuses else -1
    stamp = next(_stamps)
    peer.send(row, stamp)
    icond = MODEL.singularity(row[Column.POSITION], row[Column.ORIENTATION])[1]

    def judged(status):
        kv = harness.key_values(status)
        return abs(float(kv['inverse_condition']) - icond) <= 1e-6 * icond and \
            'stale' not in status.message and judged_count(status) > before

    status = peer.wait_status(judged, start=mark, timeout=timeout)
    assert status is not None, peer.explain(peer.proc)
    cmd = peer.wait_command(stamp, 0.3 if harness.level(status) == 2 else timeout)
    return cmd, status


def test_invalid_runtime_changes_are_rejected_with_the_reason_and_change_nothing(served):
    # between error 0.004 and warn 0.01
    between = expected.pose_row(0.45, expected.yaw_for(MODEL, 0.006))
    cmd, status = send(served, between)
    assert cmd is not None and harness.level(status) == 1
    for param, name in [
            (Parameter('watchdog.error_threshold', value=0.02), 'watchdog.error_threshold'),
            (Parameter('watchdog.warn_threshold', value=0.003), 'watchdog.error_threshold'),
            (Parameter('effort_mode', value='volts'), 'effort_mode'),
            (Parameter('diagnostics_rate', value=-1.0), 'diagnostics_rate'),
            (Parameter('effort_limit', value=math.nan), 'effort_limit')]:
        (result,) = served.params.set_each(param)
        assert not result.successful, param.name
        assert name in result.reason, result.reason
    result = served.params.set_atomically(Parameter('watchdog.error_threshold', value=0.008),
                                          Parameter('sync_policy', value='sometimes'))
    assert not result.successful and 'sync_policy' in result.reason, result.reason
    assert served.params.get('watchdog.error_threshold', 'watchdog.warn_threshold',
                             'effort_mode', 'diagnostics_rate', 'effort_limit',
                             'sync_policy') == [0.004, 0.01, 'motor_torque', 10.0, 1.0,
                                                'exact']
    cmd, status = send(served, between)           # judged as before
    assert cmd is not None and harness.level(status) == 1, status.message
    np.testing.assert_allclose(cmd.effort, owed(between).tau, rtol=0, atol=1e-9)
    assert served.proc.alive()


def test_threshold_change_takes_effect_on_the_next_setpoint(served):
    between = expected.pose_row(0.45, expected.yaw_for(MODEL, 0.006))
    cmd, status = send(served, between)
    assert cmd is not None and harness.level(status) == 1
    (result,) = served.params.set_each(Parameter('watchdog.error_threshold', value=0.008))
    assert result.successful, result.reason
    try:
        cmd, status = send(served, between)       # now below error_threshold
        assert cmd is None and harness.level(status) == 2, status.message
        assert 'error_threshold 0.008' in status.message, status.message
    finally:
        (result,) = served.params.set_each(Parameter('watchdog.error_threshold', value=0.004))
        assert result.successful, result.reason
    cmd, status = send(served, between)           # 0.006 > 0.004 * 1.2: served again
    assert cmd is not None and harness.level(status) == 1, status.message


# ------------------------------------------------------------------ broken robot.yaml
ROBOT = yaml.safe_load((Path(__file__).resolve().parents[2] / 'config' / 'robot.yaml')
                       .read_text())


def _broken(kind):
    """(robot YAML text, key, problem) of one kind of breakage."""
    data = copy.deepcopy(ROBOT)
    if kind == 'missing_key':
        del data['platform']['mass']
        return yaml.safe_dump(data), 'platform.mass', 'missing'
    if kind == 'wrong_shape':
        data['geometry']['base_points'] = data['geometry']['base_points'][:3]
        return yaml.safe_dump(data), 'geometry.base_points', 'shape'
    if kind == 'wrong_point_shape':
        data['geometry']['platform_points'][2] = [0.1, 0.2]
        return yaml.safe_dump(data), 'geometry.platform_points', 'shape'
    if kind == 'negative_mass':
        data['base_strut']['mass'] = -0.1
        return yaml.safe_dump(data), 'base_strut.mass', 'positive'
    if kind == 'nan':
        data['platform_strut']['com_offset'] = math.nan
        return yaml.safe_dump(data), 'platform_strut.com_offset', 'finite'
    if kind == 'coincident_base_points':
        data['geometry']['base_points'][3] = list(data['geometry']['base_points'][2])
        return yaml.safe_dump(data), 'geometry.base_points', 'coincide'
    if kind == 'invalid_yaml':
        return 'geometry: [unclosed\n', '', 'not valid YAML'
    raise ValueError(kind)


KINDS = ['missing_key', 'wrong_shape', 'wrong_point_shape', 'negative_mass', 'nan',
         'coincident_base_points', 'invalid_yaml', 'unreadable_directory', 'unreadable_bytes',
         'missing_file']


def test_every_broken_robot_yaml_exits_non_zero_with_one_line(prefix, tmp_path):
    domain = YAML_DOMAIN
    cases = {}
    for kind in KINDS:
        path = tmp_path / f'{kind}.yaml'
        if kind == 'unreadable_directory':
            path.mkdir()
            key, problem = '', 'cannot read'
        elif kind == 'unreadable_bytes':
            path.write_bytes(b'\xff\xfe\x00 not text \x00\x9c')
            key, problem = '', 'decode'
        elif kind == 'missing_file':
            key, problem = '', 'cannot read'
        else:
            text, key, problem = _broken(kind)
            path.write_text(text)
        cases[kind] = (path, key, problem)
    procs = {}
    try:
        for kind, (path, _, _) in cases.items():           # all at once: start-up is slow
            procs[kind] = start(prefix, 'dynamics_node', domain, f'/test_faults_yaml_{kind}',
                                '-p', f'model_file:={path}')
        failures = []
        for kind, proc in procs.items():
            path, key, problem = cases[kind]
            try:
                code = proc.wait(30.0)
            except subprocess.TimeoutExpired:
                code = None
            output = proc.output()
            lines = [line for line in output.splitlines() if line.strip()]
            ok = (code not in (0, None) and 'Traceback' not in output and len(lines) == 1
                  and str(path) in lines[0] and key in lines[0] and problem in lines[0]
                  and "'model_file'" in lines[0])
            if not ok:
                failures.append(f'{kind}: exit {code}, output:\n{output}')
        assert not failures, '\n'.join(failures)
    finally:
        for proc in procs.values():
            proc.stop()
