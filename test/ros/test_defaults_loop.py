"""
The three nodes started by hand with their defaults close the loop.

``demo_setpoints``, ``dynamics_node`` and ``plant_node`` are started one
after the other in one namespace, with no parameter at all, as ``ros2 run``
starts them, in several orders. The motion must start at rest and lose
nothing (but for the demo's one jump of its schedule at rest when the loop's
answers come late: the plant counts it, a gap or a clock restart): the
plant tracks the reference example to 1e-5 m (max over the
run of |q - q_cmd| per actuator, the plant's joint state against the
command of the same stamp), at least 100 times better than the drives
alone (``use_feedforward: false``, the one parameter given). With a CPU hog
beside them the loop may fall behind: it must not run away, and whatever
the plant could not follow (gaps, losses) it reports in its status.
"""

import subprocess
import sys
import time

from devkit import harness
from devkit.loop_harness import Recorder, rest_moves
import numpy as np
import pytest

DOMAIN = 'defaults_loop'
#: Commands to record at 1 kHz: the rest phase, one forth-and-back (8 s) and a little more.
COUNT = 10_500
START_GAP = 1.5          # [s] between two nodes started by hand


@pytest.fixture(scope='module')
def prefix():
    return harness.install_prefix()


class Graph:
    """A node of its own that only looks at the ROS graph (it subscribes to nothing)."""

    def __init__(self, namespace):
        import rclpy
        self.context = rclpy.Context()
        rclpy.init(context=self.context, domain_id=harness.domain(DOMAIN))
        self.node = rclpy.create_node('graph_probe', namespace=namespace, context=self.context)
        self.ns = namespace

    def loop_closed(self):
        n, ns = self.node, self.ns
        return (n.count_subscribers(f'{ns}/setpoint/pose') >= 1
                and n.count_publishers(f'{ns}/actuator/command') >= 1
                and n.count_subscribers(f'{ns}/actuator/command') >= 1
                and n.count_publishers(f'{ns}/joint_states') >= 1)

    def close(self):
        import rclpy
        self.node.destroy_node()
        rclpy.try_shutdown(context=self.context)


def run_by_hand(prefix, name, order, plant_args=(), hog=False):
    """Start the nodes in ``order`` (defaults), record the loop; (errors, status, diagnosis)."""
    ns = f'/test_defaults_loop_{name}'
    env = harness.ros_env(DOMAIN, prefix)
    procs, hogs, recorder, graph = [], [], None, None
    try:
        if hog:
            hogs = [subprocess.Popen([sys.executable, '-c', 'while True: pass'])
                    for _ in range(2)]
        for exe in order:
            args = list(plant_args) if exe == 'plant_node' else []
            procs.append((exe, harness.NodeProcess(
                [harness.executable(prefix, exe), '--ros-args', '-r', f'__ns:={ns}', *args],
                env=env)))
            time.sleep(START_GAP)
        graph = Graph(ns)
        output = lambda: '\n'.join(f'--- {n}\n{p.output()[-3000:]}' for n, p in procs)  # noqa
        assert harness.wait_for(graph.loop_closed, 30.0), output()
        recorder = Recorder(DOMAIN, ns)
        harness.wait_for(lambda: min(len(recorder.states), len(recorder.commands)) >= COUNT,
                         180.0 if hog else 90.0)
        harness.wait_for(recorder.plant_caught_up, 60.0)
        time.sleep(0.3)
        stamps, errors = recorder.errors()
        status = recorder.last_status()
        statuses = list(recorder.statuses)
        diagnosis = f'{name}: {recorder.diagnosis()}'
    finally:
        for p in hogs:
            p.kill()
            p.wait()
        codes = {exe: proc.stop() for exe, proc in reversed(procs)}
        if recorder is not None:
            recorder.close()
        if graph is not None:
            graph.close()
    out = '\n'.join(f'--- {n}\n{p.output()[-3000:]}' for n, p in procs)
    plant_log = dict(procs)['plant_node'].output()
    demo_log = dict(procs)['demo_setpoints'].output()
    moved = rest_moves(demo_log)
    diagnosis += ''.join(f'\n  demo: {line}' for line in demo_log.splitlines()
                         if 'the clock' in line)
    assert set(codes.values()) == {0}, (codes, out)
    assert 'Traceback' not in out, out
    assert stamps.size >= 0.99 * COUNT, (stamps.size, diagnosis, out)
    print(diagnosis + (f'; the demo moved its schedule {moved} time(s) at rest (late answers)'
                       if moved else ''))
    return errors, status, statuses, diagnosis, plant_log, moved


def report(name, errors):
    rms = np.sqrt(np.mean(errors ** 2, axis=0))
    worst = np.abs(errors).max(axis=0)
    return f'{name}: max |q - q_cmd| {worst} m, RMS {rms} m'


def test_defaults_close_the_loop_in_any_order(prefix):
    runs = {}
    for name, order in (('plant_last', ('demo_setpoints', 'dynamics_node', 'plant_node')),
                        ('controller_last', ('plant_node', 'demo_setpoints', 'dynamics_node'))):
        errors, status, _, diagnosis, _, moved = run_by_hand(prefix, name, order)
        assert np.all(np.isfinite(errors)), diagnosis
        # the demo's one jump at rest when the answers came late: a gap or a clock restart
        jumps = int(status.get('gaps', -1)) + int(status.get('clock_restarts', -1))
        assert 0 <= jumps <= moved and (
            status.get('commands_lost'), status.get('diverged'),
            status.get('commands_ignored')) == ('0', '0', '0'), \
            f'the plant missed commands ({moved} move(s) at rest logged): {diagnosis}'
        runs[name] = errors
    errors, status, _, pd_diagnosis, _, _ = run_by_hand(
        prefix, 'pd_demo_last', ('dynamics_node', 'plant_node', 'demo_setpoints'),
        plant_args=('-p', 'use_feedforward:=false'))
    without = np.abs(errors).max(axis=0)
    lines = [report(name, e) for name, e in runs.items()] + [report('without feedforward',
                                                                    errors)]
    for name, e in runs.items():
        with_ff = np.abs(e).max(axis=0)
        ratio = without / with_ff
        lines.append(f'{name}: ratio without / with feedforward (max) {ratio}; RMS ratio '
                     f'{np.sqrt(np.mean(errors ** 2, 0)) / np.sqrt(np.mean(e ** 2, 0))}')
    text = '\n'.join(lines + [pd_diagnosis])
    print(text)
    for name, e in runs.items():
        with_ff = np.abs(e).max(axis=0)
        assert with_ff.max() <= 1e-5, text
        assert np.all(without >= 100 * with_ff), text


def test_with_a_cpu_hog_the_loop_does_not_run_away(prefix):
    errors, status, statuses, diagnosis, plant_log, _ = run_by_hand(
        prefix, 'hog', ('plant_node', 'dynamics_node', 'demo_setpoints'), hog=True)
    print(report('with a CPU hog', errors))
    assert np.all(np.isfinite(errors)), diagnosis
    assert status.get('diverged') == '0', diagnosis
    missed = int(status['gaps']) + int(status['clock_restarts']) + int(
        status['commands_lost'] if status['commands_lost'].isdigit() else 0)
    worst = float(np.abs(errors).max())
    if missed:          # it could not follow everything: it said so, and stayed near
        # A WARN of the plant lasts one command; the status after it carries it (the worst
        # level since the last status), under the reason of the first WARN since: its log
        # always names each one.
        assert any(s.level[0] == 1 and s.message in ('command gap', 'commands lost upstream',
                                                     'clock restarted') for s in statuses) \
            or any('[WARN]' in line and phrase in line for line in plant_log.splitlines()
                   for phrase in ('command gap:', 'clock restarted:', 'lost on the way')), \
            (diagnosis, plant_log[-3000:])
        assert worst <= 1e-3, (worst, diagnosis)
    else:
        assert worst <= 1e-5, (worst, diagnosis)
