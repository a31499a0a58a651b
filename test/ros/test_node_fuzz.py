"""
Topic-level fuzzing of dynamics_node, the short CI versions (three domains).

The generator, oracle and checks are bench/fuzz_node.py's (``make fuzz``
runs >= 100,000 items). Each case has a fixed seed, printed with its
report; UPSPRU_FUZZ_SEED=n runs every case with seed n instead.
``DOMAIN``: ``sync_policy: exact``, no wrench (and a backlog of good sets);
``WRENCH_DOMAIN``: exact with updates of the held wrench, good and hostile;
``LATEST_DOMAIN``: ``sync_policy: latest`` (poses, held twist and accel)
with wrench updates.
Every case also sends the integration inputs (bench/fuzz_integration.py):
chunks of ``setpoint/point`` messages, whole ``trajectory/platform``
trajectories and ``joint_states``, good and hostile. plant_node's
``actuator/command``: test_plant_fuzz.py.
"""

import os
import time

from bench import fuzz_node as fuzz
from devkit import expected, harness
import numpy as np
import pytest
from upspru_dynamics.core.state import Column, WIDTH

DOMAIN = 'node_fuzz'
NS = '/test_node_fuzz'
WRENCH_DOMAIN = 'node_fuzz_wrench'
WRENCH_NS = '/test_node_fuzz_wrench'
LATEST_DOMAIN = 'node_fuzz_latest'
LATEST_NS = '/test_node_fuzz_latest'


@pytest.fixture(scope='module')
def fuzzed(tmp_path_factory):
    prefix = harness.install_prefix()
    node = fuzz.start_node(prefix, DOMAIN, NS, tmp_path_factory.mktemp('fuzz'))
    with harness.peer_of(node, DOMAIN, NS, wrench=False, depth=fuzz.DEPTH) as peer:
        yield peer


def _seed(fixed):
    seed = int(os.environ.get('UPSPRU_FUZZ_SEED') or fixed)
    print(f'fuzz seed {seed} (replay: UPSPRU_FUZZ_SEED={seed}; make fuzz SEED={seed})')
    return seed


def _assert_integration(res):
    """Points, trajectories and joint states of every kind were sent and checked."""
    kinds, info = res['kinds'], res['integration']
    assert kinds.get('point_good', 0) >= 20 and kinds.get('point_count', 0) > 0
    assert sum(v for k, v in kinds.items() if k.startswith('point_')) >= 100
    assert info['trajectories'] >= 5 and 0 < info['trajectories_converted'] < \
        info['trajectories']
    assert info['joint_states_sent'] >= 40 and info['platform_poses'] > 0
    assert res['counters']['joint_states_received'] == info['joint_states_sent']


def test_fuzz_short(fuzzed):
    seed = _seed(3)
    res = fuzz.run(3000, seed, fuzzed, fuzzed.proc)
    print(fuzz.format_report(res, seed))
    assert not res['failures'], fuzz.format_report(res, seed)
    _assert_integration(res)
    assert res['good'] >= 500 and res['judged'] >= 2000
    assert res['commands_seen'] == res['served_expected'] > 0
    assert res['node_log_bytes'] < 20_000             # rejections are logged rate-limited


def test_a_backlog_of_complete_sets_is_served_in_full(fuzzed):
    """500 good sets back to back (far above 1 kHz): every one served, none dropped."""
    rows = fuzz.good_rows()
    gen = fuzz.Generator(7, fuzz.Oracle(), rows)
    gen.stamp = 1_750_000_000 * fuzz.NS_PER_S       # after the fuzz run's stamps
    before = len(fuzzed.command_log)
    stamps = []
    for k in range(500):
        _, msgs, stamp = gen.complete('good', rows[k % len(rows)])
        for topic, msg in msgs:
            fuzzed.pubs[topic].publish(msg)
        stamps.append(stamp)
    assert fuzzed.wait_command(stamps[-1], 20.0) is not None
    time.sleep(0.2)
    got = {fuzz.NS_PER_S * m.header.stamp.sec + m.header.stamp.nanosec: m
           for m in fuzzed.command_log[before:]}
    missing = [s for s in stamps if s not in got]
    assert not missing, f'{len(missing)} of 500 sets not served'
    for k in (0, 137, 499):
        data = np.zeros(WIDTH)
        data[:Column.JX] = rows[k % len(rows)]          # pose, twist, accel
        sol = expected.owed(data)
        np.testing.assert_allclose(got[stamps[k]].effort, sol.tau, rtol=0, atol=1e-9)


def _fuzz_node(tmp_path_factory, domain, ns, sync_policy):
    """Start a fuzz node of its own; yield its peer (matched on the wrench topic too)."""
    prefix = harness.install_prefix()
    node = fuzz.start_node(prefix, domain, ns, tmp_path_factory.mktemp('fuzz'),
                           sync_policy=sync_policy)
    with harness.peer_of(node, domain, ns, wrench=True, depth=fuzz.DEPTH) as peer:
        yield peer


@pytest.fixture
def fuzzed_wrench(tmp_path_factory):
    yield from _fuzz_node(tmp_path_factory, WRENCH_DOMAIN, WRENCH_NS, 'exact')


@pytest.fixture
def fuzzed_latest(tmp_path_factory):
    yield from _fuzz_node(tmp_path_factory, LATEST_DOMAIN, LATEST_NS, 'latest')


def _updates(res, topic):
    return sum(v for k, v in res['updates'].items() if k.startswith(topic + ' '))


def test_fuzz_short_wrench(fuzzed_wrench):
    """Exact sets with the held wrench updated between chunks: torques with it, rejections."""
    seed = _seed(43)
    res = fuzz.run(3000, seed, fuzzed_wrench, fuzzed_wrench.proc, wrench=True)
    print(fuzz.format_report(res, seed))
    assert not res['failures'], fuzz.format_report(res, seed)
    assert res['judged'] >= 2000 and res['good'] >= 500
    assert _updates(res, 'wrench') >= 10 and res['probes'] >= _updates(res, 'wrench')
    assert res['served_with_wrench'] >= 200 and res['kinds']['wrench_repeat'] > 0
    _assert_integration(res)
    assert res['commands_seen'] == res['served_expected'] > 0
    assert res['node_log_bytes'] < 20_000


def test_fuzz_short_latest(fuzzed_latest):
    """sync_policy latest: poses with held (fresh, stale, hostile) twist, accel and wrench."""
    seed = _seed(44)
    res = fuzz.run(3000, seed, fuzzed_latest, fuzzed_latest.proc, wrench=True,
                   sync_policy='latest')
    print(fuzz.format_report(res, seed))
    assert not res['failures'], fuzz.format_report(res, seed)
    assert res['judged'] >= 2500 and res['good'] >= 500
    assert _updates(res, 'twist') >= 2 and _updates(res, 'accel') >= 2
    assert _updates(res, 'twist') + _updates(res, 'accel') >= 10
    assert res['served_with_zeroed'] > 0 and res['kinds']['age_edge'] > 0
    assert res['served_with_wrench'] > 0
    assert res['counters']['setpoints_dropped'] == 0
    _assert_integration(res)
    assert res['commands_seen'] == res['served_expected'] > 0
    assert res['node_log_bytes'] < 20_000
