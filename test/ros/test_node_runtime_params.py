"""
dynamics_node's parameters changed at run time, at topic level.

Through the node's parameter services, as a user's ``ros2 param set`` would:
``model_file`` (another robot YAML changes the served torque to that
model's; a missing or broken file is refused with the problem and the old
model serves on), ``sync_policy`` (exact <-> latest takes effect on the next
setpoint; an unknown policy is refused) and ``diagnostics_rate`` (the
watchdog status follows the new rate; out-of-range values are refused).
Expected commands come from ``RobotModel.from_yaml(...).solve``.
"""

import copy
import itertools
import math
from pathlib import Path
import time

from devkit import expected, harness
import numpy as np
import pytest
from upspru_dynamics import RobotModel
from upspru_dynamics.core.trajectory import reference_example
import yaml

DOMAIN, NS = 'runtime_params', '/test_runtime_params'
DIAG_DOMAIN, DIAG_NS = 'runtime_params_diag', '/test_runtime_params_diag'
ROBOT_YAML = Path(__file__).resolve().parents[2] / 'config' / 'robot.yaml'
DEFAULT = RobotModel.default()
ROWS = reference_example()(np.linspace(0.5, 3.5, 13)).data      # moving: every cause acts
MS = 1_000_000
_stamps = itertools.count(time.time_ns() // MS * MS, MS)


wait_for = harness.wait_for


def start_node(domain, ns):
    """Start dynamics_node (built-in defaults) in ``ns``; a context yielding its Peer."""
    prefix = harness.install_prefix()
    proc = harness.NodeProcess([harness.executable(prefix, 'dynamics_node'), '--ros-args',
                                '-r', f'__ns:={ns}'], env=harness.ros_env(domain, prefix))
    return harness.peer_of(proc, domain, ns)


@pytest.fixture(scope='module')
def served():
    with start_node(DOMAIN, NS) as peer:
        peer.params = harness.ParameterClient(peer, NS)
        yield peer
        assert peer.proc.alive(), peer.proc.output()
    assert 'Traceback' not in peer.proc.output(), peer.proc.output()


def robot_file(tmp_path, name, edit):
    """Write a copy of config/robot.yaml changed by ``edit(data)`` (or raw text); its path."""
    data = copy.deepcopy(yaml.safe_load(ROBOT_YAML.read_text()))
    path = tmp_path / f'{name}.yaml'
    text = edit(data)
    path.write_text(text if isinstance(text, str) else yaml.safe_dump(data))
    return path


def heavier(data):
    """Heavier platform, coarser screw: every torque changes."""
    data['platform']['mass'] = 4.0
    data['actuator']['screw_lead'] = 0.02


solve = expected.solve_row
assert_command = expected.assert_command


def serve(peer, row, timeout=5.0):
    """Send a complete setpoint (pose, twist, accel with one stamp); its command or None."""
    stamp = next(_stamps)
    peer.send(row, stamp)
    return peer.wait_command(stamp, timeout)


def serve_pose_only(peer, row, timeout):
    """Send a pose alone, 1 s after every earlier stamp; (stamp, its command or None)."""
    for _ in range(1000):
        next(_stamps)
    stamp = next(_stamps)
    peer.send(row, stamp, skip=('twist', 'accel'))
    return stamp, peer.wait_command(stamp, timeout)


# ------------------------------------------------------------------------ model_file
def test_switching_model_file_serves_the_new_models_torque(served, tmp_path):
    served.params.set_ok('sync_policy', 'exact')
    path = robot_file(tmp_path, 'heavier', heavier)
    model = RobotModel.from_yaml(path)
    row = ROWS[4]
    assert np.abs(solve(model, row).tau - solve(DEFAULT, row).tau).min() > 1e-4  # tells apart
    assert_command(serve(served, row), solve(DEFAULT, row), 'with the packaged model')
    served.params.set_ok('model_file', str(path))
    try:
        assert served.params.get('model_file')[0] == str(path)
        for row in ROWS[::4]:
            assert_command(serve(served, row), solve(model, row), f'with {path}')
    finally:
        served.params.set_ok('model_file', '')
    for row in ROWS[::4]:
        assert_command(serve(served, row), solve(DEFAULT, row), 'back on the packaged model')
    assert served.proc.alive()


def negative_mass(data):
    """Break the robot: a negative platform mass."""
    data['platform']['mass'] = -1.0


@pytest.mark.parametrize('kind, edit, problem', [
    ('missing', None, 'cannot read'),
    ('negative_mass', negative_mass, 'platform.mass'),
    ('invalid_yaml', lambda data: 'geometry: [unclosed\n', 'not valid YAML'),
])
def test_missing_or_broken_model_file_is_refused_and_the_old_model_serves_on(
        served, tmp_path, kind, edit, problem):
    served.params.set_ok('sync_policy', 'exact')
    good = robot_file(tmp_path, 'heavier', heavier)
    model = RobotModel.from_yaml(good)
    bad = tmp_path / 'missing.yaml' if edit is None else robot_file(tmp_path, kind, edit)
    served.params.set_ok('model_file', str(good))
    try:
        assert_command(serve(served, ROWS[6]), solve(model, ROWS[6]), 'before')
        result = served.params.try_set('model_file', str(bad))
        assert not result.successful, f'{kind} accepted'
        for part in ("'model_file'", str(bad), problem):
            assert part in result.reason, result.reason
        assert served.params.get('model_file')[0] == str(good)
        for row in ROWS[5:9]:
            assert_command(serve(served, row), solve(model, row), f'after the {kind} refusal')
    finally:
        served.params.set_ok('model_file', '')
    assert served.proc.alive()


# ----------------------------------------------------------------------- sync_policy
def test_sync_policy_switches_between_exact_and_latest_at_run_time(served):
    peer, params = served, served.params
    params.set_ok('sync_policy', 'exact')
    stamp, cmd = serve_pose_only(peer, ROWS[3], 0.5)
    assert cmd is None, 'exact served a pose without its twist and accel'
    assert_command(serve(peer, ROWS[4]), solve(DEFAULT, ROWS[4]), 'exact, complete set')

    params.set_ok('sync_policy', 'latest')
    try:
        assert params.get('sync_policy')[0] == 'latest'
        mark = peer.status_mark()
        _, cmd = serve_pose_only(peer, ROWS[5], 5.0)
        assert_command(cmd, solve(DEFAULT, ROWS[5], twist=False, accel=False),
                       'latest, pose alone: zero twist and accel')
        status = peer.wait_status(lambda s: 'twist missing' in s.message, start=mark)
        assert status is not None and harness.level(status) == 1, peer.explain(peer.proc)
        stamp = next(_stamps)                        # newest twist and accel, then the pose
        pose, twist, accel = peer.messages(ROWS[6], stamp)
        peer.pubs[1].publish(twist)
        peer.pubs[2].publish(accel)
        time.sleep(0.1)
        peer.pubs[0].publish(pose)
        assert_command(peer.wait_command(stamp), solve(DEFAULT, ROWS[6]), 'latest, full')

        result = params.try_set('sync_policy', 'sometimes')
        assert not result.successful
        assert "'sync_policy'" in result.reason and 'exact' in result.reason, result.reason
        assert params.get('sync_policy')[0] == 'latest'
        _, cmd = serve_pose_only(peer, ROWS[7], 5.0)  # still latest
        assert_command(cmd, solve(DEFAULT, ROWS[7], twist=False, accel=False),
                       'latest after the refused change')
    finally:
        params.set_ok('sync_policy', 'exact')
    assert params.get('sync_policy')[0] == 'exact'
    stamp, cmd = serve_pose_only(peer, ROWS[8], 0.5)
    assert cmd is None, 'exact again, yet a pose alone was served'
    assert_command(serve(peer, ROWS[9]), solve(DEFAULT, ROWS[9]), 'exact again, complete set')
    assert stamp not in peer.commands
    assert peer.proc.alive()


# ------------------------------------------------------------------ diagnostics_rate
def status_count(peer, window, settle=0.3):
    """Return the number of statuses received in ``window`` s, after ``settle`` s."""
    time.sleep(settle)
    mark = peer.status_mark()
    time.sleep(window)
    return peer.status_mark() - mark


def test_diagnostics_rate_change_alters_the_status_rate():
    window = 1.5                                     # no setpoints: only the timer publishes
    with start_node(DIAG_DOMAIN, DIAG_NS) as peer:
        params = harness.ParameterClient(peer, DIAG_NS)
        counts = {10.0: status_count(peer, window)}  # the default
        params.set_ok('diagnostics_rate', 40.0)
        counts[40.0] = status_count(peer, window)
        for value in (0.0, -5.0, math.inf, math.nan):
            result = params.try_set('diagnostics_rate', value)
            assert not result.successful, f'diagnostics_rate = {value} accepted'
            assert 'diagnostics_rate' in result.reason, result.reason
        assert params.get('diagnostics_rate')[0] == 40.0
        counts['40 after refusals'] = status_count(peer, window)
        params.set_ok('diagnostics_rate', 2.0)
        counts[2.0] = status_count(peer, window)
        params.set_ok('diagnostics_rate', 1e-10)     # > 0, a period beyond int64 ns
        counts[1e-10] = status_count(peer, window)
        assert peer.proc.alive(), peer.proc.output()
        params.set_ok('diagnostics_rate', 10.0)
        counts['10 again'] = status_count(peer, window)
        expected = {10.0: 15, 40.0: 60, '40 after refusals': 60, 2.0: 3, 1e-10: 0,
                    '10 again': 15}
        bounds = {15: (7, 25), 60: (35, 85), 3: (1, 6), 0: (0, 1)}   # do not overlap
        for key, count in counts.items():
            low, high = bounds[expected[key]]
            assert low <= count <= high, f'{key} Hz: {count} statuses in {window} s: {counts}'
        assert peer.proc.alive()
    assert peer.proc.proc.returncode == 0, peer.proc.output()
    assert 'Traceback' not in peer.proc.output(), peer.proc.output()
