"""
dynamics_node in joint_force mode with the breakdown and on_error: zero_effort.

And the status of a one-setpoint WARN inside the change limiter's window: it
reaches /diagnostics (every status carries the worst level since the last).
"""

import itertools
import time

from devkit import expected, harness
import numpy as np
import pytest
from upspru_dynamics.core.state import Column
from upspru_dynamics.core.trajectory import reference_example
import yaml

DOMAIN = 'node_modes'
NS = '/test_node_modes'
NAMES = ['lift', 'leg1', 'leg2', 'leg3']
MODEL = expected.default_model()
ROWS = reference_example()(np.linspace(0.0, 4.0, 21)).data
_stamps = itertools.count(time.time_ns() // 1_000_000 * 1_000_000, 1_000_000)


@pytest.fixture(scope='module')
def peer(tmp_path_factory):
    prefix = harness.install_prefix()
    params = tmp_path_factory.mktemp('modes') / 'params.yaml'
    params.write_text(yaml.safe_dump({'/**': {'ros__parameters': {
        'effort_mode': 'joint_force', 'publish_breakdown': True, 'on_error': 'zero_effort',
        'joint_names': NAMES, 'qos': {'depth': 100}}}}))
    proc = harness.NodeProcess([harness.executable(prefix, 'dynamics_node'), '--ros-args',
                                '--params-file', params, '-r', f'__ns:={NS}'],
                               env=harness.ros_env(DOMAIN, prefix))
    with harness.peer_of(proc, DOMAIN, NS) as client:
        yield client


def serve(peer, row, timeout=5.0):
    stamp = next(_stamps)
    peer.send(row, stamp)
    return stamp, peer.wait_command(stamp, timeout)


def test_joint_force_effort_is_the_axial_force(peer):
    for row in ROWS[1::4]:
        stamp, cmd = serve(peer, row)
        assert cmd is not None, peer.explain(peer.proc)
        sol = expected.owed(row)
        assert list(cmd.name) == NAMES
        np.testing.assert_allclose(cmd.position, sol.q, rtol=0, atol=1e-9)
        np.testing.assert_allclose(cmd.effort, sol.force, rtol=0, atol=1e-9)
        np.testing.assert_allclose(cmd.effort, MODEL.transmission * sol.tau, rtol=1e-12)


def test_breakdown_rows_sum_to_the_effort(peer):
    stamp, cmd = serve(peer, ROWS[7])

    def sums_to_effort(msg):      # the breakdown has no header: find the one of this command
        rows = np.array(msg.data).reshape(8, 4)
        return np.allclose(rows[:4].sum(0), cmd.effort, rtol=0, atol=1e-9)

    end = time.monotonic() + 5.0
    msg = None
    while msg is None and time.monotonic() < end:
        with peer.lock:
            msg = next((m for m in reversed(peer.breakdowns) if sums_to_effort(m)), None)
        time.sleep(0.01)
    assert msg is not None, 'no breakdown whose body rows sum to the effort'
    dims = [(d.label, d.size, d.stride) for d in msg.layout.dim]
    assert dims == [('component', 8, 32), ('actuator', 4, 4)]
    rows = np.array(msg.data).reshape(8, 4)
    np.testing.assert_allclose(rows[:4].sum(0), cmd.effort, rtol=0, atol=1e-9)
    np.testing.assert_allclose(rows[4:].sum(0), cmd.effort, rtol=0, atol=1e-9)
    sol = expected.solve_row(MODEL, ROWS[7], parts=True)
    np.testing.assert_allclose(rows[:4], sol.tau_by_body * MODEL.transmission, atol=1e-9)
    np.testing.assert_allclose(rows[4:], sol.tau_by_cause * MODEL.transmission, atol=1e-9)


def test_zero_effort_on_error_holds_the_last_valid_position(peer):
    stamp, good = serve(peer, ROWS[9])
    assert good is not None
    bad = ROWS[10].copy()
    bad[Column.Z] = float('nan')
    stamp, cmd = serve(peer, bad)
    assert cmd is not None, 'zero_effort publishes for a rejected setpoint'
    assert list(cmd.position) == list(good.position)
    assert list(cmd.velocity) == [0.0] * 4 and list(cmd.effort) == [0.0] * 4
    stamp, cmd = serve(peer, ROWS[10])
    assert cmd is not None and abs(cmd.effort[0]) > 1.0


def test_never_a_non_finite_command(peer):
    assert peer.command_log
    for cmd in peer.command_log:
        assert np.isfinite(np.concatenate([cmd.position, cmd.velocity, cmd.effort])).all()


def test_a_one_setpoint_warn_inside_the_limiters_window_reaches_diagnostics(tmp_path):
    near = ROWS[10].copy()                  # raised: a joint within joint_margin of its limit
    near[Column.Z] += 0.578 - MODEL.solve(ROWS[10]).q.max()
    q = MODEL.solve(near).q
    assert 0.58 - 0.005 < q.max() < 0.58 and q.min() > 0.32 + 0.005
    ns = NS + '_latched'
    with harness.serving(tmp_path, DOMAIN, ns, {'diagnostics_rate': 2.0,
                                                'stale_timeout': 10.0}) as peer:
        mark = peer.status_mark()
        # an ERROR (a wrong frame: a change, published at once), then within a few ms, inside
        # the change limiter's window: OK, the WARN of one setpoint, OK again
        stamp = next(_stamps)
        peer.send(ROWS[10], stamp, frames=('world', 'base', 'base'))
        for row in (ROWS[10], near, ROWS[10]):
            stamp = next(_stamps)
            peer.send(row, stamp)
        assert peer.wait_command(stamp, 5.0) is not None, peer.explain(peer.proc)
        time.sleep(1.2)                     # two periodic statuses at 2 Hz
        with peer.lock:
            statuses = list(peer.statuses[mark:])
    levels = [(s.level, s.message) for s in statuses]
    warned = [s for s in statuses if s.level == b'\x01']
    assert warned and 'within joint_margin' in warned[0].message, levels
    assert harness.key_values(warned[0])['reason'] == warned[0].message
    assert statuses[-1].level == b'\x00' and statuses[-1].message == 'OK', levels
