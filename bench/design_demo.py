#!/usr/bin/env python3
"""
A design study end to end (``make design-demo``): the packaged robot's geometry redesigned.

1. The tasks: the reference example (doc/model.md §8) and a second motion
   (``devkit.design_study.SECOND``), 4 s at 1 kHz each.
2. ``design`` of the packaged robot against both, with the packaged design
   space (``config/design_space.example.yaml``: base and platform radius,
   screw lead; its 1,000-pose workspace; peak central torque, RMS outer
   torque, energy) and the motor catalog (``config/motors.example.yaml``),
   on the local Dask cluster (``--workers``, default the cores), ``--budget``
   evaluations.
3. The improvements: the ``--config`` robot against the best design of the
   front that dominates it, per objective, and the motors each would take.

The files go to a temporary directory (``--keep DIR`` writes them there).
"""

import argparse
from pathlib import Path
import tempfile
import time

from devkit.design_study import MOTORS, write_tasks
import numpy as np
from upspru_dynamics.analysis.design import dominating, format_report, run_design
from upspru_dynamics.analysis.design_space import OBJECTIVES

REPO = Path(__file__).resolve().parents[1]
SPACE = REPO / 'config' / 'design_space.example.yaml'


def improvements(summary):
    """Lines: per objective, the --config robot, the chosen design, the change [%]."""
    inputs, state, front = summary['inputs'], summary['state'], summary['front']
    space = inputs.space
    better = dominating(space, state, front)
    if not better.size:
        return ['no design of the front dominates the --config robot']
    # the design that dominates it with the largest mean relative improvement
    config = state.config.objectives[0]
    gains = (config - state.results.objectives[better]) * space.senses / np.abs(config)
    pick = better[int(np.argmax(gains.mean(axis=1)))]
    row = int(np.flatnonzero(front == pick)[0])
    out = [f'designs/{row:03d}.yaml dominates the --config robot (the largest mean '
           'improvement of the front):',
           '  ' + ', '.join(f'{v.key} {x:.4g}'
                            for v, x in zip(space.variables, state.X[pick]))]
    for k, name in enumerate(space.objectives):
        before, after = config[k], state.results.objectives[pick, k]
        unit = OBJECTIVES[name][0]
        out.append(f'  {name:<20} {before:11.5g} -> {after:11.5g} {unit:<4} '
                   f'({100.0 * (after - before) / abs(before):+.1f} %)')
    if inputs.motors:
        names = [inputs.motors[m].name if m >= 0 else 'none' for m in state.results.motors[pick]]
        config_motors = [inputs.motors[m].name if m >= 0 else 'none'
                         for m in state.config.motors[0]]
        out.append(f'  motors: --config {", ".join(config_motors)}; design {", ".join(names)}')
    return out


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[1])
    parser.add_argument('--budget', type=int, default=2000, help='design evaluations')
    parser.add_argument('--workers', type=int, default=None, help='local worker processes')
    parser.add_argument('--seed', type=int, default=0, help='seed of the optimiser')
    parser.add_argument('--keep', metavar='DIR', help='write the study into DIR')
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        tasks = write_tasks(tmp, rate=1000.0)
        out = Path(args.keep) if args.keep else Path(tmp) / 'study'
        print(f'1. tasks: {", ".join(p.name for p in tasks)} (4,001 rows each)')
        clock = time.perf_counter()
        summary = run_design(tasks, out, SPACE, motors=MOTORS, budget=args.budget,
                             seed=args.seed, workers=args.workers)
        print(f'2. design ({time.perf_counter() - clock:.1f} s):')
        print('   ' + format_report(summary).replace('\n', '\n   '))
        print('3. improvements:')
        print('   ' + '\n   '.join(improvements(summary)))
        if args.keep:
            print(f'files kept in {out}')


if __name__ == '__main__':
    main()
