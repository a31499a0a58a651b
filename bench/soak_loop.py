"""
Soak of the closed loop demo_setpoints -> dynamics_node -> plant_node: 30 min, minute by minute.

The three nodes as ``make run`` wires them (``devkit.loop_harness.ClosedLoop``),
for ``--minutes`` (default 30; ``--seconds`` for less). A recorder of its
own takes every command and joint state (raw: their stamps and positions,
nothing kept beyond the minute) and the two nodes' statuses. Each minute
one line: how far the loop's stamps run behind the clock (p50, max [ms]:
the plant's time against its status's stamp, each status; a loop that
does not keep real time grows it; and the commands' stamps against their
arrival here, which this recorder's own delay adds to), the plant's steps
against the commands it received and those recorded here, commands lost
and gaps (the plant's counters, and jumps of the recorded stamps over 1.5
ms), the largest tracking error (the plant's joint state against the
command of the same stamp), the WARN lines the nodes logged, and each
process's CPU share and RSS. At the end: the
worst lag, the totals, and the RSS growth of each process after the first
minute. Not a test: numbers to read (doc/performance.md, "The closed loop
over hours"). ``--max-latency`` runs dynamics_node with that bound.
"""

import argparse
import os
import signal
import sys
import threading
import time

from bench.soak_node import cpu_s, rss_kib
from devkit import harness
from devkit.loop_harness import ClosedLoop
from msg_adapters import JointStateCommands, stamp_ns
import numpy as np
from upspru_dynamics.logic.loop_wiring import LOOP_DEPTH
from upspru_dynamics.logic.shared_parameters import JOINT_NAMES
from upspru_dynamics.nodes.run_demo import plant_lag_ms

DOMAIN = 'bench_soak_loop'
GAP_NS = 1_500_000                  # plant_node's default max_hold
NODES = ('plant_node', 'dynamics_node', 'demo_setpoints')


class MinuteRecorder:
    """The loop's commands and joint states by stamp, a minute at a time; the statuses."""

    def __init__(self, domain_id, namespace):
        import rclpy
        from diagnostic_msgs.msg import DiagnosticArray
        from sensor_msgs.msg import JointState
        from upspru_dynamics.nodes.lean_spin import lean_group, LeanSpinner
        from upspru_dynamics.testing import key_values, reliable
        self.key_values = key_values
        self.context = rclpy.Context()
        rclpy.init(context=self.context, args=[], domain_id=harness.domain(domain_id))
        self.node = rclpy.create_node('soak_recorder', namespace=namespace,
                                      context=self.context)
        self.lock = threading.Lock()
        self.read = JointStateCommands(JOINT_NAMES).read
        self.plant, self.controller = {}, {}
        self.restart()
        qos = reliable(LOOP_DEPTH)
        subs = [self.node.create_subscription(JointState, 'actuator/command', self._on_command,
                                              qos, callback_group=lean_group(), raw=True),
                self.node.create_subscription(JointState, 'joint_states', self._on_state, qos,
                                              callback_group=lean_group(), raw=True),
                self.node.create_subscription(DiagnosticArray, '/diagnostics', self._on_status,
                                              reliable(100), callback_group=lean_group())]
        self.state_sub = subs[1]
        self.spinner = LeanSpinner(self.node, subs, housekeeping_period=0.05)
        self.thread = threading.Thread(target=self.spinner.spin_while, args=(self.context.ok,),
                                       daemon=True)
        self.thread.start()

    def restart(self):
        """Start a new minute: what it recorded so far, as a dict (the pending commands kept)."""
        with self.lock:
            minute = getattr(self, 'minute', None)
            self.minute = {'behind_ms': [], 'plant_lag_ms': [], 'stamps': [], 'tracking': 0.0,
                           'states': 0}
            if not hasattr(self, 'pending'):
                self.pending = {}
        return minute

    def _on_command(self, raw):
        now = time.time_ns()
        command = self.read(raw)
        with self.lock:
            self.minute['behind_ms'].append((now - command.stamp_ns) * 1e-6)
            self.minute['stamps'].append(command.stamp_ns)
            if len(self.pending) < 20000:           # bounded if the plant answers nothing
                self.pending[command.stamp_ns] = command.q

    def _on_state(self, raw):
        state = self.read(raw)
        with self.lock:
            q_cmd = self.pending.pop(state.stamp_ns, None)
            self.minute['states'] += 1
            if q_cmd is not None:
                error = max(abs(a - b) for a, b in zip(state.q, q_cmd))
                self.minute['tracking'] = max(self.minute['tracking'], error)

    def _on_status(self, msg):
        published = stamp_ns(msg.header.stamp)
        with self.lock:
            for s in msg.status:
                if s.name.endswith(': plant'):
                    self.plant = self.key_values(s)
                    lag = plant_lag_ms(published, self.plant.get('time', 'none'))
                    if lag is not None:
                        self.minute['plant_lag_ms'].append(lag)
                elif s.name.startswith('dynamics_node'):
                    self.controller = self.key_values(s)

    def statuses(self):
        """Return the latest (plant, controller) key values."""
        with self.lock:
            return dict(self.plant), dict(self.controller)

    def close(self):
        """Shut the recorder down."""
        import rclpy
        rclpy.try_shutdown(context=self.context)
        self.thread.join(2.0)
        self.spinner.shutdown(0.5)
        self.node.destroy_node()


def counter(values, key):
    """Return an integer counter of a status (0 if absent or not a number)."""
    text = values.get(key, '0')
    return int(text) if text.isdigit() else 0


def warn_lines(loop):
    """Return the number of WARN lines each node logged so far."""
    return {name: proc.output().count('[WARN]') for name, proc in loop.procs}


def minute_line(k, minute, plant, previous, cpu, rss, warns):
    """Return the report line of one minute (and its numbers)."""
    behind = np.array(minute['behind_ms'])
    lag = np.array(minute['plant_lag_ms'])
    stamps = np.array(minute['stamps'], dtype=np.int64)
    jumps = int(np.sum(np.diff(stamps) > GAP_NS)) if stamps.size > 1 else 0
    delta = {key: counter(plant, key) - counter(previous, key)
             for key in ('steps', 'commands_received', 'commands_lost', 'gaps',
                         'clock_restarts', 'commands_ignored')}
    numbers = {'behind_p50': float(np.median(behind)) if behind.size else float('nan'),
               'behind_max': float(behind.max()) if behind.size else float('nan'),
               'lag_p50': float(np.median(lag)) if lag.size else float('nan'),
               'lag_max': float(lag.max()) if lag.size else float('nan'),
               'commands': int(stamps.size), 'jumps': jumps, 'tracking': minute['tracking'],
               **delta}
    line = (f"minute {k:3d}: plant behind the clock p50 {numbers['lag_p50']:6.2f} ms max "
            f"{numbers['lag_max']:7.2f} ms (commands seen here p50 {numbers['behind_p50']:.2f}"
            f" max {numbers['behind_max']:.2f} ms) | plant steps +{delta['steps']} of commands "
            f"received +{delta['commands_received']} (recorded {stamps.size}, joint states "
            f"{minute['states']}) | lost {delta['commands_lost']}, gaps {delta['gaps']}, "
            f"restarts {delta['clock_restarts']}, ignored {delta['commands_ignored']}, stamp "
            f"jumps {jumps} | tracking max {minute['tracking']:.2e} m | "
            + ', '.join(f'{name} CPU {cpu[name]:4.1f} % RSS {rss[name] / 1024:6.1f} MiB'
                        for name in NODES)
            + ' | WARN lines ' + ', '.join(f'{name} {warns[name]}' for name in NODES))
    return line, numbers


def soak(args):
    """Run the loop for the duration; print a line a minute and a summary."""
    seconds = args.seconds if args.seconds else 60.0 * args.minutes
    period = min(60.0, seconds)
    prefix = harness.install_prefix()
    controller = [f'max_latency:={args.max_latency}'] if args.max_latency else []
    print(f'closed loop soak: {seconds / 60:.1f} min at 1 kHz, a line every {period:g} s; '
          f'{os.cpu_count()} cores, load average {os.getloadavg()[0]:.2f}'
          + (f'; dynamics_node max_latency {args.max_latency:g} s' if controller else ''),
          flush=True)
    with ClosedLoop(prefix, args.domain, '/soak_loop', controller_params=controller,
                    recorder=MinuteRecorder) as loop:
        rec = loop.recorder
        pids = {name: proc.proc.pid for name, proc in loop.procs}
        if not harness.wait_for(lambda: rec.statuses()[0].get('steps', '0') != '0', 60.0):
            raise RuntimeError('the plant took no step in 60 s:\n' + loop.output())
        rec.restart()
        previous, _ = rec.statuses()
        cpu0 = {name: cpu_s(pid) for name, pid in pids.items()}
        start = time.monotonic()
        rows, first_rss = [], None
        for k in range(1, int(np.ceil(seconds / period)) + 1):
            time.sleep(max(0.0, start + k * period - time.monotonic()))
            minute = rec.restart()
            plant, _ = rec.statuses()
            cpu1 = {name: cpu_s(pid) for name, pid in pids.items()}
            cpu = {name: 100.0 * (cpu1[name] - cpu0[name]) / period for name in pids}
            rss = {name: rss_kib(pid) or 0 for name, pid in pids.items()}
            first_rss = first_rss or rss
            line, numbers = minute_line(k, minute, plant, previous, cpu, rss, warn_lines(loop))
            print(line, flush=True)
            rows.append(numbers)
            previous, cpu0 = plant, cpu1
        plant, controller_status = rec.statuses()
        last_rss = {name: rss_kib(pid) or 0 for name, pid in pids.items()}
    worst = max((r['lag_max'] for r in rows), default=float('nan'))
    keys = ('steps', 'commands_received', 'commands_lost', 'gaps', 'jumps')
    total = {key: sum(r[key] for r in rows) for key in keys}
    worst_p50 = max(r['lag_p50'] for r in rows)
    tracking = max(r['tracking'] for r in rows)
    print(f'over {len(rows)} line(s): the plant behind the clock at most {worst:.2f} ms (the '
          f"worst minute's p50 {worst_p50:.2f} ms); plant steps {total['steps']} of commands "
          f"received {total['commands_received']}; lost {total['commands_lost']}, gaps "
          f"{total['gaps']}, stamp jumps {total['jumps']}; tracking max {tracking:.2e} m; "
          f"dynamics_node late {controller_status.get('setpoints_late', '-')}, lost "
          f"{controller_status.get('setpoints_lost', '-')}", flush=True)
    print('RSS growth after the first line: ' + ', '.join(
        f'{name} {(last_rss[name] - first_rss[name]) / 1024:+.2f} MiB' for name in NODES)
        + f'; exit codes {loop.codes}', flush=True)


def main():
    """Parse the options and soak."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[1])
    parser.add_argument('--minutes', type=float, default=30.0, help='duration (default 30)')
    parser.add_argument('--seconds', type=float, default=0.0,
                        help='duration in seconds (overrides --minutes; make: DURATION=)')
    parser.add_argument('--max-latency', type=float, default=0.0,
                        help="dynamics_node's max_latency [s] (default 0: off)")
    parser.add_argument('--domain', default=DOMAIN, help='ROS domain (a registered name)')
    args = parser.parse_args()
    # a TERM (or an INT where a background start ignores it) stops the nodes too: the loop's
    # context exits on the SystemExit, which a default TERM would skip
    signal.signal(signal.SIGTERM, lambda *_: sys.exit(128 + signal.SIGTERM))
    soak(args)


if __name__ == '__main__':
    main()
