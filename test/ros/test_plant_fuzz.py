"""
Topic-level fuzzing of plant_node, the short CI version.

The generator, oracle and checks are bench/fuzz_plant.py's: hostile
``actuator/command`` JointStates (NaN / inf, wrong names and lengths,
stamps backwards, jumps over max_gap, huge values) in chunks ending on an
awaited good command. Fixed seed, printed with its report;
UPSPRU_FUZZ_SEED=n runs it with seed n instead.
"""

import os

from bench import fuzz_plant as fuzz
from devkit import harness
import pytest

DOMAIN = 'plant_fuzz'
NS = '/test_plant_fuzz'


@pytest.fixture
def plant():
    prefix = harness.install_prefix()
    node = fuzz.start_plant(prefix, DOMAIN, NS)
    cpeer = fuzz.CommandPeer(DOMAIN, NS)
    try:
        assert cpeer.wait_matched(), node.output()
        yield cpeer, node
    finally:
        cpeer.close()
        code = node.stop()
        assert code == 0 and 'Traceback' not in node.output(), node.output()


def test_plant_fuzz_short(plant):
    """Hostile commands: alive, finite, every joint state the oracle's, counted as it counts."""
    cpeer, node = plant
    seed = int(os.environ.get('UPSPRU_FUZZ_SEED') or 71)
    print(f'plant fuzz seed {seed} (replay: UPSPRU_FUZZ_SEED={seed}; '
          f'python -m bench.fuzz_plant --seed {seed})')
    res = fuzz.run(3000, seed, cpeer, node)
    print(fuzz.format_report(res, seed))
    assert not res['failures'], fuzz.format_report(res, seed)
    want = res['oracle']
    assert want['commands_ignored'] >= 500 and want['clock_restarts'] >= 20
    assert want['gaps'] >= 20 and want['steps'] >= 1500
    assert res['joint_states_seen'] == res['expected_states'] == want['steps']
