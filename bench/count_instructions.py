#!/usr/bin/env python3
"""
Instructions per ``RobotModel.solve`` call, counted by valgrind's callgrind.

Runs this file under ``valgrind --tool=callgrind`` twice, with 0 and with
``--calls`` solves of the reference example's states (parts=True or
False) and prints the difference per call. Repeatable on a noisy machine,
unlike a time: the hash seed is fixed, the garbage collector off and BLAS
single-threaded (its idle threads spin). What is left (a few hundred
instructions) comes with the addresses (caches hashed by address):
``--layouts`` runs shift them through the environment's size and the median
is reported. Needs valgrind.
"""

import argparse
import gc
import os
import re
import statistics
import subprocess
import sys
import tempfile


def _loop(calls, parts):
    import numpy as np
    from upspru_dynamics import RobotModel
    from upspru_dynamics.core.trajectory import reference_example
    model = RobotModel.default()
    motion = reference_example()
    states = [motion(np.array([t]))[0] for t in np.linspace(0.3, 3.7, 64)]
    for state in states:                      # warm every path and cache before counting
        model.solve(state, parts=parts)
    gc.disable()                              # a collection's cost depends on the heap
    for k in range(calls):
        model.solve(states[k % 64], parts=parts)


def _count(calls, parts, pad):
    with tempfile.TemporaryDirectory() as tmp:
        out = os.path.join(tmp, 'callgrind.out')
        env = dict(os.environ, PYTHONHASHSEED='0', OPENBLAS_NUM_THREADS='1',
                   OMP_NUM_THREADS='1', COUNT_INSTRUCTIONS_PAD='-' * pad)
        child = [sys.executable, '-m', 'bench.count_instructions', '--child', str(calls),
                 str(parts)]
        run = subprocess.run(['valgrind', '--tool=callgrind', f'--callgrind-out-file={out}',
                              *child],
                             env=env, capture_output=True, text=True, check=True)
        return int(re.search(r'Collected : (\d+)', run.stderr).group(1))


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[1])
    parser.add_argument('--calls', type=int, default=1024)
    parser.add_argument('--layouts', type=int, default=3,
                        help='runs, each with the environment (so every address) shifted')
    parser.add_argument('--child', nargs=2, help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.child:
        _loop(int(args.child[0]), args.child[1] == 'True')
        return
    for parts in (True, False):
        counts = sorted((_count(args.calls, parts, 24 * k) - _count(0, parts, 24 * k))
                        / args.calls for k in range(args.layouts))
        print(f'solve(parts={parts}): {statistics.median(counts):,.0f} instructions per call '
              f'(median of {len(counts)} layouts, {counts[0]:,.0f} to {counts[-1]:,.0f})')


if __name__ == '__main__':
    main()
