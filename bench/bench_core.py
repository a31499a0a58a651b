#!/usr/bin/env python3
"""
Benchmark of the dynamics core: solve() for one state, solve_batch() for N states.

Prints the median and the spread over several runs (this machine's noise).
Targets: solve full <= 100 us, totals <= 50 us; solve_batch full
>= 1,000,000 states/s at N = 100,000 (into fresh memory, and into a reused
``out=`` Solution: the result's first touch is part of the fresh number).
Workspace: a grid of 16 x 40^3 = 1,024,000 poses in a few
seconds: the grid alone (inverse_kinematics screen + solve_batch at rest of
the reachable half), and the
whole ``workspace`` command (grid, workspace.csv, figures) into a temp dir.
Closing the loop: forward_dynamics one state <= 150 us, forward_kinematics <= 200 us
(from the last pose, and from the default guess); simulate of the reference
example at 1 kHz (4,001 rows) <= 5 s.
Regressor: Y for one state <= 200 us, for a batch >= 100,000 states/s; and
solve on the example "true" robot (config/robot.example-true.yaml, with
friction) next to the frictionless one.
"""

import argparse
from pathlib import Path
import resource
import statistics
import tempfile
import time

import numpy as np

from upspru_dynamics import RobotModel
from upspru_dynamics.analysis import workspace
from upspru_dynamics.core.simulation import simulate
from upspru_dynamics.core.trajectory import reference_example


def _per_call_us(func, calls, runs):
    """Per-call time [us] of each run of ``calls`` calls."""
    out = []
    for _ in range(runs):
        start = time.perf_counter()
        for _ in range(calls):
            func()
        out.append((time.perf_counter() - start) / calls * 1e6)
    return out


def _report(name, values, unit, target):
    med = statistics.median(values)
    print(f'{name:<34} median {med:10.1f} {unit}   min {min(values):10.1f}   '
          f'max {max(values):10.1f}   ({len(values)} runs; target {target})')


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--runs', type=int, default=9, help='runs per measurement')
    parser.add_argument('--batch', type=int, default=100_000, help='N for solve_batch')
    parser.add_argument('--workspace-runs', type=int, default=3,
                        help='runs of the 10^6-pose workspace grid')
    args = parser.parse_args()
    model = RobotModel.default()
    motion = reference_example()
    times = np.linspace(0.3, 3.7, 64)
    states = [motion(np.array([t]))[0] for t in times]
    cycle = iter(range(1 << 62))

    def one(parts):
        return lambda: model.solve(states[next(cycle) % len(states)], parts=parts)

    for parts in (True, False):
        one(parts)()
    _report('solve, full decomposition', _per_call_us(one(True), 2000, args.runs), 'us', '<= 100')
    _report('solve, totals (parts=False)', _per_call_us(one(False), 2000, args.runs), 'us',
            '<= 50')
    sols = [model.solve(s) for s in states]
    tau = [sol.tau * 1.1 for sol in sols]

    def fd():
        k = next(cycle) % len(states)
        return model.forward_dynamics(states[k], tau[k])

    def fk(from_last):
        def run():
            k = next(cycle) % len(states)
            guess = states[k - 1].orientation if from_last else None
            return model.forward_kinematics(sols[k].q, sols[k].qd, guess=guess)
        return run

    _report('forward_dynamics, one state', _per_call_us(fd, 2000, args.runs), 'us', '<= 150')
    _report('forward_kinematics, from last pose', _per_call_us(fk(True), 2000, args.runs), 'us',
            '<= 200')
    _report('forward_kinematics, default guess', _per_call_us(fk(False), 2000, args.runs), 'us',
            '<= 200')
    t_ref, ref_states = motion.sample(1000.0)
    seconds = []
    for _ in range(max(3, args.runs // 3)):
        start = time.perf_counter()
        simulate(model, t_ref, ref_states)
        seconds.append(time.perf_counter() - start)
    _report('simulate, reference example 1 kHz', seconds, 's ', '<= 5')
    _bench_friction_and_regressor(model, states, motion, args.runs, args.batch)
    batch = motion(np.linspace(0.0, motion.duration, args.batch))
    reused = model.solve_batch(batch)
    for parts, name, target, out in ((True, 'full', '>= 1000', None),
                                     (True, 'full, out=', '>= 1000', reused),
                                     (False, 'totals', '-', None)):
        model.solve_batch(batch, parts=parts, out=out)
        rates, faults = [], resource.getrusage(resource.RUSAGE_SELF).ru_minflt
        for _ in range(args.runs):
            start = time.perf_counter()
            model.solve_batch(batch, parts=parts, out=out)
            rates.append(args.batch / (time.perf_counter() - start))
        faults = (resource.getrusage(resource.RUSAGE_SELF).ru_minflt - faults) / args.runs
        _report(f'solve_batch N={args.batch}, {name}', [r / 1e3 for r in rates], 'k/s', target)
        print(f'{"":<34} page faults per call {faults:,.0f}')
    _bench_workspace(model, args.workspace_runs)


def _bench_friction_and_regressor(model, states, motion, runs, n):
    """Time solve with friction, and the regressor for one state and for a batch of n."""
    true = RobotModel.from_yaml(Path(__file__).resolve().parents[1] / 'config'
                                / 'robot.example-true.yaml')
    cycle = iter(range(1 << 62))
    for name, robot in (('solve totals, no friction', model),
                        ('solve totals, friction', true)):
        def run(robot=robot):
            return robot.solve(states[next(cycle) % len(states)], parts=False)
        run()
        _report(name, _per_call_us(run, 2000, runs), 'us', '<= 50')

    def one():
        return model.regressor(states[next(cycle) % len(states)])

    one()
    _report('regressor, one state', _per_call_us(one, 2000, runs), 'us', '<= 200')
    batch = motion(np.linspace(0.0, motion.duration, n))
    model.regressor(batch)
    rates = []
    for _ in range(runs):
        start = time.perf_counter()
        model.regressor(batch)
        rates.append(n / (time.perf_counter() - start))
    _report(f'regressor N={n}', [r / 1e3 for r in rates], 'k/s', '>= 100')


def _bench_workspace(model, runs, z_steps=16, angle_steps=40):
    """Time the workspace grid of 1,024,000 poses, alone and as the whole command."""
    poses = z_steps * angle_steps ** 3
    grid = [workspace.workspace_grid(model, z_steps, angle_steps).seconds for _ in range(runs)]
    _report(f'workspace grid, {poses:,} poses', grid, 's', 'a few s')
    whole = []
    with tempfile.TemporaryDirectory() as tmp:
        for k in range(runs):
            start = time.perf_counter()
            workspace.run_workspace(Path(tmp) / str(k), model, z_steps, angle_steps)
            whole.append(time.perf_counter() - start)
    _report('workspace command (+ csv, figures)', whole, 's', '-')


if __name__ == '__main__':
    main()
