"""
Soak of dynamics_node: 10 minutes at 1 kHz, interleaved minute by minute with a bare relay.

Why interleaved: a latency that rises over 10 minutes can be the node (a
growing structure, garbage collection, timer drift) or the machine (other
jobs, clocks, the driver itself). Both targets run from the start to the
end as separate processes; the driver (bench_node.py's) drives one of them
per slot of ``--slot`` s, in the order node, relay, relay, node, node, ...
(ABBA: a steady trend weighs both alike). The idle one stays alive, so its
state keeps whatever it grew. A drift that both show is the machine's (or
the driver's); one that only the node shows is ours.

Reported per slot: target, sets sent / received, loss, latency publish ->
command p50 / p99 [ms], the target's CPU per set [us] (from
/proc/PID/stat) and its resident memory; the driver's own full garbage
collections in the slot (count, longest [ms]). Then per target the trend
of p50, p99 and CPU per set (least squares over its slots, per minute of
the run) and the node's memory growth after the first minute (target
< 1 MB), its loss against the relay's (target <= relay + 0.1 %). The
driver keeps one slot's receipts at a time (bounded memory).
"""

import argparse
import gc
import os
from pathlib import Path
import sys
import time

from bench import bench_node
from devkit import harness
import numpy as np
from upspru_dynamics.core.units import NS_PER_S

REPO = Path(__file__).resolve().parents[1]

DOMAIN = 'bench_soak'
TICKS = os.sysconf('SC_CLK_TCK')


def rss_kib(pid):
    """Return the VmRSS of a process [KiB], or None once it is gone."""
    try:
        for line in Path(f'/proc/{pid}/status').read_text().splitlines():
            if line.startswith('VmRSS:'):
                return int(line.split()[1])
    except OSError:
        return None
    return None


def cpu_s(pid):
    """Return the user + system CPU time of a process [s] (its threads included)."""
    fields = Path(f'/proc/{pid}/stat').read_text().rsplit(')', 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / TICKS


class FullCollections:
    """Times the driver's own generation-2 collections (gc.callbacks)."""

    def __init__(self):
        self.pauses = []
        self._start = None
        gc.callbacks.append(self._callback)

    def _callback(self, phase, info):
        if info['generation'] != 2:
            return
        if phase == 'start':
            self._start = time.perf_counter()
        elif self._start is not None:
            self.pauses.append(time.perf_counter() - self._start)
            self._start = None

    def take(self):
        """Return (count, longest [ms]) since the last take."""
        pauses, self.pauses = self.pauses, []
        return len(pauses), 1e3 * max(pauses, default=0.0)


class Target:
    """A node or relay process and the driver of its topics."""

    def __init__(self, kind, args, prefix, rows):
        self.kind = kind
        ns = f'/soak_{kind}_{os.getpid()}'
        env = harness.ros_env(DOMAIN, prefix)
        if kind == 'node':
            params = Path(args.workdir) / f'soak_node_{os.getpid()}.yaml'
            params.write_text(f'/**:\n  ros__parameters:\n    qos:\n      depth: {args.depth}\n')
            argv = [harness.executable(prefix, 'dynamics_node'), '--ros-args',
                    '--params-file', params, '-r', f'__ns:={ns}']
        else:
            argv = [sys.executable, '-m', 'bench.bench_node', 'relay', '--depth', str(args.depth),
                    '--ros-args', '-r', f'__ns:={ns}']
        self.proc = harness.NodeProcess(argv, env=env)
        self.driver = bench_node.Driver(ns, args.depth, rows, domain=DOMAIN)
        self.rows = []

    def slot(self, rate, duration, t0):
        """Drive one slot; append and return its row."""
        pid = self.proc.proc.pid
        self.driver.received.clear()
        cpu0 = cpu_s(pid)
        start = time.time_ns()
        sent = np.array(self.driver.publish(rate, duration, record=True), dtype=np.int64)
        time.sleep(0.3)                                 # the last commands in flight
        self.driver.recording = False
        cpu = cpu_s(pid) - cpu0
        received = dict(self.driver.received)
        got = np.array([s in received for s in sent.tolist()])
        lat = np.array([(received[s] - s) * 1e-6 for s in sent[got].tolist()])
        row = {'target': self.kind, 'minute': (start - t0) / (60 * NS_PER_S),
               'sent': int(sent.size), 'received': int(got.sum()),
               'p50': float(np.percentile(lat, 50)) if lat.size else float('nan'),
               'p99': float(np.percentile(lat, 99)) if lat.size else float('nan'),
               'cpu_us': 1e6 * cpu / max(sent.size, 1), 'rss_kib': rss_kib(pid) or 0}
        self.rows.append(row)
        return row

    def close(self):
        self.driver.close()
        return self.proc.stop()


def trend(rows, key):
    """Least-squares slope of ``key`` per minute of the run over ``rows``."""
    x = np.array([r['minute'] for r in rows])
    y = np.array([r[key] for r in rows])
    ok = np.isfinite(y)
    return float(np.polyfit(x[ok], y[ok], 1)[0]) if ok.sum() >= 2 else float('nan')


def report(targets):
    """Print the trends, memory and loss verdicts; return the node's exit-worthy summary."""
    node, relay = targets['node'].rows, targets['relay'].rows
    print("\ntrend per minute of the run (least squares over the target's slots):")
    print(' target   p50 us/min   p99 us/min   CPU ns/set/min   first p50 -> last p50 ms')
    for name, rows in (('node', node), ('relay', relay)):
        print(f' {name:<7} {1e3 * trend(rows, "p50"):>11.1f} {1e3 * trend(rows, "p99"):>12.1f} '
              f'{1e3 * trend(rows, "cpu_us"):>16.1f}   {rows[0]["p50"]:.3f} -> '
              f'{rows[-1]["p50"]:.3f}')
    after_1 = [r for r in node if r['minute'] >= 1.0] or node
    growth = (node[-1]['rss_kib'] - after_1[0]['rss_kib']) / 1024
    print(f'node RSS: first slot {node[0]["rss_kib"] / 1024:.2f} MiB, end '
          f'{node[-1]["rss_kib"] / 1024:.2f} MiB, growth after 1 min {growth:+.3f} MiB '
          f'(target < 1 MB)')
    loss = {name: 1 - sum(r['received'] for r in rows) / max(sum(r['sent'] for r in rows), 1)
            for name, rows in (('node', node), ('relay', relay))}
    extra = 100 * (loss['node'] - loss['relay'])
    print(f"loss: node {100 * loss['node']:.3f} %, relay {100 * loss['relay']:.3f} %: "
          f"{extra:+.3f} % ({'<=' if extra <= 0.1 else '>'} +0.1 %)")


def main():
    parser = argparse.ArgumentParser(description=__doc__.strip().split('\n\n')[0])
    parser.add_argument('--duration', type=float, default=600.0,
                        help='time driven per target [s] (the run takes twice that)')
    parser.add_argument('--slot', type=float, default=60.0, help='one slot [s]')
    parser.add_argument('--rate', type=float, default=1000.0)
    parser.add_argument('--depth', type=int, default=100, help='qos.depth of both sides')
    parser.add_argument('--workdir', default='/tmp')
    args = parser.parse_args()
    if not (args.slot > 0 and args.duration >= 2 * args.slot and args.rate > 0):
        parser.error('need --slot > 0, --duration >= 2 x --slot, --rate > 0')
    from upspru_dynamics.nodes.demo_setpoints import back_and_forth
    rows = back_and_forth(args.rate).tolist()
    prefix = harness.install_prefix()
    slots = int(round(args.duration / args.slot))
    print(f'soak: {args.rate:g} Hz, depth {args.depth}, {slots} slots of {args.slot:g} s per '
          f'target, interleaved ABBA, {os.cpu_count()} CPUs', flush=True)
    targets = {}
    codes = {}
    try:
        for kind in ('node', 'relay'):
            targets[kind] = Target(kind, args, prefix, rows)
        for target in targets.values():
            if not target.driver.matched():
                raise RuntimeError(f'{target.kind} not matched:\n{target.proc.output()}')
            target.driver.publish(args.rate, 2.0, record=False)       # warm-up
        collections = FullCollections()
        collections.take()
        t0 = time.time_ns()
        order = [('node', 'relay'), ('relay', 'node')]
        print('  slot target  minute    sent  received   loss %   p50 ms   p99 ms  CPU us/set'
              '  RSS MiB  driver gen2 (n, max ms)', flush=True)
        k = 0
        for pair in range(slots):
            for kind in order[pair % 2]:
                row = targets[kind].slot(args.rate, args.slot, t0)
                n, longest = collections.take()
                k += 1
                loss = 100 * (1 - row['received'] / max(row['sent'], 1))
                print(f"{k:>6} {kind:<7} {row['minute']:>6.1f} {row['sent']:>7} "
                      f"{row['received']:>9} {loss:>8.3f}"
                      f" {row['p50']:>8.3f} {row['p99']:>8.3f} {row['cpu_us']:>11.1f}"
                      f" {row['rss_kib'] / 1024:>8.2f}  {n}, {longest:.1f}", flush=True)
        report(targets)
    finally:
        for kind, target in targets.items():
            codes[kind] = target.close()
    print(f"exit codes: node {codes.get('node')}, relay {codes.get('relay')}")
    return 0 if codes.get('node') == 0 else 1


if __name__ == '__main__':
    sys.exit(main())
