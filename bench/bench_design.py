#!/usr/bin/env python3
"""
Benchmark of ``design``: design evaluations per second on Dask, and a whole study.

The setting of doc/design.md: two tasks of 4,000 rows (the reference
example and the second motion of ``devkit.design_study``) and the
1,000-pose workspace of ``config/design_space.example.yaml``; no motor
catalog (``--motors``: with ``config/motors.example.yaml``; its four
motors' margins are measured apart, in this process, either way).

- Evaluations per second on local clusters of 1 and 2 worker processes,
  both alive at once and used in turn (rounds alternated, medians: the
  machine may be shared), each round ``--designs`` designs of the space
  (seeded) in the study's chunks; and their ratio.
- The same designs in this process, one after the other: the vectorised
  evaluation (``design_eval.evaluate_chunk``), a plain loop of the
  tools' calls per design (``analyze``'s solve with every part, ``size``'s
  sizing and margins, ``workspace``'s poses), and per pose (one ``solve``
  a row) on a few designs.
- A ``--budget`` study end to end: the ``design`` command (a new process:
  imports, the local cluster, the run, the files) on the default workers.
- Where the time of one evaluation goes (``cProfile``, the top functions).

Targets: >= 200 evaluations/s with 2 workers; 2 workers >= 1.7 x 1; a
5,000-design study <= 60 s.
"""

import argparse
import cProfile
import io
import os
from pathlib import Path
import pstats
import statistics
import subprocess
import sys
import tempfile
import time

from devkit.design_study import MOTORS, write_tasks
import numpy as np
from upspru_dynamics.analysis import sizing, workspace
from upspru_dynamics.analysis.analyze import solve_rows
from upspru_dynamics.analysis.bags import load_setpoints
from upspru_dynamics.analysis.cluster import CHUNKS_PER_THREAD, Cluster
from upspru_dynamics.analysis.design import load_inputs
from upspru_dynamics.analysis.design_eval import evaluate_chunk, make_context
from upspru_dynamics.core.model import RobotModel
from upspru_dynamics.core.parameters import parameters_from_dict

REPO = Path(__file__).resolve().parents[1]
SPACE = REPO / 'config' / 'design_space.example.yaml'
ROWS = 4000


def designs(inputs, count, seed=1):
    """Return ``count`` designs of the space, uniform (seeded)."""
    space = inputs.space
    rng = np.random.default_rng(seed)
    return space.low + rng.random((count, space.low.shape[0])) * (space.high - space.low)


def timed_chunk(context, X):
    """Evaluate a chunk on a worker: (its CPU seconds there, the ``Results``)."""
    start = time.process_time()
    results = evaluate_chunk(context, X)
    return time.process_time() - start, results


def cluster_rate(cluster, context, X):
    """Return (evaluations per second of X on the cluster, CPU ms per design on the workers)."""
    chunks = np.array_split(X, cluster.threads() * CHUNKS_PER_THREAD)
    start = time.perf_counter()
    done = cluster.run_chunks(timed_chunk, context, chunks, 'bench')
    seconds = time.perf_counter() - start
    return X.shape[0] / seconds, 1e3 * sum(cpu for cpu, _ in done) / X.shape[0]


def plain_loop(inputs, X, tasks):
    """Return the evaluations per second of the tools' calls per design, in this process."""
    space = inputs.space
    z, roll, pitch, yaw = space.workspace.poses()
    loaded = [load_setpoints(path) for path in tasks]
    start = time.perf_counter()
    for x in X:
        model = RobotModel(parameters_from_dict(space.apply(inputs.robot, x)))
        for t, states, lines, _ in loaded:
            solve_rows(model, t, states, lines)                      # analyze
        motions = [sizing.read_motion(model, path) for path in tasks]   # size
        sizing.combine([sizing.motion_needs(m) for m in motions])
        margins = [sizing.motor_margins(motions, m, model.parameters.rotor_inertia)
                   for m in inputs.motors]
        sizing.recommend(inputs.motors, margins)
        workspace.evaluate_poses(model, z, roll, pitch, yaw, 0.004)
    return X.shape[0] / (time.perf_counter() - start)


def per_pose(inputs, X, tasks):
    """Return the evaluations per second solving one row at a time (``solve``), tasks only."""
    loaded = [load_setpoints(path)[1] for path in tasks]
    start = time.perf_counter()
    for x in X:
        model = RobotModel(parameters_from_dict(inputs.space.apply(inputs.robot, x)))
        for states in loaded:
            for k in range(states.data.shape[0]):
                model.solve(states[k], parts=False)
    return X.shape[0] / (time.perf_counter() - start)


def profile(context, X):
    """Return the top of cProfile's table (cumulative) for evaluating X in this process."""
    profiler = cProfile.Profile()
    profiler.enable()
    evaluate_chunk(context, X)
    profiler.disable()
    text = io.StringIO()
    pstats.Stats(profiler, stream=text).sort_stats('tottime').print_stats(14)
    return text.getvalue()


def study(tasks, budget, directory, motors=None):
    """Seconds of a whole ``design`` command of ``budget`` evaluations (a new process)."""
    out = Path(directory) / 'study'
    argv = [sys.executable, '-m', 'upspru_dynamics', 'design', *map(str, tasks), '-o',
            str(out), '--space', str(SPACE), '--budget', str(budget)]
    argv += ['--motors', str(motors)] if motors else []
    start = time.perf_counter()
    run = subprocess.run(argv, capture_output=True, text=True, cwd=REPO)
    seconds = time.perf_counter() - start
    if run.returncode != 0:
        raise SystemExit(f'design failed:\n{run.stderr}')
    return seconds, run.stdout


def _report(name, values, unit, target=''):
    med = statistics.median(values)
    print(f'{name:<44} median {med:9.1f} {unit}   min {min(values):9.1f}   max '
          f'{max(values):9.1f}   ({len(values)} runs{"; target " + target if target else ""})')
    return med


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[1])
    parser.add_argument('--rounds', type=int, default=5, help='alternated rounds (1, 2)')
    parser.add_argument('--designs', type=int, default=200, help='designs per round')
    parser.add_argument('--budget', type=int, default=5000, help='designs of the study')
    parser.add_argument('--no-study', action='store_true', help='skip the whole study')
    parser.add_argument('--motors', action='store_true',
                        help='with the motor catalog (config/motors.example.yaml)')
    args = parser.parse_args()
    catalog = MOTORS if args.motors else None
    with tempfile.TemporaryDirectory() as tmp:
        tasks = write_tasks(tmp, rows=ROWS)
        inputs = load_inputs(tasks, SPACE, motors=catalog, budget=args.budget)
        with_motors = load_inputs(tasks, SPACE, motors=MOTORS, budget=args.budget)
        context = make_context(inputs.robot, inputs.space, inputs.tasks, inputs.motors)
        X = designs(inputs, args.designs)
        print(f'{len(tasks)} tasks of {ROWS:,} rows, {inputs.space.workspace.size:,} workspace '
              f'poses, {len(inputs.motors)} motors; {os.cpu_count()} cores (shared: the '
              'load of others shows in the spread)')
        clusters = {n: Cluster(workers=n) for n in (1, 2)}
        try:
            futures = {n: c.context(make_context, inputs.robot, inputs.space, inputs.tasks,
                                    inputs.motors) for n, c in clusters.items()}
            for n, c in clusters.items():                        # warm up: imports, buffers
                cluster_rate(c, futures[n], X[:8])
            rates, cpu = {1: [], 2: []}, {1: [], 2: []}
            for _ in range(args.rounds):
                for n in (1, 2):
                    rate, ms = cluster_rate(clusters[n], futures[n], X)
                    rates[n].append(rate)
                    cpu[n].append(ms)
        finally:
            for c in clusters.values():
                c.close()
        one = _report('evaluations/s, 1 worker', rates[1], '/s')
        two = _report('evaluations/s, 2 workers', rates[2], '/s', '>= 200/s')
        for n in (1, 2):
            _report(f'CPU per design on the workers ({n})', cpu[n], 'ms')
        print(f'{"2 workers at the CPU time measured":<44} {2e3 / statistics.median(cpu[2]):9.1f}'
              ' /s (what an unshared machine would reach if the workers never wait)')
        ratios = [b / a for a, b in zip(rates[1], rates[2])]
        print(f'{"2 workers / 1 worker (per round)":<44} median {statistics.median(ratios):9.2f}'
              f' x    min {min(ratios):9.2f}   max {max(ratios):9.2f}   (target >= 1.7 x; '
              f'whole-run ratio {two / one:.2f} x)')
        count = max(1, args.designs // 4)
        motored = make_context(with_motors.robot, with_motors.space, with_motors.tasks,
                               with_motors.motors)
        vector, cpu_here, cpu_motors, loop = [], [], [], []
        for _ in range(3):
            start, clock = time.perf_counter(), time.process_time()
            evaluate_chunk(context, X[:count])
            vector.append(count / (time.perf_counter() - start))
            cpu_here.append(1e3 * (time.process_time() - clock) / count)
            clock = time.process_time()
            evaluate_chunk(motored, X[:count])
            cpu_motors.append(1e3 * (time.process_time() - clock) / count)
            loop.append(plain_loop(with_motors, X[:3], tasks))
        _report('in this process: vectorised evaluation', vector, '/s')
        _report('  its CPU per design', cpu_here, 'ms')
        _report('  its CPU per design with the 4 motors', cpu_motors, 'ms')
        _report('in this process: plain loop of tool calls', loop, '/s')
        print('  (the loop: analyze with every part, size with the 4 motors, workspace)')
        print(f'{"in this process: one solve per row":<44} {per_pose(inputs, X[:1], tasks):9.3f} '
              '/s (tasks only, 1 design)')
        print('where one evaluation spends its time (cProfile, tottime):')
        print(profile(context, X[:20]))
        if not args.no_study:
            seconds, stdout = study(tasks, args.budget, tmp, catalog)
            print(f'{"a " + format(args.budget, ",") + "-design study, end to end":<44} '
                  f'{seconds:9.1f} s (target <= 60 s)')
            print(stdout.splitlines()[0])


if __name__ == '__main__':
    main()
