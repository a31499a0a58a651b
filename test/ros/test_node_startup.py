"""dynamics_node start-up and shutdown: invalid parameters, signals, demo_setpoints."""

import signal
import time

from devkit import harness
import pytest

DOMAIN = 'node_startup'


@pytest.fixture(scope='module')
def prefix():
    return harness.install_prefix()


def run_with(prefix, tmp_path, params, timeout=20.0):
    return harness.run_with_params(prefix, 'dynamics_node', params, tmp_path, DOMAIN,
                                   '/test_node_startup', timeout)


@pytest.mark.parametrize('params, name', [
    ({'watchdog': {'error_threshold': 0.02}}, 'watchdog.error_threshold'),
    ({'watchdog': {'warn_threshold': 0.003}}, 'watchdog.error_threshold'),
    ({'watchdog': {'warn_threshold': 1.5}}, 'watchdog.warn_threshold'),
    ({'sync_policy': 'sometimes'}, 'sync_policy'),
    ({'model_file': '/nonexistent/robot.yaml'}, 'model_file'),
    ({'effort_mode': 'volts'}, 'effort_mode'),
    ({'on_error': 'explode'}, 'on_error'),
    ({'max_setpoint_age': 0.0}, 'max_setpoint_age'),
    ({'stale_timeout': -1.0}, 'stale_timeout'),
    ({'effort_limit': 2}, 'effort_limit'),
    ({'quaternion_tolerance': 0.5}, 'quaternion_tolerance'),
    ({'joint_names': ['a', 'b', 'b', 'c']}, 'joint_names'),
    ({'base_frame': ''}, 'base_frame'),
    ({'qos': {'depth': 0}}, 'qos.depth'),
    ({'qos': {'reliability': 'sometimes'}}, 'qos.reliability'),
    ({'publish_effort_command': 'yes'}, 'publish_effort_command'),
    ({'max_trajectory_points': 0}, 'max_trajectory_points'),
    ({'measured_state': {'max_rate': -1.0}}, 'measured_state.max_rate'),
    ({'payload': {'mass': -1.0}}, 'payload.mass'),
    ({'payload': {'inertia': [0.001, 0.001, 0.01]}}, 'payload.inertia'),   # no rigid body
    ({'payload': {'mass': 0.0, 'inertia': [0.01, 0.01, 0.01]}}, 'payload.inertia'),
    ({'payload': {'com': [0.0, 0.0]}}, 'payload.com'),
    ({'payload': {'memory': 0.0}}, 'payload.memory'),
    ({'payload': {'rate': 500.0}}, 'payload.rate'),
    ({'payload': {'transition_time': -1.0}}, 'payload.transition_time'),
])
def test_invalid_parameter_exits_non_zero_naming_it(prefix, tmp_path, params, name):
    code, output = run_with(prefix, tmp_path, params)
    assert code not in (0, None), output
    assert f"'{name}'" in output, output
    assert 'Traceback' not in output, output
    assert 'allowed' in output, output


@pytest.mark.parametrize('value', [0.0, 2e5])
def test_demo_setpoints_refuses_a_rate_out_of_its_range(prefix, value):
    code, output = harness.run_to_exit(
        [harness.executable(prefix, 'demo_setpoints'), '--ros-args',
         '-r', '__ns:=/test_node_startup_demo', '-p', f'rate:={value}'],
        harness.ros_env(DOMAIN, prefix))
    assert code == 2 and "'rate'" in output and 'allowed' in output, output
    assert 'Traceback' not in output, output


def test_a_model_file_that_is_not_a_robot_is_refused(prefix, tmp_path):
    bad = tmp_path / 'robot.yaml'
    bad.write_text('gravity: 9.81\n')
    code, output = run_with(prefix, tmp_path, {'model_file': str(bad)})
    assert code != 0 and "'model_file'" in output and 'Traceback' not in output


@pytest.mark.parametrize('sig', [signal.SIGINT, signal.SIGTERM])
def test_clean_shutdown_on_signal_with_demo_setpoints(prefix, sig):
    ns = f'/test_node_startup_{sig.name.lower()}'
    env = harness.ros_env(DOMAIN, prefix)
    params = prefix / 'share' / 'upspru_dynamics' / 'config' / 'dynamics_node.yaml'
    node = harness.NodeProcess([harness.executable(prefix, 'dynamics_node'), '--ros-args',
                                '--params-file', params, '-r', f'__ns:={ns}'], env=env)
    demo = harness.NodeProcess([harness.executable(prefix, 'demo_setpoints'), '--ros-args',
                                '-r', f'__ns:={ns}', '-p', 'rate:=200.0'], env=env)
    peer = None
    try:
        peer = harness.Peer(DOMAIN, ns)
        end = time.monotonic() + 15.0
        while len(peer.command_log) < 20 and time.monotonic() < end:
            time.sleep(0.05)
        assert len(peer.command_log) >= 20, node.output() + demo.output()
        assert node.alive() and demo.alive()
    finally:
        if peer is not None:
            peer.close()
        demo_code = demo.stop(sig)
        node_code = node.stop(sig)
    assert (node_code, demo_code) == (0, 0), node.output() + demo.output()
    assert 'Traceback' not in node.output() + demo.output()


@pytest.mark.parametrize('executable', ['dynamics_node', 'plant_node'])
def test_an_unknown_spinner_is_refused(prefix, executable):
    code, output = harness.run_to_exit(
        [harness.executable(prefix, executable), '--ros-args',
         '-r', '__ns:=/test_node_startup_spinner'],
        dict(harness.ros_env(DOMAIN, prefix), UPSPRU_EXECUTOR='threads'))
    assert code == 2 and 'UPSPRU_EXECUTOR' in output and "'threads'" in output, output
    assert 'lean, single' in output and 'Traceback' not in output, output
