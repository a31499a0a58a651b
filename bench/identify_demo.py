#!/usr/bin/env python3
"""
The identification loop end to end (``make identify-demo``), on a robot that is not its model.

1. ``excite``: an excitation motion (30 s at 1 kHz) for the packaged model.
2. ``simulate`` it on a plant running ``config/robot.example-true.yaml`` (20 %
   heavier platform, its COM off A0, rotor inertia x1.5, friction), the drives'
   feedforward from the packaged model; the log (t, q, tau) gets seeded
   Gaussian measurement noise: ``POSITION_NOISE`` on q, ``EFFORT_NOISE`` on tau.
3. ``identify`` the robot from that log (the last 20 % held out).
4. Validation on the reference example (doc/model.md §8), which the fit never
   saw: the identified model's torque against the true robot's (RMS error per
   actuator relative to the true RMS torque; target <= 3 %), and tracking on
   the true plant with the feedforward of the packaged, the identified and
   the true model (target: identified >= 20x better RMS than packaged).

Prints the tables; the files go to a temporary directory (``--keep DIR``
keeps them).
"""

import argparse
from pathlib import Path
import tempfile
import time

import numpy as np

from upspru_dynamics import RobotModel
from upspru_dynamics.analysis.csv_io import read_setpoints, write_csv_atomic
from upspru_dynamics.analysis.excite import run_excite
from upspru_dynamics.analysis.identify import format_report, LOG_COLUMNS, run_identify
from upspru_dynamics.core.parameters import packaged_robot_yaml
from upspru_dynamics.core.simulation import simulate
from upspru_dynamics.core.trajectory import reference_example

POSITION_NOISE = 2e-7       # [m]
EFFORT_NOISE = 2e-4         # [N m]
TORQUE_TARGET = 0.03        # identified torque within 3 % RMS of the true robot's
TRACKING_TARGET = 20.0      # identified feedforward >= 20x better RMS than the packaged one


def true_robot_yaml():
    """Return the path of the example 'real robot' beside the packaged robot.yaml."""
    return packaged_robot_yaml().parent / 'robot.example-true.yaml'


def main(argv=None):
    """Run the demo; exit code 0 when both targets are met."""
    parser = argparse.ArgumentParser(description=__doc__.split('\n')[1])
    parser.add_argument('--keep', metavar='DIR', help='write the files here (kept)')
    parser.add_argument('--seed', type=int, default=1, help='noise seed (default 1)')
    parser.add_argument('--duration', type=float, default=30.0, help='excitation [s]')
    args = parser.parse_args(argv)
    packaged = RobotModel.default()
    true = RobotModel.from_yaml(true_robot_yaml())
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(args.keep) if args.keep else Path(tmp)
        out.mkdir(parents=True, exist_ok=True)
        clock = time.perf_counter()
        motion = out / 'excitation.csv'
        summary = run_excite(motion, packaged, duration=args.duration)
        print(f'1. excite: {motion} ({summary["rows"]} rows), condition number '
              f'{summary["condition"]:.4g}, in {time.perf_counter() - clock:.1f} s')

        clock = time.perf_counter()
        t, states, _ = read_setpoints(motion)
        run = simulate(packaged, t, states, plant_model=true)
        rng = np.random.default_rng(args.seed)
        q = run.q + rng.normal(0.0, POSITION_NOISE, run.q.shape)
        tau = run.tau + rng.normal(0.0, EFFORT_NOISE, run.tau.shape)
        log = out / 'log.csv'
        write_csv_atomic(log, LOG_COLUMNS, [np.column_stack([t, q, tau])])
        print(f'2. simulate on {true_robot_yaml().name} (feedforward from the packaged '
              f'model), noise {POSITION_NOISE:g} m, {EFFORT_NOISE:g} N m: {log}, in '
              f'{time.perf_counter() - clock:.1f} s')

        clock = time.perf_counter()
        ident = run_identify(log, out / 'identified')
        print(f'3. identify: {out / "identified"}, in {time.perf_counter() - clock:.1f} s')
        print('   ' + format_report(ident).replace('\n', '\n   '))
        identified = RobotModel.from_yaml(ident['yaml'])

        t, states = reference_example().sample(1000.0)
        want = true.solve_batch(states, parts=False).tau
        scale = np.sqrt(np.mean(want ** 2, axis=0))
        print('4. reference example: RMS torque error against the true robot, relative to '
              "the true robot's RMS torque")
        print(f'   {"actuator":>8}  {"true RMS [N m]":>14}  {"packaged":>9}  {"identified":>10}')
        torque_ok = True
        errors = {}
        for name, model in (('packaged', packaged), ('identified', identified)):
            got = model.solve_batch(states, parts=False).tau
            errors[name] = np.sqrt(np.mean((got - want) ** 2, axis=0)) / scale
        for i in range(4):
            torque_ok &= errors['identified'][i] <= TORQUE_TARGET
            print(f'   {i:>8}  {scale[i]:14.4e}  {errors["packaged"][i]:8.2%}  '
                  f'{errors["identified"][i]:9.3%}')
        print(f'   target: identified within {TORQUE_TARGET:.0%}: '
              f'{"met" if torque_ok else "NOT MET"}')

        clock = time.perf_counter()
        rms = {name: simulate(model, t, states, plant_model=true).rms_error
               for name, model in (('packaged', packaged), ('identified', identified),
                                   ('true', true))}
        print('5. tracking the reference example on the true plant (feedforward + PD): '
              f'RMS |q - q_ref| [m] by feedforward model ({time.perf_counter() - clock:.1f} s)')
        print(f'   {"actuator":>8}  {"packaged":>10}  {"identified":>10}  {"true":>10}  '
              f'{"packaged / identified":>21}')
        tracking_ok = True
        for i in range(4):
            ratio = rms['packaged'][i] / rms['identified'][i]
            tracking_ok &= ratio >= TRACKING_TARGET
            print(f'   {i:>8}  {rms["packaged"][i]:10.3e}  {rms["identified"][i]:10.3e}  '
                  f'{rms["true"][i]:10.3e}  {ratio:20.1f}x')
        print(f'   target: >= {TRACKING_TARGET:g}x better with the identified model: '
              f'{"met" if tracking_ok else "NOT MET"}')
        if args.keep:
            print(f'files kept in {out}')
    return 0 if torque_ok and tracking_ok else 1


if __name__ == '__main__':
    raise SystemExit(main())
