"""
Signals at random moments: every executable must still end with 0 and no traceback.

``python -m bench.signal_stress [--runs N] [--hogs 2]`` starts each
executable (``demo_setpoints``, ``dynamics_node``, ``plant_node``) ``--runs``
times from a colcon build of this checkout, lets it run 0.2-0.6 s, then sends
one signal or two in a row (SIGINT, SIGTERM, SIGINT-SIGINT, SIGTERM-SIGINT, as
``ros2 launch`` and a terminal give) at a random gap of 0-20 ms. A run is
unclean when the exit code is not 0 or the output holds "Traceback" or
"Exception ignored". The races it looks for need a loaded machine: ``--hogs
2`` keeps both cores busy meanwhile. Prints, per executable, the unclean
runs and the end of the first ones' output; the exit code is the number of
unclean runs (capped at 100). The seed (``--seed``) replays the same choices.
"""

import argparse
import random
import signal
import sys
import time

from bench.bench_node import start_hogs, stop_hogs
from devkit import harness

EXECUTABLES = ('demo_setpoints', 'dynamics_node', 'plant_node')
SEQUENCES = ((signal.SIGINT,), (signal.SIGTERM,), (signal.SIGINT, signal.SIGINT),
             (signal.SIGTERM, signal.SIGINT))
GAPS_S = (0.0, 0.0005, 0.001, 0.002, 0.005, 0.01, 0.02)


def run_once(prefix, exe, signals, gap_s, settle_s):
    """Start ``exe``, wait for its first log line and ``settle_s``, signal it; (code, output)."""
    proc = harness.NodeProcess([harness.executable(prefix, exe), '--ros-args', '-r',
                                f'__ns:=/signal_stress_{exe}'],
                               env=harness.ros_env('bench_signal_stress', prefix))
    try:
        if not harness.wait_for(lambda: '[INFO]' in proc.output(), 30.0):
            return None, proc.output()
        time.sleep(settle_s)
        for sig in signals:
            proc.proc.send_signal(sig)
            time.sleep(gap_s)
        code = proc.wait(15.0)
    finally:
        proc.stop()
    return code, proc.output()


def unclean(code, output):
    """Tell whether a run did not end as it must (exit 0, no traceback, nothing ignored)."""
    return code != 0 or 'Traceback' in output or 'Exception ignored' in output


def main(argv=None):
    """Run the stress; return the number of unclean runs (at most 100)."""
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--runs', type=int, default=40, help='runs per executable (40)')
    parser.add_argument('--hogs', type=int, default=0, help='busy-loop processes meanwhile (0)')
    parser.add_argument('--seed', type=int, default=1, help='seed of the random choices (1)')
    parser.add_argument('--executables', default=','.join(EXECUTABLES),
                        help='comma-separated executables (all three)')
    args = parser.parse_args(argv)
    if args.runs < 1 or args.hogs < 0:
        parser.error('--runs must be >= 1 and --hogs >= 0')
    exes = args.executables.split(',')
    for exe in exes:
        if exe not in EXECUTABLES:
            parser.error(f'--executables: {exe!r} is not one of {", ".join(EXECUTABLES)}')
    rng = random.Random(args.seed)
    prefix = harness.install_prefix()
    hogs = start_hogs(args.hogs)
    total = 0
    try:
        for exe in exes:
            bad = []
            for i in range(args.runs):
                signals = SEQUENCES[i % len(SEQUENCES)]
                gap = rng.choice(GAPS_S)
                code, output = run_once(prefix, exe, signals, gap, rng.uniform(0.2, 0.6))
                if unclean(code, output):
                    names = '-'.join(signal.Signals(s).name for s in signals)
                    bad.append(f'{names} gap {gap * 1e3:g} ms: exit {code}\n{output[-800:]}')
            total += len(bad)
            print(f'{exe:15s} unclean {len(bad)} of {args.runs}', flush=True)
            for text in bad[:2]:
                print('  ' + text.replace('\n', '\n  '), flush=True)
    finally:
        stop_hogs(hogs)
    return min(total, 100)


if __name__ == '__main__':
    sys.exit(main())
