"""
The payload demo (``make payload-demo``): the closed loop at 1 kHz learning what it carries.

1. plant_node carries 1.5 kg off-centre (its ``payload.*``), with a drive's
   noise on its joint states (2e-7 m, 2e-4 N m);
2. dynamics_node declares nothing, estimates the payload from the efforts
   and feeds it forward once it trusts it (``payload.estimate``,
   ``payload.adapt``);
3. midway a second load is put on (the plant's parameters set at run time:
   2.3 kg in all);
4. once a second: the estimate against the truth and the tracking error
   (RMS of q - q_cmd over that second, the plant's joint state against the
   command of the same stamp).

Prints a line a second and a summary; ``--seconds`` the length (default 30).
"""

import argparse
import sys
import time

from devkit import harness
from devkit.loop_harness import ClosedLoop
import numpy as np
from rclpy.parameter import Parameter

DOMAIN = 'bench_payload'
FIRST = {'payload.mass': 1.5, 'payload.com': [0.03, -0.02, 0.05],
         'payload.inertia': [0.01, 0.012, 0.015]}
BOTH = {'payload.mass': 2.3, 'payload.com': [0.01, 0.0, 0.06],
        'payload.inertia': [0.015, 0.016, 0.018]}
NOISE = ['noise.position:=2e-7', 'noise.effort:=2e-4']


def values(status):
    """Return (state, mass, com (3,)) of the controller's status keys."""
    com = status.get('payload_com', '[nan, nan, nan]').strip('[]').split(',')
    return (status.get('payload_state', '-'), float(status.get('payload_mass', 'nan')),
            np.array([float(v) for v in com]))


def tracking(recorder, since_ns):
    """Return the RMS of q - q_cmd over the stamps after ``since_ns`` (4,) [m]."""
    stamps, errors = recorder.errors()
    keep = stamps > since_ns
    return np.sqrt(np.mean(errors[keep] ** 2, axis=0)) if keep.any() else np.full(4, np.nan)


def main():
    """Run the demo; exit code 0."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[1])
    parser.add_argument('--seconds', type=float, default=30.0, help='length [s] (default 30)')
    args = parser.parse_args()
    prefix = harness.install_prefix()
    plant = [f'{k}:={v}' for k, v in FIRST.items()] + NOISE
    with ClosedLoop(prefix, DOMAIN, '/payload_demo', plant_params=plant,
                    controller_params=['payload.estimate:=true',
                                       'payload.adapt:=true']) as loop:
        recorder = loop.recorder
        assert harness.wait_for(lambda: len(recorder.commands) > 10, 30.0), loop.output()
        print(f'{"t [s]":>6}  {"state":>10}  {"mass [kg]":>10}  {"true":>5}  '
              f'{"COM error [mm]":>15}  tracking RMS per actuator [um]')
        start, truth, switched, last = time.monotonic(), FIRST, False, None
        rows = []
        while time.monotonic() - start < args.seconds:
            time.sleep(1.0)
            now = time.monotonic() - start
            if not switched and now >= args.seconds / 2:
                client = harness.ParameterClient(recorder, loop.namespace, 'plant_node')
                result = client.set_atomically(*[Parameter(k, value=v)
                                                 for k, v in BOTH.items()])
                assert result.successful, result.reason
                truth, switched = BOTH, True
                print(f'--- {now:.1f} s: a second load put on: {BOTH["payload.mass"]} kg '
                      'in all')
            newest = max(recorder.commands)
            state, mass, com = values(recorder.last_controller_status())
            error = 1e3 * np.abs(com - truth['payload.com']).max()
            rms = tracking(recorder, last if last is not None else newest - 1_000_000_000)
            last = newest
            rows.append((now, state, mass, truth['payload.mass'], error, rms))
            print(f'{now:6.1f}  {state:>10}  {mass:10.4f}  {truth["payload.mass"]:5.2f}  '
                  f'{error:15.2f}  ' + '  '.join(f'{1e6 * v:8.3f}' for v in rms))
        print(recorder.diagnosis())
    return 0


if __name__ == '__main__':
    sys.exit(main())
