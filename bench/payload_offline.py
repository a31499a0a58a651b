"""
The payload's loop offline: plant_node's and dynamics_node's logic in one process, no ROS.

What ``make payload-demo`` runs over DDS, stepped here sample by sample at 1
kHz so that a change to the estimator can be tried in seconds and without
timing noise: ``logic.plant_server.PlantServer`` (the plant: the packaged
robot carrying 1.5 kg off-centre, the drives, the joint states' noise
2e-7 m and 2e-4 N m) and ``logic.payload_supervisor.PayloadSupervisor``
(dynamics_node's payload: nothing declared, ``estimate`` and ``adapt`` on,
updated every 0.1 s as ``payload.rate`` 0 does), on the demo's motion (the
reference example forth and back after 2 s at rest). At ``--put-on`` s a
second load is put on (2.3 kg in all, as in test/ros/test_payload_loop.py).

Prints when the estimate is first within 2 % and 2 mm of the truth (and
applied) for good, for each load, and with ``--verbose`` the estimate
every 0.5 s. ``--trace`` adds, per update after the put-on, the RMS
residual the true payload leaves on each actuator (what ``a rigid payload
explains it`` is judged against). Not a test: numbers to read
(doc/payload.md).
"""

import argparse

import numpy as np
from upspru_dynamics.core.least_squares import residual
from upspru_dynamics.core.model import RobotModel
from upspru_dynamics.core.payload import Payload
from upspru_dynamics.core.regressor import PLATFORM
from upspru_dynamics.core.state import PlatformState, WIDTH
from upspru_dynamics.logic import motion_file
from upspru_dynamics.logic.dynamics_node_parameters import DEFAULTS as CONTROLLER
from upspru_dynamics.logic.payload_supervisor import PayloadSupervisor
from upspru_dynamics.logic.plant_node_parameters import DEFAULTS as PLANT
from upspru_dynamics.logic.plant_server import Command, PlantServer

RATE = 1000.0                       # [Hz]
HOLD = 2.0                          # [s] at rest before the motion
UPDATE_EVERY = 100                  # samples per update of the estimate (10 Hz)
FIRST = {'payload.mass': 1.5, 'payload.com': [0.03, -0.02, 0.05],
         'payload.inertia': [0.01, 0.012, 0.015]}
BOTH = {'payload.mass': 2.3, 'payload.com': [0.01, 0.0, 0.06],
        'payload.inertia': [0.015, 0.016, 0.018]}


def within(state, mass, com, load):
    """Whether an update's estimate is applied and within 2 % and 2 mm of ``load``."""
    return state == 'applied' and abs(mass - load['payload.mass']) <= \
        0.02 * load['payload.mass'] and np.abs(com - load['payload.com']).max() <= 0.002


def settled(log, since, until, load):
    """Return the time [s] after ``since`` from which every update is within bounds, or None."""
    start = None
    for now, state, mass, com, _ in log:
        if since <= now < until:
            ok = within(state, mass, com, load)
            start = (start if start is not None else now) if ok else None
    return None if start is None else start - since


def run(args):
    """Step the loop; return the log (time [s], state, mass, COM, reason) per update."""
    robot = RobotModel.default()
    t, rows = motion_file.back_and_forth(*motion_file.reference_motion(RATE))
    period = t[-1] + 1.0 / RATE
    plant_values = dict(PLANT, **FIRST, **{'noise.position': 2e-7, 'noise.effort': 2e-4,
                                           'noise.seed': args.seed})
    plant = PlantServer(robot, plant_values['initial_pose'], plant_values)
    payload = PayloadSupervisor(robot, dict(CONTROLLER, **{'payload.estimate': True,
                                                           'payload.adapt': True}))
    truth = Payload.of(BOTH['payload.mass'], BOTH['payload.com'], BOTH['payload.inertia'])
    state = np.zeros(WIDTH)
    log, batch = [], []
    for k in range(int(round(args.seconds * RATE))):
        now = k / RATE
        motion = now - HOLD
        row = rows[0] if motion < 0 else rows[int(round((motion % period) * RATE)) % len(rows)]
        state[:row.shape[0]] = row
        stamp = int(round(now * 1e9))
        if k == int(round(args.put_on * RATE)):
            plant.configure(dict(plant_values, **BOTH))
        solution = payload.feed.solve(PlatformState.from_array(state), stamp, False)
        payload.served(stamp, state)
        out = plant.command(Command(stamp, None, solution.q.tolist(), solution.qd.tolist(),
                                    solution.tau.tolist()))
        payload.measured(stamp, out.effort, out.q if args.positions else None)
        if args.trace and now >= args.put_on:
            batch.append((state.copy(), out.effort))
        if k % UPDATE_EVERY == UPDATE_EVERY - 1:
            payload.update()
            mass, _, com = payload.estimator.summary()
            log.append((now, payload.state, mass, np.array(com), payload.estimator.reason))
            if batch:
                trace(robot, batch, truth, now)
                batch = []
    return log


def trace(robot, batch, truth, now):
    """Print the RMS residual the true payload leaves on one update's samples [N m]."""
    states = PlatformState.from_array(np.array([s for s, _ in batch]))
    full, _ = robot.regressor(states)
    r = np.array([e for _, e in batch]) - full @ robot.parameter_vector()
    left = np.sqrt(np.mean(residual(full[..., PLATFORM], r, truth.standard()) ** 2, axis=0))
    print(f'  {now:6.2f} s: the true payload leaves {np.array2string(left, precision=6)} N m')


def main():
    """Parse the options, step the loop, print."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[1])
    parser.add_argument('--seconds', type=float, default=20.0, help='length [s] (default 20)')
    parser.add_argument('--put-on', type=float, default=9.0,
                        help='when the second load is put on [s] (default 9)')
    parser.add_argument('--seed', type=int, default=3, help="the noise's seed (default 3)")
    parser.add_argument('--verbose', action='store_true', help='the estimate every 0.5 s')
    parser.add_argument('--positions', action='store_true',
                        help="the joint states' positions to the estimate too (the rows at the "
                        'measured acceleration; dynamics_node does not pass them yet)')
    parser.add_argument('--trace', action='store_true',
                        help="after the put-on, the true payload's residual per update")
    args = parser.parse_args()
    log = run(args)
    found = settled(log, HOLD, args.put_on, FIRST)
    followed = settled(log, args.put_on, float('inf'), BOTH)
    text = (lambda v: 'never' if v is None else f'{v:.1f} s')
    print(f'seed {args.seed}: the first load found {text(found)} after the motion starts; '
          f'the second followed {text(followed)} after it was put on')
    if args.verbose:
        for now, state, mass, com, reason in log[4::5]:
            print(f'{now:6.2f} s {state:10s} {mass:.4f} kg COM {np.round(com * 1e3, 2)} mm '
                  f'{reason[:80]}')


if __name__ == '__main__':
    main()
