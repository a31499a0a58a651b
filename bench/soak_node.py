"""
Soak of dynamics_node: 10 minutes at 1 kHz against a bare relay baseline (make soak).

The driver and the relay are bench_node.py's (the same harness): the relay
runs first for ``--relay-duration`` s as the loss baseline, then the node for
``--duration`` s, both at ``--rate`` with reliable QoS of depth ``--depth``.
Reported: the node's resident memory (VmRSS, sampled each second) at 1 min
and at the end, its growth after warm-up (target < 1 MB); commands lost by
the node and by the relay (target: node <= relay + 0.1 %); p50 / p99
latency publish -> command per minute (target: no upward drift of p50).
"""

import argparse
import os
from pathlib import Path
import sys
import threading
import time

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))
sys.path.insert(0, str(REPO / 'test'))           # harness: the checkout's test support
sys.path.insert(0, str(REPO / 'bench'))

import bench_node  # noqa: E402, I100
import harness  # noqa: E402
import numpy as np  # noqa: E402

DOMAIN = 32
NS_PER_S = 1_000_000_000


def rss_kib(pid):
    """Return the VmRSS of a process [KiB], or None once it is gone."""
    try:
        for line in Path(f'/proc/{pid}/status').read_text().splitlines():
            if line.startswith('VmRSS:'):
                return int(line.split()[1])
    except OSError:
        return None
    return None


class RssSampler(threading.Thread):
    """Samples a process's VmRSS every ``period`` s: ``samples`` [(t since start, KiB)]."""

    def __init__(self, pid, period=1.0):
        super().__init__(daemon=True)
        self.pid, self.period = pid, period
        self.samples = []
        self.start_time = None
        self._halt = threading.Event()

    def run(self):
        self.start_time = time.monotonic()
        while not self._halt.is_set():
            value = rss_kib(self.pid)
            if value is not None:
                self.samples.append((time.monotonic() - self.start_time, value))
            self._halt.wait(self.period)

    def stop(self):
        self._halt.set()
        self.join(2.0)

    def at(self, t):
        """Return the sample nearest ``t`` s."""
        return min(self.samples, key=lambda s: abs(s[0] - t))[1]


def drive(target, args, prefix, rows, duration):
    """Start ``target`` ('node' or 'relay'), drive it; sent stamps, receipts, RSS samples."""
    ns = f'/soak_{target}_{os.getpid()}'
    env = harness.ros_env(DOMAIN, prefix)
    if target == 'node':
        params = Path(args.workdir) / f'soak_node_{os.getpid()}.yaml'
        params.write_text(f'/**:\n  ros__parameters:\n    qos:\n      depth: {args.depth}\n')
        argv = [harness.executable(prefix, 'dynamics_node'), '--ros-args', '--params-file',
                params, '-r', f'__ns:={ns}']
    else:
        argv = [sys.executable, bench_node.__file__, 'relay', '--depth', str(args.depth),
                '--ros-args', '-r', f'__ns:={ns}']
    proc = harness.NodeProcess(argv, env=env)
    bench_node.DOMAIN = DOMAIN
    driver = bench_node.Driver(ns, args.depth, rows)
    sampler = RssSampler(proc.proc.pid)
    try:
        if not driver.matched():
            raise RuntimeError(f'{target} not matched:\n{proc.output()}')
        driver.publish(args.rate, 2.0, record=False)
        time.sleep(0.3)
        sampler.start()
        t0 = time.time_ns()
        sent = driver.publish(args.rate, duration, record=True)
        time.sleep(1.0)
        driver.recording = False
    finally:
        sampler.stop()
        driver.close()
        code = proc.stop()
    return {'t0': t0, 'sent': sent, 'received': dict(driver.received), 'rss': sampler.samples,
            'sampler': sampler, 'exit': code, 'alive_to_end': code == 0}


def summary(run):
    """Loss and per-minute latency of one run."""
    sent = np.array(run['sent'], dtype=np.int64)
    received = run['received']
    got = np.array([s in received for s in run['sent']])
    lat = np.array([(received[s] - s) * 1e-6 if s in received else np.nan for s in run['sent']])
    minute = (sent - run['t0']) // (60 * NS_PER_S)
    rows = []
    for m in range(int(minute.max()) + 1):
        sel = minute == m
        ok = lat[sel & got]
        rows.append((m + 1, int(sel.sum()), int(got[sel].sum()),
                     float(np.percentile(ok, 50)) if ok.size else float('nan'),
                     float(np.percentile(ok, 99)) if ok.size else float('nan')))
    return {'sent': sent.size, 'received': int(got.sum()), 'loss': 1.0 - got.mean(),
            'minutes': rows,
            'p50': float(np.nanpercentile(lat, 50)) if got.any() else float('nan')}


def main():
    parser = argparse.ArgumentParser(description=__doc__.strip().split('\n\n')[0])
    parser.add_argument('--duration', type=float, default=600.0, help='node run [s]')
    parser.add_argument('--relay-duration', type=float, default=120.0,
                        help='relay baseline run [s] (0: none)')
    parser.add_argument('--rate', type=float, default=1000.0)
    parser.add_argument('--depth', type=int, default=100, help='qos.depth of both sides')
    parser.add_argument('--workdir', default='/tmp')
    args = parser.parse_args()
    from upspru_dynamics.nodes.demo_setpoints import back_and_forth
    rows = back_and_forth(args.rate).tolist()
    prefix = harness.install_prefix()
    print(f'soak: {args.rate:g} Hz, depth {args.depth}, node {args.duration:g} s, relay '
          f'{args.relay_duration:g} s, {os.cpu_count()} CPUs', flush=True)
    relay = None
    if args.relay_duration > 0:
        relay = summary(drive('relay', args, prefix, rows, args.relay_duration))
        print(f"relay: received {relay['received']} / sent {relay['sent']} "
              f"(loss {100 * relay['loss']:.3f} %), p50 {relay['p50']:.3f} ms", flush=True)
    run = drive('node', args, prefix, rows, args.duration)
    node = summary(run)
    sampler = run['sampler']
    print(f"node:  received {node['received']} / sent {node['sent']} "
          f"(loss {100 * node['loss']:.3f} %), p50 {node['p50']:.3f} ms, exit {run['exit']}")
    print(' minute    sent  received   loss %   p50 ms   p99 ms')
    for m, sent, got, p50, p99 in node['minutes']:
        print(f'{m:>7} {sent:>7} {got:>9} {100 * (1 - got / max(sent, 1)):>8.3f} '
              f'{p50:>8.3f} {p99:>8.3f}')
    if run['rss']:
        at_1 = sampler.at(60.0)
        end = run['rss'][-1][1]
        print(f'RSS: start {run["rss"][0][1] / 1024:.2f} MiB, at 1 min {at_1 / 1024:.2f} MiB, '
              f'at the end ({run["rss"][-1][0]:.0f} s) {end / 1024:.2f} MiB: growth after '
              f'warm-up {(end - at_1) / 1024:+.3f} MiB (target < 1 MB), max '
              f'{max(v for _, v in run["rss"]) / 1024:.2f} MiB')
    p50s = [r[3] for r in node['minutes'] if r[2]]
    if len(p50s) >= 2:
        slope = np.polyfit(np.arange(len(p50s)), p50s, 1)[0]
        print(f'p50 per minute: first {p50s[0]:.3f} ms, last {p50s[-1]:.3f} ms, trend '
              f'{slope * 1000:+.1f} us/minute')
    if relay is not None:
        extra = 100 * (node['loss'] - relay['loss'])
        print(f'loss vs relay: {extra:+.3f} % ({"<=" if extra <= 0.1 else ">"} +0.1 %)')
    return 0 if run['exit'] == 0 else 1


if __name__ == '__main__':
    sys.exit(main())
