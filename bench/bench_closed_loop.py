#!/usr/bin/env python3
"""
Benchmark of the closed loop demo_setpoints -> dynamics_node -> plant_node at 1 kHz.

Runs the loop (as ``closed_loop.launch.py`` configures it) for ``--seconds``
of motion after the 2 s rest phase and prints: the commands sent, served and
lost on each link; the wall time against the stamps' span (real-time factor);
the plant's step time (its callback: take, integrate, publish; median and
p99 from its status); the core's share of it (``ServoLoop.command``, timed
here in-process on the same commands); each process's CPU use; the tracking
error. Not a test: numbers to read.
"""

import argparse
import os
from pathlib import Path
import statistics
import time

from devkit import harness
from devkit.loop_harness import ClosedLoop
import numpy as np
from upspru_dynamics import RobotModel
from upspru_dynamics.core.simulation import Plant, ServoDrives, ServoLoop
from upspru_dynamics.core.trajectory import reference_example

REPO = Path(__file__).resolve().parents[1]


def cpu_seconds(pid):
    """User + system CPU time [s] of a process (Linux /proc)."""
    with open(f'/proc/{pid}/stat') as handle:
        fields = handle.read().rsplit(')', 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf('SC_CLK_TCK')


def core_step_us(count=3000):
    """Median time [us] of ``ServoLoop.command`` (one RK4 step + drives) at 1 kHz."""
    model = RobotModel.default()
    t, states = reference_example().sample(1000.0)
    sol = model.solve_batch(states, parts=False)
    loop = ServoLoop(Plant(model, states[0]), ServoDrives(model.transmission))
    rows = list(zip(t.tolist(), sol.q.tolist(), sol.qd.tolist(), sol.tau.tolist()))[:count]
    times = []
    for tk, q, qd, tau in rows:
        start = time.perf_counter()
        loop.command(tk, q, qd, tau)
        times.append(time.perf_counter() - start)
    return statistics.median(times) * 1e6


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[1])
    parser.add_argument('--seconds', type=float, default=30.0, help='motion after the rest')
    parser.add_argument('--rate', type=float, default=1000.0, help='setpoint rate [Hz]')
    parser.add_argument('--domain', default='bench_closed_loop',
                        help='ROS_DOMAIN_ID or its name in devkit.domains (+ offset)')
    args = parser.parse_args()
    prefix = harness.install_prefix()
    want = int((2.0 + args.seconds) * args.rate)
    print(f'closed loop at {args.rate:g} Hz for 2 s rest + {args.seconds:g} s '
          f'({want} commands), {os.cpu_count()} cores, load average '
          f'{os.getloadavg()[0]:.2f}')
    with ClosedLoop(prefix, args.domain, '/bench_closed_loop', rate=args.rate) as loop:
        rec = loop.recorder
        procs = {name: proc.proc.pid for name, proc in loop.procs}
        cpu0 = {name: cpu_seconds(pid) for name, pid in procs.items()}
        harness.wait_for(lambda: len(rec.commands) >= 1, 60.0)
        wall0 = time.monotonic()
        harness.wait_for(lambda: len(rec.states) >= want, 4 * args.seconds + 60.0)
        wall = time.monotonic() - wall0
        cpu = {name: cpu_seconds(pid) - cpu0[name] for name, pid in procs.items()}
        time.sleep(0.5)                                 # a last plant status
        stamps, errors = rec.errors()
        status = rec.last_status()
    commands = np.array(sorted(rec.commands))
    span = (commands[-1] - commands[0]) * 1e-9
    expected = int(round(span * args.rate)) + 1
    step = np.diff(commands)
    gaps = step > 1.5e9 / args.rate
    moving = commands[1:] > commands[0] + 2.5e9          # after the rest phase (2 s)
    missing = int(np.round(step[gaps & moving] * args.rate * 1e-9).sum() - (gaps & moving).sum())
    print(f'commands recorded {len(commands)} over a stamp span of {span:.3f} s '
          f'(expected {expected}: {expected - len(commands)} lost or never sent, in '
          f'{int(gaps.sum())} gaps; after the rest phase {missing} in '
          f'{int((gaps & moving).sum())} gaps); joint states {len(rec.states)}')
    print(f"plant: commands_received {status.get('commands_received')}, steps "
          f"{status.get('steps')}, ignored {status.get('commands_ignored')}, clock_restarts "
          f"{status.get('clock_restarts')}, diverged {status.get('diverged')}")
    print(f'wall time {wall:.2f} s for {span:.2f} s of stamps: real-time factor '
          f'{span / wall:.3f}')
    print(f"plant step time (callback) median {status.get('step_time_median_ms')} ms, "
          f"p99 {status.get('step_time_p99_ms')} ms; of which the core "
          f'(ServoLoop.command) median {core_step_us():.0f} us')
    shares = [f'{name} {100 * c / wall:.0f} %' for name, c in cpu.items()]
    print('CPU use over the run: ' + ', '.join(shares))
    print(f'tracking max |q - q_cmd| per actuator [m]: {np.abs(errors).max(0)} '
          f'({len(stamps)} matched stamps)')
    print(f'exit codes {loop.codes}')


if __name__ == '__main__':
    main()
