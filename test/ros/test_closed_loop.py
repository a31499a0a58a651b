"""
The closed loop demo_setpoints -> dynamics_node -> plant_node over DDS.

Tracking error: max over the run of |q - q_cmd| per actuator, the plant's
joint state against the controller's command of the same stamp (both
recorded by a third process). Feedforward against ``use_feedforward:
false``, for an exact plant and one whose platform is 20 % heavier.

Precondition of every comparison: the plant got every command, one period
apart (its ``gaps``, ``clock_restarts`` and ``commands_lost`` zero; but for
one jump per move of the demo's schedule at rest while the loop started,
which it logs (``loop_harness.rest_moves``): of the rest pose, the motion
whole; the tracking then counts from ``SETTLE`` s after the jump). A
command lost on the way (a backlog deeper than the links' history, on an
overloaded machine) makes the drives hold a torque over several periods,
which their gains are not tuned for: the platform runs away, and that is
no verdict on the feedforward. Each assertion carries the loop's counters
(``Recorder.diagnosis``).
"""

import time

from devkit import harness
from devkit.loop_harness import ClosedLoop
import numpy as np
import pytest
import yaml

DOMAIN = 'closed_loop'
#: Commands to record at 1 kHz: the 2 s rest phase, then one forth-and-back of the reference
#: example (8 s) and a little more. The machine may run the loop slower than real time
#: (time follows the stamps), so the test waits for the count, not for a time.
COUNT = 10_500
#: [s] after a jump of the stamps at rest (a move of the demo's schedule) before tracking counts.
SETTLE = 3.0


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
        # counters cover all: the recorder's own queues may lag the loop by seconds on a
        # busy machine (seen: 10 s was not enough once), the loop keeps running meanwhile
        caught_up = harness.wait_for(recorder.plant_caught_up, 60.0)
        time.sleep(0.3)
        stamps, errors = recorder.errors()
        status = recorder.last_status()
        diagnosis = f'{name}: {recorder.diagnosis()}'
        output = loop.output()
        moves = loop.rest_moves()
    assert caught_up, f'no plant status covers the recorded states: {diagnosis}'
    assert set(loop.codes.values()) == {0}, (loop.codes, diagnosis, output)
    assert 'Traceback' not in output, output
    assert stamps.size >= 0.99 * COUNT, (stamps.size, diagnosis, output)
    assert np.all(np.isfinite(errors)), (diagnosis, output)
    assert status.get('diverged') == '0' and status.get('commands_ignored') == '0', diagnosis
    jumps = int(status.get('gaps', -1)) + int(status.get('clock_restarts', -1))
    assert 0 <= jumps <= moves and status.get('commands_lost') == '0', \
        f'the plant missed commands (overloaded machine?): {diagnosis}\n{output}'
    if moves:
        diagnosis += f'; the demo moved its schedule {moves} time(s) at rest (late answers)'
        # the plant held the rest torque over that jump (CI: 188 ms): the drives' soft loop
        # then moves the platform for seconds, which is no verdict on the feedforward
        jumps = stamps[1:][(np.diff(stamps) > 1.5e6) & (stamps[1:] < stamps[0] + 4e9)]
        keep = stamps >= (jumps.max() if jumps.size else 0) + SETTLE * 1e9
        if jumps.size and keep.sum() >= 0.4 * COUNT:       # the rest phase: its first 4 s
            stamps, errors = stamps[keep], errors[keep]
            diagnosis += f' (tracking from {SETTLE:g} s after its jump)'
    print(diagnosis)
    return np.abs(errors).max(axis=0), diagnosis


def test_feedforward_tracks_an_exact_plant(prefix):
    with_ff, ff_diagnosis = run_loop(prefix, 'exact_ff')
    without, pd_diagnosis = run_loop(prefix, 'exact_pd', 'use_feedforward:=false')
    report = (f'max |q - q_cmd| [m] with feedforward {with_ff}, without {without}\n'
              f'{ff_diagnosis}\n{pd_diagnosis}')
    print(report)
    assert with_ff.max() <= 1e-5, report
    assert np.all(without >= 100 * with_ff), report


def test_feedforward_helps_a_heavier_plant(prefix, heavy_yaml):
    with_ff, ff_diagnosis = run_loop(prefix, 'heavy_ff', f'model_file:={heavy_yaml}')
    without, pd_diagnosis = run_loop(prefix, 'heavy_pd', f'model_file:={heavy_yaml}',
                                     'use_feedforward:=false')
    report = (f'heavy plant: max |q - q_cmd| [m] with feedforward {with_ff}, without '
              f'{without}\n{ff_diagnosis}\n{pd_diagnosis}')
    print(report)
    assert np.all(without >= 3 * with_ff), report
