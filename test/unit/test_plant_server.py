"""
plant_node's decisions without ROS: ``logic.plant_server.PlantServer`` (and its neighbours).

The server against ``simulation.ServoLoop`` run by hand on the same
commands; levels, stable messages and reasons; reset; noise (same seed,
same joint states; never on the plant); the status keys, documented in
doc/interface.md. Also ``status_rate.ChangeLimiter`` and ``StatusGate``, ``flow.FlowWindow``,
``motion_file`` and ``core.geometry.joint_centres``.
"""

import math
from pathlib import Path
import re

import numpy as np
import pytest
from upspru_dynamics import RobotModel
from upspru_dynamics.core.geometry import joint_centres, rotation_matrix
from upspru_dynamics.core.simulation import Plant, PlantIndex, ServoDrives, ServoLoop
from upspru_dynamics.core.state import Column
from upspru_dynamics.core.trajectory import reference_example
from upspru_dynamics.core.units import NS_PER_S
from upspru_dynamics.logic import motion_file
from upspru_dynamics.logic.flow import FlowWindow, SILENT_TIMEOUT, START_TIMEOUT
from upspru_dynamics.logic.plant_node_parameters import DEFAULTS
from upspru_dynamics.logic.plant_server import (Command, CONDITIONS, initial_state,
                                                PlantServer, seconds_text, StepTimes)
from upspru_dynamics.logic.status_rate import ChangeLimiter, StatusGate
from upspru_dynamics.logic.watchdog import ERROR, OK, WARN

REPO = Path(__file__).resolve().parents[2]
T0 = 1_000_000_000_000


@pytest.fixture(scope='module')
def model():
    return RobotModel.default()


@pytest.fixture(scope='module')
def commands(model):
    t, states = reference_example().sample(1000)
    sol = model.solve_batch(states[:300], parts=False)
    return sol.q.tolist(), sol.qd.tolist(), sol.tau.tolist()


def server(model, **changes):
    return PlantServer(model, DEFAULTS['initial_pose'], dict(DEFAULTS, **changes))


def command(stamp, q, qd, tau):
    """Make a Command stamped ``stamp`` [ns], as the node's reader does."""
    return Command(stamp, divmod(stamp, NS_PER_S), q, qd, tau)


def feed(srv, commands, n=300, start=T0):
    q, qd, tau = commands
    return [srv.command(command(start + k * 1_000_000, q[k], qd[k], tau[k])) for k in range(n)]


def test_the_server_is_the_servo_loop(model, commands):
    srv = server(model)
    outs = feed(srv, commands)
    loop = ServoLoop(Plant(model, initial_state(DEFAULTS['initial_pose'])),
                     ServoDrives(model.transmission, DEFAULTS['drive.kp'], DEFAULTS['drive.kd'],
                                 DEFAULTS['drive.torque_limit']),
                     DEFAULTS['max_gap'], DEFAULTS['max_hold'])
    q, qd, tau = commands
    for k, out in enumerate(outs):
        want = loop.command((k * 1_000_000) * 1e-9, q[k], qd[k], tau[k])
        assert out.published and not out.log
        assert out.q == list(want[0]) or np.allclose(out.q, want[0], atol=0, rtol=0)
        assert np.array_equal(out.effort, want[2])
    assert out.pose == loop.plant.y[PlantIndex.POSE]
    assert (srv.level, srv.message) == (OK, 'ok')
    values = dict(srv.key_values())
    assert values['steps'] == '300' and values['commands_received'] == '300'
    assert values['time'] == seconds_text(T0 + 299 * 1_000_000) == '1000.299000000'
    assert float(values['tracking_error']) > 0.0
    assert float(dict(srv.key_values())['tracking_error']) == 0.0     # reset per status


def test_levels_messages_and_reasons(model, commands):
    srv = server(model)
    q, qd, tau = commands
    assert srv.message == CONDITIONS['waiting']
    assert srv.command(command(T0, q[0], qd[0], tau[0])).changed is False   # OK -> OK
    out = srv.unreadable('names [] are not the joints')
    assert out.changed and srv.level == WARN and srv.message == 'command ignored'
    assert 'are not the joints' in srv.reason and not out.published
    out = srv.command(command(T0 - 5, q[0], qd[0], tau[0]))
    assert srv.reason == f'command ignored: stamp {T0 - 5} ns is before the plant time {T0} ns'
    out = srv.command(command(T0 + 1_000_000, [math.nan] * 4, qd[0], tau[0]))
    assert 'non-finite position' in srv.reason and srv.ignored == 3
    out = srv.command(command(T0 + 11_000_000, q[1], qd[1], tau[1]))        # 11 ms: a gap
    assert out.published and srv.message == 'command gap' and '11.000 ms' in srv.reason
    assert out.log[0] == 'warn'
    out = srv.command(command(T0 + 2_000_000_000, q[1], qd[1], tau[1]))     # over max_gap
    assert srv.message == 'clock restarted' and srv.loop.restarts == 1
    srv.command(command(T0 + 2_001_000_000, q[1], qd[1], tau[1]))
    assert (srv.level, srv.message) == (OK, 'ok')
    assert srv.commands_lost(3) and srv.message == 'commands lost upstream'
    assert srv.lost == 3
    # a huge command makes the plant diverge: ERROR, back at initial_pose, counted
    big = [1e6] * 4
    for k in range(200):
        out = srv.command(command(T0 + 2_002_000_000 + k * 1_000_000, big, [0.0] * 4, big))
        if srv.diverged:
            break
    if srv.diverged:
        assert srv.level == ERROR and srv.message == 'plant diverged' and out.log[0] == 'error'
        assert srv.loop.time is None


def test_reset_keeps_the_counters(model, commands):
    srv = server(model)
    feed(srv, commands, 50)
    moved = srv.pose()
    srv.reset()
    assert srv.resets == 1 and srv.loop.steps == 50 and srv.received == 50
    assert srv.pose() != moved and srv.message == 'reset to initial_pose'
    pose_columns = np.r_[Column.Z, Column.ORIENTATION]
    assert np.allclose(srv.pose(), initial_state(DEFAULTS['initial_pose']).data[pose_columns])
    assert srv.loop.time is None and srv.loop.torque == [0.0] * 4
    q, qd, tau = commands
    out = srv.command(command(T0 + 10 ** 9, q[0], qd[0], tau[0]))    # a new clock, no gap
    assert out.published and srv.loop.gaps == 0 and srv.level == OK


def test_noise_is_on_joint_states_only_and_reproducible(model, commands):
    clean = feed(server(model), commands, 100)
    noisy = [server(model, **{'noise.position': 1e-4, 'noise.velocity': 1e-3,
                              'noise.effort': 1e-2, 'noise.seed': 7}) for _ in range(2)]
    runs = [feed(srv, commands, 100) for srv in noisy]
    for a, b, c in zip(*runs, clean):
        assert a.q == b.q and a.qd == b.qd and a.effort == b.effort       # same seed
        assert a.pose == c.pose                                            # plant untouched
        assert a.q != c.q
    dq = np.array([a.q for a in runs[0]]) - np.array([c.q for c in clean])
    assert 0.5e-4 < dq.std() < 2e-4
    other = feed(server(model, **{'noise.position': 1e-4, 'noise.seed': 8}), commands, 5)
    assert other[0].q != runs[0][0].q


def test_tracking_error_is_against_the_true_state(model, commands):
    # the noise is on joint_states only: tracking_error is the plant's true q against q_cmd
    q_cmd = commands[0]
    clean = feed(server(model), commands, 100)
    true_error = max(abs(a - b) for out, cmd in zip(clean, q_cmd) for a, b in zip(out.q, cmd))
    noisy = server(model, **{'noise.position': 1e-3, 'noise.seed': 3})
    outs = feed(noisy, commands, 100)
    seen = max(abs(a - b) for out, cmd in zip(outs, q_cmd) for a, b in zip(out.q, cmd))
    assert seen > 100 * true_error                  # what was published is noisy
    assert dict(noisy.key_values())['tracking_error'] == f'{true_error:.6e}'


def test_status_keys_are_documented(model):
    srv = server(model)
    level, message, values = srv.status(
        inactive=3, lifecycle_state='active', command_publishers=1,
        subscribers=[('joint_states_subscribers', 2), ('sim_platform_pose_subscribers', 0),
                     ('sim_robot_markers_subscribers', 1)], node='/x/plant_node')
    assert (level, message) == (OK, 'waiting for the first command')
    assert values[-7:] == [
        ('commands_inactive', '3'), ('lifecycle_state', 'active'), ('command_publishers', '1'),
        ('joint_states_subscribers', '2'), ('sim_platform_pose_subscribers', '0'),
        ('sim_robot_markers_subscribers', '1'), ('node', '/x/plant_node')]
    text = (REPO / 'doc' / 'interface.md').read_text()
    plant = text[text.index('## Node `plant_node`'):]
    plant = plant[:plant.index('\n## ', 4)]
    keys = [k for k, _ in values]
    assert len(keys) >= 15 and keys[0] == 'time' and keys[-1] == 'node'
    for key in keys:
        assert f'`{key}`' in plant, key
    source = (REPO / 'upspru_dynamics' / 'nodes' / 'plant_node.py').read_text()
    for key in re.findall(r"\('(\w+_subscribers)', self\._\w+_pub\)", source):
        assert key in dict(values), key             # the node's outputs, all in the test


def test_step_times_and_seconds_text():
    times = StepTimes()
    assert math.isnan(times.quantile(0.5))
    for k in range(100):
        times.add(1e-3 if k < 90 else 1e-2)
    assert times.quantile(0.5) == pytest.approx(1e-3, rel=0.05)
    assert times.quantile(0.99) == pytest.approx(1e-2, rel=0.05)
    assert seconds_text(-1_500_000_000) == '-1.500000000' and seconds_text(0) == '0.000000000'


def test_change_limiter():
    limiter = ChangeLimiter(4.0)
    assert limiter.allow(0.0) and not limiter.allow(0.1) and limiter.allow(0.26)
    assert limiter.held == 1
    with pytest.raises(ValueError):
        ChangeLimiter(0.0)


def published(gate, events, period=0.1):
    """
    Run a node's status rule: (level, message) of each status published.

    ``events``: (time [s], level, message) of the changes of level, in order;
    besides them a periodic status every ``period`` s, showing the level then.
    """
    out, level, message, tick = [], OK, 'ok', 0.0
    for now, new_level, new_message in events + [(1.0, None, None)]:
        while tick <= now:
            out.append(gate.shown(level, (message,)))
            tick += period
        if new_level is None:
            break
        level, message = new_level, new_message
        if gate.changed(now, level, (message,)):
            out.append(gate.shown(level, (message,)))
    return [(lvl, texts[0]) for lvl, texts in out]


def test_every_status_carries_the_worst_level_since_the_last():
    # ignored (WARN, out at once), ok, a one-command gap (WARN), ok: all inside the limiter's
    # 0.25 s window, between two periodic statuses
    events = [(0.101, WARN, 'command ignored'), (0.102, OK, 'ok'), (0.103, WARN, 'command gap'),
              (0.104, OK, 'ok')]
    statuses = published(StatusGate(), events)
    assert statuses[:4] == [(OK, 'ok'), (OK, 'ok'), (WARN, 'command ignored'),
                            (WARN, 'command gap')]
    assert set(statuses[4:]) == {(OK, 'ok')}                  # then the level now
    limiter = ChangeLimiter()                               # the rule before: the level now
    before = [(OK, 'ok')] + [(lvl, msg) for now, lvl, msg in events if limiter.allow(now)]
    assert before == [(OK, 'ok'), (WARN, 'command ignored')]   # the gap was never shown
    gate = StatusGate()
    assert gate.changed(0.0, ERROR, ('singular',)) and gate.shown(ERROR, ('singular',)) == \
        (ERROR, ('singular',))
    assert not gate.changed(0.1, WARN, ('near',)) and not gate.changed(0.2, ERROR, ('joint',))
    assert not gate.changed(0.21, OK, ('OK',))
    assert gate.shown(OK, ('OK',)) == (ERROR, ('joint',))       # the worst, with its reason
    assert gate.shown(OK, ('OK',)) == (OK, ('OK',))
    assert not gate.changed(0.22, WARN, ('first',)) and not gate.changed(0.23, WARN, ('second',))
    assert gate.shown(WARN, ('now',)) == (WARN, ('now',))       # as bad now: the current reason


def test_flow_window():
    flow = FlowWindow(3, 0.2, topics=2, silent_timeout=0.1)
    for k in range(3):
        assert flow.may_publish(0.0)
        flow.sent(k)
    assert not flow.may_publish(0.01)             # 3 unanswered
    flow.answer(1, 0, 0.02)                        # the controller answers 0
    assert flow.outstanding(0.02) == 2 and flow.may_publish(0.02)
    flow.sent(3)
    flow.answer(0, 0, 0.03)                        # the plant answers too: it counts first
    assert flow.outstanding(0.03) == 3 and not flow.may_publish(0.03)
    assert not flow.silent(0.12) and not flow.may_publish(0.12)
    assert flow.silent(0.2) and flow.may_publish(0.2) and not flow.open   # silent: a probe
    assert flow.unanswered == 3
    for k in range(4, 7):
        flow.sent(k)
    assert flow.may_publish(0.3) and flow.open                  # silent for the timeout: open
    flow.answer(0, 6, 0.31)
    assert flow.may_publish(0.31) and not flow.open
    # answered by the controller (topic 1) and not yet by the plant: slow, not silent
    for k in range(7, 10):
        flow.sent(k)
    flow.answer(1, 9, 0.32)
    assert not flow.silent(0.45) and not flow.may_publish(0.45)
    flow.sent(10)
    assert flow.silent(0.46)                    # one out that nobody answered


def test_flow_window_sends_another_window_before_the_first_answer():
    # the answers of the first setpoints are lost while the loop is being matched
    flow = FlowWindow(2, 2.0, silent_timeout=0.1)
    assert flow.start_timeout == START_TIMEOUT == 0.1
    for k in range(2):
        assert flow.may_publish(10.0)
        flow.sent(k)
    assert not flow.may_publish(10.05) and not flow.open
    assert flow.may_publish(10.11) and not flow.open             # another window, still closed
    assert flow.outstanding(10.11) == 0
    for k in range(2, 4):
        assert flow.may_publish(10.11)
        flow.sent(k)
    assert not flow.may_publish(10.15)                            # at most a window at a time
    assert not flow.answered_ever
    flow.answer(0, 3, 10.2)                                        # answers come
    assert flow.answered_ever
    assert flow.may_publish(10.2) and not flow.open
    for k in range(4, 6):
        flow.sent(k)
    assert not flow.silent(10.25) and not flow.may_publish(10.25) and not flow.open
    # answered once, then silent: that window is given up on, another may go (a probe)
    assert flow.silent(10.31) and flow.may_publish(10.31) and not flow.open
    assert flow.unanswered == 2 and flow.outstanding(10.31) == 0
    for k in range(6, 8):
        flow.sent(k)
    assert not flow.may_publish(10.35)                            # at most a window a probe
    assert flow.may_publish(10.42) and flow.unanswered == 4
    flow.sent(8)
    flow.sent(9)
    assert flow.silence(12.1) == pytest.approx(1.9)
    assert flow.may_publish(12.21) and flow.open                  # then open, as ever
    flow.answer(0, 9, 12.3)
    assert not flow.silent(12.3) and flow.may_publish(12.3) and not flow.open
    # nothing answers at all: windows every 0.1 s, then open after the timeout, as ever
    silent = FlowWindow(1, 0.5)
    sent = 0
    for k in range(100):
        now = 0.01 * k
        if silent.may_publish(now):
            if silent.open:
                assert now > 0.5
                break
            silent.sent(k)
            sent += 1
    assert silent.open and sent <= 6 and not silent.answered_ever
    assert FlowWindow(2, 0.05).start_timeout == 0.05              # never above the timeout
    assert FlowWindow(2, 0.05).silent_timeout == 0.05
    with pytest.raises(ValueError, match='start_timeout'):
        FlowWindow(2, 1.0, start_timeout=0.0)
    with pytest.raises(ValueError, match='silent_timeout'):
        FlowWindow(2, 1.0, silent_timeout=0.0)


def test_flow_window_waits_out_a_hiccup_of_the_loop():
    # answered, then a silence shorter than SILENT_TIMEOUT (a busy machine): waited for, no
    # window given up on (it would overflow the queues) and not silent (no catch-up)
    flow = FlowWindow(2, 2.0)
    assert flow.silent_timeout == SILENT_TIMEOUT == 0.5
    for k in range(2):
        assert flow.may_publish(0.0)
        flow.sent(k)
    flow.answer(0, 0, 0.01)
    flow.sent(2)
    for now in (0.1, 0.3, 0.5):
        assert not flow.may_publish(now) and not flow.silent(now) and not flow.open
    assert flow.unanswered == 0
    flow.answer(0, 2, 0.45 + 0.1)                                  # the backlog answered
    assert flow.may_publish(0.55) and flow.unanswered == 0
    flow.sent(3)
    flow.sent(4)
    assert flow.silent(1.06) and flow.may_publish(1.06)            # longer: silent, a probe
    assert flow.unanswered == 2


def test_motion_files(tmp_path):
    t, rows = motion_file.reference_motion(100.0)
    assert t[0] == 0.0 and rows.shape == (len(t), motion_file.WIDTH)
    times, cycle = motion_file.back_and_forth(t, rows)
    assert len(times) == 2 * len(t) - 2 and np.all(np.diff(times) > 0)
    assert motion_file.cycle_duration(t) == pytest.approx(2 * t[-1])
    sign = np.ones(motion_file.WIDTH)
    sign[Column.TWIST] = -1.0                             # the way back: twist reversed
    assert np.allclose(cycle[len(t)], rows[-2] * sign)
    path = tmp_path / 'm.csv'
    path.write_text('t,z,qx,qy,qz,qw,vz\n1.0,0.4,0,0,0,1,0.1\n1.5,0.41,0,0,0,1,0\n')
    t, rows = motion_file.read_csv_motion(path)
    assert list(t) == [0.0, 0.5] and rows[0, Column.Z] == 0.4 and rows[0, Column.VZ] == 0.1
    for text, problem in (('t,z,qx,qy,qz\n0,1,0,0,0\n', "missing required column 'qw'"),
                          ('t,z,qx,qy,qz,qw,nope\n', "column 'nope'"),
                          ('t,z,qx,qy,qz,qw\n0,0.4,0,0,0,1\n0,0.4,0,0,0,1\n', 'line 3'),
                          ('t,z,qx,qy,qz,qw\n0,x,0,0,0,1\n', 'non-numeric'),
                          ('t,z,qx,qy,qz,qw\n', 'no data rows')):
        path.write_text(text)
        with pytest.raises(ValueError, match=re.escape(problem)):
            motion_file.read_csv_motion(path)


def test_joint_centres(model):
    quat = np.array([0.03, -0.02, 0.0871557, 0.9961947])
    b, A = joint_centres(model, (0.0, 0.0, 0.45), quat * 2.0)         # normalised
    params = model.parameters
    R = rotation_matrix(quat)
    assert np.allclose(R @ R.T, np.eye(3), atol=1e-12)
    assert np.array_equal(b, np.asarray(params.base_points))
    assert np.allclose(A, [0, 0, 0.45] + np.asarray(params.platform_points) @ R.T, atol=1e-15)
    sol = model.solve(initial_state([0.45, *(quat / np.linalg.norm(quat))]))
    assert np.allclose(np.linalg.norm(A - b, axis=1)[1:], sol.q[1:], atol=1e-12)
    assert A[0, 2] == pytest.approx(sol.q[0])
    with pytest.raises(ValueError):
        rotation_matrix([0, 0, 0, 0])


def test_rate_gate():
    from upspru_dynamics.logic.status_rate import RateGate
    gate = RateGate(20.0)
    assert not gate.take(0.0)                     # nothing changed
    gate.changed()
    assert gate.take(0.0) and not gate.take(0.01)
    gate.changed()
    assert not gate.take(0.04) and gate.take(0.05) and not gate.pending
    gate.configure(0.0)
    gate.changed()
    assert not gate.take(10.0)
