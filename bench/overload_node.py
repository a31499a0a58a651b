"""
Overload of dynamics_node: 2x, 5x and 10x the nominal 1 kHz, then 1 kHz again (not in CI).

The driver is bench_node.py's (pose + twist + accel with one stamp = the
publish time, reliable KEEP_LAST ``--depth``, the node on its defaults
otherwise). Phases: 1 kHz (warm-up, not reported), then ``--factors`` x
1 kHz for ``--duration`` s each, then 1 kHz for ``--duration`` s, then a
burst of ``--burst`` complete sets as fast as the driver publishes, then
1 kHz again. Per
phase: the rate the driver reached, sets sent, commands received, the
node's own counters over the phase (``setpoints_received``,
``setpoints_lost``, ``setpoints_dropped``), the sets neither received nor
reported lost (``unaccounted``: dropped partial sets, or still in flight),
latency publish -> command p50 / p99 [ms] and the node's CPU per set sent
[us]. What it must show: the node stays alive, reports what it loses, and
each 1 kHz phase after an overload loses nothing.
"""

import argparse
import os
from pathlib import Path
import sys
import time

from bench import bench_node
from devkit import harness
import numpy as np

REPO = Path(__file__).resolve().parents[1]

DOMAIN = 'bench_overload'
BURST_RATE = 1e9             # [1/s]: the driver's pacing never sleeps
COUNTERS = ('setpoints_received', 'setpoints_lost', 'setpoints_dropped')


class Status:
    """The latest watchdog counters of the node, from /diagnostics."""

    def __init__(self, node):
        from diagnostic_msgs.msg import DiagnosticArray
        self.values = {}
        node.create_subscription(DiagnosticArray, '/diagnostics', self._on_status, 100)

    def _on_status(self, msg):
        for status in msg.status:
            self.values = harness.key_values(status)

    def counters(self, settle=1.5):
        """Return the counters once they have settled (no change over ``settle`` s)."""
        last = None
        while True:
            time.sleep(settle)
            now = {k: int(self.values.get(k, 0)) for k in COUNTERS}
            if now == last:
                return now
            last = now


def phase(driver, status, pid, rate, duration):
    """Drive one phase; return its row of results."""
    before = status.counters()
    cpu0 = bench_node.cpu_seconds(pid)
    driver.received.clear()
    start = time.monotonic()
    sent = driver.publish(rate, duration, record=True)
    elapsed = time.monotonic() - start
    after = status.counters()
    cpu1 = bench_node.cpu_seconds(pid)
    driver.recording = False
    sent_set = set(sent)
    lat = np.array([(r - s) * 1e-6 for s, r in driver.received if s in sent_set])
    change = {k: after[k] - before[k] for k in COUNTERS}
    return {'rate': rate, 'reached': len(sent) / elapsed, 'sent': len(sent),
            'commands': lat.size, **change,
            'unaccounted': len(sent) - change['setpoints_received'] - change['setpoints_lost'],
            'p50': np.percentile(lat, 50) if lat.size else float('nan'),
            'p99': np.percentile(lat, 99) if lat.size else float('nan'),
            'cpu_us': (cpu1 - cpu0) / max(len(sent), 1) * 1e6}


def main():
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--rate', type=float, default=1000.0, help='nominal setpoints/s')
    parser.add_argument('--factors', type=float, nargs='+', default=[2.0, 5.0, 10.0])
    parser.add_argument('--duration', type=float, default=10.0, help='seconds per phase')
    parser.add_argument('--depth', type=int, default=10)
    parser.add_argument('--burst', type=int, default=20000,
                        help='complete sets sent back to back (0: no burst phase)')
    args = parser.parse_args()
    from upspru_dynamics.nodes.demo_setpoints import back_and_forth
    rows = back_and_forth(args.rate).tolist()
    prefix = harness.install_prefix()
    ns = '/bench_overload'
    argv = [harness.executable(prefix, 'dynamics_node'), '--ros-args', '-p',
            f'qos.depth:={args.depth}', '-r', f'__ns:={ns}']
    proc = harness.NodeProcess(argv, env=harness.ros_env(DOMAIN, prefix))
    driver = bench_node.Driver(ns, args.depth, rows, domain=DOMAIN)
    status = Status(driver.node)
    results = []
    try:
        if not driver.matched():
            raise RuntimeError(f'node not matched:\n{proc.output()}')
        driver.publish(args.rate, 3.0, record=False)
        phases = [(args.rate * f, args.duration) for f in args.factors] + \
            [(args.rate, args.duration)]
        if args.burst > 0:        # as fast as the driver goes: it never waits at 1e9/s
            phases += [(BURST_RATE, args.burst / BURST_RATE), (args.rate, args.duration)]
        for rate, duration in phases:
            results.append(phase(driver, status, proc.proc.pid, rate, duration))
            res = results[-1]
            asked = 'burst' if rate == BURST_RATE else f"{res['rate']:5.0f}/s"
            print(f"{asked:>7} asked, {res['reached']:7.0f}/s reached: sent "
                  f"{res['sent']:6d}, commands {res['commands']:6d}; node received "
                  f"{res['setpoints_received']:6d}, lost {res['setpoints_lost']:6d}, dropped "
                  f"{res['setpoints_dropped']:5d}, unaccounted {res['unaccounted']:5d}; "
                  f"p50 {res['p50']:7.3f} ms p99 {res['p99']:8.3f} ms; cpu "
                  f"{res['cpu_us']:6.1f} us/set", flush=True)
        alive = proc.alive()
    finally:
        driver.close()
        code = proc.stop()
    after = [r for before, r in zip(results, results[1:])
             if r['rate'] == args.rate and before['rate'] != args.rate]
    ok = alive and code == 0 and \
        all(r['setpoints_lost'] == 0 and r['commands'] == r['sent'] for r in after)
    print(f'node alive through the overload: {alive}, exit {code}; the 1 kHz phases after '
          f'an overload: ' + ', '.join(f"{r['sent'] - r['commands']} set(s) without a "
                                       f"command, {r['setpoints_lost']} reported lost"
                                       for r in after) + f" -> {'PASS' if ok else 'FAIL'}")
    return 0 if ok else 1


if __name__ == '__main__':
    os.environ.setdefault('UPSPRU_EXECUTOR', 'lean')
    sys.exit(main())
