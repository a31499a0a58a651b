#!/usr/bin/env python3
"""
Benchmark of the bag reader: a 60 s x 1 kHz ``setpoint/point`` bag read and analysed.

The bag (60,001 MultiDOFJointTrajectory messages, MCAP) is written once into
a temporary directory; then, over a few runs: reading it
(``read_setpoint_bag``), reading and analysing it (every row solved with its
split by body and cause, as ``analyze`` does, in memory), and the whole
``analyze BAG -o RESULT.csv`` command, which also writes the result CSV
(60,001 rows of 163 values, each as its shortest exact text: ``repr``,
made for whole arrays by ``float_text.format_rows``). Target: read + analyse,
and the whole command, <= 5 s each.
"""

import argparse
import statistics
import tempfile
import time

from upspru_dynamics import RobotModel
from upspru_dynamics.analysis.analyze import analyze_file, solve_rows
from upspru_dynamics.analysis.bags import load_setpoints, read_setpoint_bag, write_setpoint_bag
from upspru_dynamics.core.trajectory import PointToPoint

TARGET = 5.0            # [s] read + analyse of the 60 s bag, and the whole command
DURATION = 60.0         # [s]
RATE = 1000.0           # [Hz]


def main(argv=None):
    """Run the benchmark and print the times (median over the runs)."""
    parser = argparse.ArgumentParser(description=__doc__.split('\n')[1])
    parser.add_argument('--runs', type=int, default=3)
    args = parser.parse_args(argv)
    motion = PointToPoint((0.38, -0.087, 0.087, 0.17), (0.53, 0.17, -0.17, 0.35), DURATION)
    t, states = motion.sample(RATE)
    t = t.round(9)
    model = RobotModel.default()
    with tempfile.TemporaryDirectory() as tmp:
        bag = f'{tmp}/setpoints'
        start = time.perf_counter()
        write_setpoint_bag(bag, t, states)
        print(f'wrote {t.shape[0]:,} setpoint/point messages in '
              f'{time.perf_counter() - start:.2f} s (setup, not timed)')
        reads, analysed, commands = [], [], []
        for _ in range(args.runs):
            start = time.perf_counter()
            read_setpoint_bag(bag)
            reads.append(time.perf_counter() - start)
            start = time.perf_counter()
            t_bag, states_bag, numbers, unit = load_setpoints(bag)
            solve_rows(model, t_bag, states_bag, numbers, bag, unit=unit)
            analysed.append(time.perf_counter() - start)
            start = time.perf_counter()
            analyze_file(model, bag, f'{tmp}/result.csv')
            commands.append(time.perf_counter() - start)
    read, total = statistics.median(reads), statistics.median(analysed)
    command = statistics.median(commands)
    print(f'read the bag: {read:.2f} s (median of {args.runs})')
    print(f'read + analyse (every row solved, with its parts): {total:.2f} s'
          f'{_verdict(total, analysed)}')
    print(f'the whole analyze BAG -o RESULT.csv command (the result CSV written at full '
          f'precision): {command:.2f} s{_verdict(command, commands)}')
    return 0 if max(total, command) <= TARGET else 1


def _verdict(median, runs):
    return (f' (target <= {TARGET:g} s: {"ok" if median <= TARGET else "ABOVE TARGET"}; runs '
            f'{", ".join(f"{x:.2f}" for x in runs)})')


if __name__ == '__main__':
    raise SystemExit(main())
