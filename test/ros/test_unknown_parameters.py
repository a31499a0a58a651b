"""
An unknown parameter refuses the start of each executable, naming the nearest known one.

``-p max_latncy:=0.01`` would leave dynamics_node's lateness bound off while
the user believes it on: each executable (dynamics_node, plant_node,
demo_setpoints) exits with code 2 and one FATAL line, ``unknown parameter
'max_latncy' (did you mean 'max_latency'?)``, from the command line as from
a ``--params-file``; ``use_sim_time`` (rclpy's own) is not unknown.
"""

from devkit import harness
import pytest

DOMAIN = 'unknown_parameters'
NS = '/test_unknown_parameters'
CASES = [('dynamics_node', 'max_latncy', 'max_latency', '0.01'),
         ('plant_node', 'stale_timout', 'stale_timeout', '0.1'),
         ('demo_setpoints', 'flow_windw', 'flow_window', '4')]


@pytest.fixture(scope='module')
def prefix():
    return harness.install_prefix()


@pytest.mark.parametrize('exe, typo, meant, value', CASES)
def test_a_misspelt_parameter_is_refused_with_did_you_mean(prefix, exe, typo, meant, value):
    code, output = harness.run_to_exit(
        [harness.executable(prefix, exe), '--ros-args', '-r', f'__ns:={NS}', '-p',
         f'{typo}:={value}', '-p', 'use_sim_time:=false'], harness.ros_env(DOMAIN, prefix))
    assert code == 2, output
    lines = [line for line in output.splitlines() if 'FATAL' in line]
    assert len(lines) == 1 and f"unknown parameter '{typo}' (did you mean '{meant}'?)" \
        in lines[0], output
    assert 'Traceback' not in output, output


def test_a_params_file_with_an_unknown_name_is_refused_too(prefix, tmp_path):
    code, output = harness.run_with_params(prefix, 'dynamics_node',
                                           {'max_latency': 0.01,
                                            'watchdog': {'warn_treshold': 0.02}},
                                           tmp_path, DOMAIN, NS)
    assert code == 2 and "unknown parameter 'watchdog.warn_treshold' (did you mean " \
        "'watchdog.warn_threshold'?)" in output, output
