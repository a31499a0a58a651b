"""
The closed loop with ``max_latency`` set: back to serving within a second after any stall.

dynamics_node runs with ``max_latency`` 0.01 s, as the README advises on a
robot. Twenty times, something makes setpoints late or stops them:
demo_setpoints stopped (SIGSTOP, then SIGCONT) for 50 to 500 ms,
dynamics_node stopped for 20 to 100 ms (the setpoints queued meanwhile
are late when it resumes), or dynamics_node deactivated and activated.
Each time, commands must come back within ``RESUME`` s of the end of the
injection and keep coming (``SERVING``); the plant (``stale_timeout`` 0.05 s) must
say WARN ``no commands`` while it starves (when the commands stopped for
twice that timeout or more, as seen here); and at the end nothing is lost
silently: every setpoint seen here that got no command is counted by
dynamics_node (late, inactive, lost, dropped, rejected), and every jump in
the command stamps by the plant (gaps, clock restarts). Two wirings: the
three nodes started by hand with their defaults (three setpoint topics,
``flow_timeout`` 2 s, depth-10 queues) and the closed loop of ``make run``
(``loop_wiring``).
"""

import os
import signal
import threading
import time

from devkit import harness
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PoseStamped
from lifecycle_msgs.msg import Transition
from lifecycle_msgs.srv import ChangeState
from msg_adapters import JointStateStamps, read_pose_stamped
from msg_adapters.cdr import read_single_point
import numpy as np
import pytest
import rclpy
from sensor_msgs.msg import JointState
from trajectory_msgs.msg import MultiDOFJointTrajectory
from upspru_dynamics.core.units import NS_PER_S
from upspru_dynamics.logic.loop_wiring import (loop_demo_arguments, LOOP_DEPTH,
                                               LOOP_MAX_SETPOINT_AGE)
from upspru_dynamics.nodes.lean_spin import lean_group, LeanSpinner
from upspru_dynamics.testing import key_values, reliable

DOMAIN = 'loop_stalls'
MAX_LATENCY = 0.01          # [s] dynamics_node's
PLANT_STALE = 0.05          # [s] plant_node's stale_timeout
RESUME = 1.0                # [s] most from the end of an injection to the next command
RATE = 1000.0               # [Hz] the demo's default
#: Fewest commands in the second after the first one back: serving again, not one stray.
#: (At 1 kHz a quiet machine serves them all; with max_latency 0.01 s a loaded one refuses
#: every setpoint that reaches dynamics_node more than 10 ms after its stamp: seen, 40 a
#: second served of 1000 at a load average of 3 on 2 cores.)
SERVING = 20
#: (kind, seconds): the demo stopped, the controller stopped, the controller inactive.
INJECTIONS = [('demo', s) for s in (0.05, 0.5, 0.1, 0.3, 0.2, 0.45, 0.07, 0.25, 0.15, 0.4)] \
    + [('controller', s) for s in (0.02, 0.1, 0.05, 0.03, 0.08, 0.06, 0.04, 0.09)] \
    + [('lifecycle', 0.3), ('lifecycle', 2.5)]
ORDER = [0, 10, 1, 11, 18, 2, 12, 3, 13, 4, 14, 5, 15, 19, 6, 16, 7, 17, 8, 9]
UNSERVED = ('setpoints_late', 'setpoints_inactive', 'setpoints_lost', 'setpoints_dropped',
            'setpoints_rejected', 'partial_sets')


def wiring(name, prefix):
    """(demo arguments, controller arguments, setpoint topic) of a wiring."""
    latency = ['-p', f'max_latency:={MAX_LATENCY}']
    if name == 'hand':
        return [], latency, 'setpoint/pose'
    config = prefix / 'share' / 'upspru_dynamics' / 'config' / 'dynamics_node.yaml'
    depth = ['-p', f'qos.depth:={LOOP_DEPTH}']
    return ([*depth, *loop_demo_arguments()],
            ['--params-file', config, *depth, '-p', f'max_setpoint_age:={LOOP_MAX_SETPOINT_AGE}',
             *latency], 'setpoint/point')


class Watcher:
    """Setpoint and command stamps, statuses, with their arrival (time.time_ns()); lifecycle."""

    def __init__(self, namespace, setpoint_topic):
        self.context = rclpy.Context()
        rclpy.init(context=self.context, args=[], domain_id=harness.domain(DOMAIN))
        self.node = rclpy.create_node('stall_watcher', namespace=namespace,
                                      context=self.context)
        self.lock = threading.Lock()
        self.setpoints, self.commands, self.plant, self.controller = [], [], [], []
        qos = reliable(LOOP_DEPTH)
        point = setpoint_topic == 'setpoint/point'
        read = (lambda raw: read_single_point(raw)[0]) if point else (
            lambda raw: read_pose_stamped(raw)[1])
        stamps = JointStateStamps()
        subs = [self.node.create_subscription(
                    MultiDOFJointTrajectory if point else PoseStamped, setpoint_topic,
                    lambda raw: self._record(self.setpoints, read(raw)), qos,
                    callback_group=lean_group(), raw=True),
                self.node.create_subscription(
                    JointState, 'actuator/command',
                    lambda raw: self._record(self.commands, stamps.read(raw)), qos,
                    callback_group=lean_group(), raw=True),
                self.node.create_subscription(DiagnosticArray, '/diagnostics', self._on_status,
                                              reliable(1000), callback_group=lean_group())]
        self.change_state = self.node.create_client(ChangeState, 'dynamics_node/change_state')
        self.spinner = LeanSpinner(self.node, subs, housekeeping_period=0.01)
        self.thread = threading.Thread(target=self.spinner.spin_while, args=(self.context.ok,),
                                       daemon=True)
        self.thread.start()

    def _record(self, into, stamp):
        if isinstance(stamp, tuple):
            stamp = stamp[0] * NS_PER_S + stamp[1]
        with self.lock:
            into.append((time.time_ns(), stamp))

    def _on_status(self, msg):
        now = time.time_ns()
        with self.lock:
            for s in msg.status:
                into = self.plant if s.name.endswith(': plant') else self.controller
                into.append((now, s.level[0], s.message, key_values(s)))

    def transition(self, label):
        """Call dynamics_node's change_state with ``label``; its success."""
        assert self.change_state.wait_for_service(5.0)
        future = self.change_state.call_async(
            ChangeState.Request(transition=Transition(label=label)))
        assert harness.wait_for(future.done, 5.0), label
        return future.result().success

    def plant_silences(self, until):
        """Return the plant's ``silences`` in its last status heard by ``until`` [ns] (0: none)."""
        with self.lock:
            heard = [kv for a, _, _, kv in self.plant if a <= until]
        return int(heard[-1].get('silences', 0)) if heard else 0

    def commands_since(self, when):
        """Return the arrival times [ns] of the commands that arrived after ``when``."""
        with self.lock:
            return [a for a, _ in self.commands if a > when]

    def close(self):
        rclpy.try_shutdown(context=self.context)
        self.thread.join(2.0)
        self.spinner.shutdown(0.5)
        self.node.destroy_node()


def stop_for(proc, seconds):
    """SIGSTOP the process for ``seconds``, then SIGCONT."""
    os.kill(proc.proc.pid, signal.SIGSTOP)
    time.sleep(seconds)
    os.kill(proc.proc.pid, signal.SIGCONT)


def inject(kind, seconds, procs, watcher):
    """Stall the loop as ``kind`` says for ``seconds``."""
    if kind == 'lifecycle':
        assert watcher.transition('deactivate')
        time.sleep(seconds)
        assert watcher.transition('activate')
    else:
        stop_for(procs['demo_setpoints' if kind == 'demo' else 'dynamics_node'], seconds)


def jumps(stamps, threshold_ns):
    """Count the steps between consecutive stamps (sorted) longer than ``threshold_ns``."""
    return int(np.sum(np.diff(np.array(sorted(stamps), dtype=np.int64)) > threshold_ns))


#: [s] after an injection, how long the plant's WARN may take to reach /diagnostics (a
#: status period, more on a loaded machine), unless the next injection starts first
WARN_WINDOW = 2.5


def run_injections(procs, watcher, output):
    """Every injection in ORDER; rows (kind, seconds, resume [s], rate after, plant warned)."""
    rows, spans = [], []
    mark, before = time.time_ns(), None
    for k in ORDER:
        kind, seconds = INJECTIONS[k]
        # serving (on a loaded machine a loop under max_latency serves only part of the time)
        assert harness.wait_for(lambda: len(watcher.commands_since(time.time_ns() - 5e8)) >= 10,
                                30.0), f'the loop does not serve before {kind} {seconds}\n' \
                                       + output()
        start = time.time_ns()
        inject(kind, seconds, procs, watcher)
        end = time.time_ns()
        harness.wait_for(lambda: watcher.commands_since(end), RESUME + 2.0)
        after = watcher.commands_since(end)
        resume = (after[0] - end) / NS_PER_S if after else float('inf')
        time.sleep(1.2)
        flowing = [a for a in watcher.commands_since(end)
                   if after and after[0] + 0.2 * NS_PER_S < a <= after[0] + 1.2 * NS_PER_S]
        # the plant must WARN when it starved longer than its stale_timeout: a short stall
        # (20 ms of the controller) may leave no silence that long; twice the timeout, as
        # seen here, is surely one at the plant
        with watcher.lock:
            arrivals = [a for a, _ in watcher.commands
                        if start - NS_PER_S // 5 < a <= (after[0] if after else end)]
        silence = max((b - a for a, b in zip(arrivals, arrivals[1:])), default=0) / NS_PER_S
        rows.append([kind, seconds, resume, len(flowing), silence > 2 * PLANT_STALE])
        spans.append((start, end))
        # this injection's accounting (the statuses lag by up to a period: roughly)
        with watcher.lock:
            now = time.time_ns()
            seen = {st for a, st in watcher.setpoints if mark < a <= now}
            served = {st for _, st in watcher.commands}
            counters = watcher.controller[-1][3] if watcher.controller else {}
        total = sum(int(counters.get(key, 0)) for key in UNSERVED)
        account = (f'; {len(seen - served)} of {len(seen)} setpoints without a command, '
                   f'{total - before} counted' if before is not None else '')
        mark, before = now, total
        print(f'{kind:>10} {seconds:5.2f} s: commands back after {resume:.3f} s, then '
              f'{len(flowing)} in 1 s; longest silence {silence:.3f} s{account}', flush=True)
    # the plant's WARN and its count of the silence, up to WARN_WINDOW s after each
    # injection (its message may be an earlier WARN's of the same status period: a status
    # shows the first of the worst level since the last)
    time.sleep(WARN_WINDOW)
    needed = sum(1 for row in rows if row[4])
    for k, (start, end) in enumerate(spans):
        until = min(end + int(WARN_WINDOW * NS_PER_S),
                    spans[k + 1][0] if k + 1 < len(spans) else time.time_ns())
        with watcher.lock:
            warned = sorted({m for a, level, m, _ in watcher.plant
                             if start < a <= until and level == 1})
        counted = watcher.plant_silences(until) - watcher.plant_silences(start)
        row = rows[k]
        print(f'{row[0]:>10} {row[1]:5.2f} s: plant {counted} silence(s), WARNs {warned}'
              + ('' if row[4] else ' (not starved long enough to need one)'))
        row[4] = bool(warned) or not row[4]
    # each silence counted: over the whole run (a status may count an injection's silence
    # after the next one began: CI saw 4 in one window and 0 in the next)
    counted = watcher.plant_silences(time.time_ns()) - watcher.plant_silences(spans[0][0])
    assert counted >= needed, (f'the plant counted {counted} silences of the {needed} '
                               'injections that starved it', output())
    return [tuple(row) for row in rows]


@pytest.fixture(scope='module')
def prefix():
    return harness.install_prefix()


@pytest.mark.parametrize('name', ['hand', 'loop'])
def test_max_latency_loop_comes_back_after_every_stall(prefix, name):
    ns = f'/test_loop_stalls_{name}'
    demo_args, controller_args, setpoint_topic = wiring(name, prefix)
    env = harness.ros_env(DOMAIN, prefix)
    procs, watcher = {}, None

    def start(exe, *args):
        procs[exe] = harness.NodeProcess([harness.executable(prefix, exe), '--ros-args', '-r',
                                          f'__ns:={ns}', *args], env=env)

    def output():
        return '\n'.join(f'--- {n}\n{p.output()[-4000:]}' for n, p in procs.items())

    try:
        start('plant_node', '-p', f'stale_timeout:={PLANT_STALE}')
        start('dynamics_node', *controller_args)
        watcher = Watcher(ns, setpoint_topic)
        assert harness.wait_for(lambda: watcher.node.count_publishers('actuator/command') >= 1
                                and watcher.node.count_publishers('joint_states') >= 1, 20.0), \
            output()
        start('demo_setpoints', *demo_args)
        # serving (a loaded machine serves part of the setpoints under max_latency)
        assert harness.wait_for(lambda: len(watcher.commands) > 500, 120.0), output()
        rows = run_injections(procs, watcher, output)
        assert procs['demo_setpoints'].stop() == 0
        time.sleep(1.0)                             # the last statuses
        with watcher.lock:
            # from the first setpoint both saw: DDS may match the demo with this subscription
            # earlier or later than with dynamics_node's (the demo starts once one of them is
            # matched: what it sends before the node's is matched never reaches the node, and
            # no sequence gap can show it)
            first = max(min(s for _, s in watcher.setpoints), min(s for _, s in watcher.commands))
            setpoints = {s for _, s in watcher.setpoints if s >= first}
            commands = {s for _, s in watcher.commands if s >= first}
            commands_seen = len(watcher.commands)
            controller, plant = watcher.controller[-1][3], watcher.plant[-1][3]
    finally:
        for exe, proc in reversed(list(procs.items())):
            proc.stop()
        if watcher is not None:
            watcher.close()
    out = output()
    assert 'Traceback' not in out, out
    late = [(k, s, r) for k, s, r, _, _ in rows if not r <= RESUME]
    assert not late, (late, out)
    assert all(n >= SERVING for _, _, _, n, _ in rows), (rows, out)
    assert all(warned for *_, warned in rows), (rows, out)
    # nothing lost silently: each setpoint without a command is counted by dynamics_node ...
    unserved = len(setpoints - commands)
    counted = sum(int(controller[k]) for k in UNSERVED)
    keys = ('setpoints_received', 'commands_published', 'messages_lost', 'dds_messages_lost',
            'loss_attribution')
    print(f'{len(setpoints)} setpoints seen, {len(commands)} commands, {unserved} without a '
          f'command; dynamics_node counted {counted} not served: '
          + ', '.join(f'{k} {controller[k]}' for k in UNSERVED) + '; '
          + ', '.join(f'{k} {controller.get(k)}' for k in keys)
          + f'; commands seen in all {commands_seen}, the plant received '
          f"{plant['commands_received']}")
    assert not commands - setpoints
    assert counted >= unserved, (controller, unserved)
    # ... and each jump of the command stamps by the plant: a gap, a clock restart, or a
    # divergence (a gap integrated under the held torque that ran the plant away: counted
    # in diverged, not gaps, and the command after it starts the clock afresh)
    jumped = jumps(commands, 1_500_000)
    diverged = int(plant['diverged'])
    plant_counted = int(plant['gaps']) + int(plant['clock_restarts']) + 2 * diverged
    print(f'command stamps jumped {jumped} times; plant gaps {plant["gaps"]}, clock_restarts '
          f'{plant["clock_restarts"]}, diverged {diverged}, commands_received '
          f'{plant["commands_received"]}, steps {plant["steps"]}, commands_lost '
          f'{plant["commands_lost"]}')
    assert plant_counted >= jumped, plant
    assert int(plant['commands_received']) == int(plant['steps']) + int(
        plant['commands_ignored']) + diverged, plant
