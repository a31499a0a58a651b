"""
The closed loop demo_setpoints -> dynamics_node -> plant_node over DDS (domain 71).

Tracking error: max over the run of |q - q_cmd| per actuator, the plant's
joint state against the controller's command of the same stamp (both
recorded by a third process). Feedforward against ``use_feedforward:
false``, for an exact plant and one whose platform is 20 % heavier.
"""

import time

import numpy as np
import pytest
from upspru_dynamics.nodes import harness
from upspru_dynamics.nodes.loop_harness import ClosedLoop
import yaml

DOMAIN = 71
#: Commands to record at 1 kHz: the 2 s rest phase, then one forth-and-back of the reference
#: example (8 s) and a little more. The machine may run the loop slower than real time
#: (time follows the stamps), so the test waits for the count, not for a time.
COUNT = 10_500


@pytest.fixture(scope='module')
def prefix():
    return harness.install_prefix()


@pytest.fixture(scope='module')
def heavy_yaml(tmp_path_factory, helpers):
    data = helpers.robot_dict()
    data['platform']['mass'] *= 1.2
    path = tmp_path_factory.mktemp('plant') / 'heavy.yaml'
    path.write_text(yaml.safe_dump(data))
    return path


def run_loop(prefix, name, *plant_params):
    with ClosedLoop(prefix, DOMAIN, f'/test_closed_loop_{name}', plant_params) as loop:
        recorder = loop.recorder
        harness.wait_for(lambda: min(len(recorder.states), len(recorder.commands)) >= COUNT,
                         120.0)
        time.sleep(0.3)
        stamps, errors = recorder.errors()
        status = loop.recorder.last_status()
        output = loop.output()
    assert set(loop.codes.values()) == {0}, (loop.codes, output)
    assert 'Traceback' not in output, output
    assert stamps.size >= 0.99 * COUNT, (stamps.size, output)
    assert np.all(np.isfinite(errors)), output
    assert status.get('diverged') == '0' and status.get('commands_ignored') == '0', status
    return np.abs(errors).max(axis=0), status


def test_feedforward_tracks_an_exact_plant(prefix):
    with_ff, status = run_loop(prefix, 'exact_ff')
    without, _ = run_loop(prefix, 'exact_pd', 'use_feedforward:=false')
    print('max |q - q_cmd| [m] with feedforward', with_ff, 'without', without,
          'step time median / p99 [ms]', status['step_time_median_ms'],
          status['step_time_p99_ms'])
    assert with_ff.max() <= 1e-5
    assert np.all(without >= 100 * with_ff)


def test_feedforward_helps_a_heavier_plant(prefix, heavy_yaml):
    with_ff, _ = run_loop(prefix, 'heavy_ff', f'model_file:={heavy_yaml}')
    without, _ = run_loop(prefix, 'heavy_pd', f'model_file:={heavy_yaml}',
                          'use_feedforward:=false')
    print('heavy plant: max |q - q_cmd| [m] with feedforward', with_ff, 'without', without)
    assert np.all(without >= 3 * with_ff)
