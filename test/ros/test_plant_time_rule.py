"""
plant_node's time rule over real DDS, against our own loop (not ``ServoLoop``).

On a command stamped t the plant integrates from its time to t under the
torque the drives took at the previous command (held), then takes the new
torque from the new command at its q, qd at t; ``joint_states`` stamped t
carries q, qd at t and that new torque. Our loop: RK4 of
``model.forward_dynamics``, q and qd from the conftest ``Reference``, the
drive law written out. Each command differs from the one before, at uneven
intervals, one at a time (each answered before the next).
"""

import math

from devkit import harness, plant_peer, reference_loop
import numpy as np
import pytest
from upspru_dynamics import PlatformState, RobotModel

DOMAIN = 'plant_time_rule'
NS = '/test_plant_time_rule'
T0 = 2_000_000_000_000          # first stamp [ns]
KP, KD, LIMIT = 0.09, 6.6e-4, 1.0
Z0 = 0.42


@pytest.fixture(scope='module')
def prefix():
    """Build the package once for this module; its install prefix."""
    return harness.install_prefix()


def test_joint_states_follow_the_held_torque_rule(prefix, helpers):
    """Six different commands: joint_states q, qd, effort as our loop, to 1e-9."""
    model = RobotModel.default()
    ref = helpers.Reference(model.parameters)
    quat0 = helpers.euler_quat(math.radians(-5), math.radians(5), math.radians(10))
    pose = '[' + ', '.join(repr(float(v)) for v in [Z0, *quat0]) + ']'
    proc = harness.NodeProcess(
        [harness.executable(prefix, 'plant_node'), '--ros-args', '-r', f'__ns:={NS}',
         '-p', 'diagnostics_rate:=20.0', '-p', f'initial_pose:={pose}',
         '-p', f'drive.kp:={KP}', '-p', f'drive.kd:={KD}', '-p', f'drive.torque_limit:={LIMIT}',
         '-p', 'use_feedforward:=true'],
        env=harness.ros_env(DOMAIN, prefix))
    with plant_peer.matched(proc, DOMAIN, NS) as peer:
        y = np.concatenate([[Z0], quat0 / np.linalg.norm(quat0), np.zeros(4)])
        q0 = ref.ik(Z0, quat0)
        tau_g = model.solve(PlatformState(position=(0, 0, Z0), orientation=quat0)).tau
        rows = [
            (0, (5e-4, 0.0, 0.0, 0.0), (0.0, 0.0, 0.0, 0.0), (0.0, 0.0, 0.0, 0.0)),
            (2_000_000, (-3e-4, 2e-4, -1e-4, 3e-4), (0.01, 0.0, -0.01, 0.005),
             (0.03, -0.02, 0.01, 0.0)),
            (3_000_000, (8e-4, -2e-4, 2e-4, 0.0), (0.0, 0.02, 0.0, 0.0),
             (-0.04, 0.0, 0.02, -0.01)),
            (3_700_000, (0.0, 4e-4, 3e-4, -3e-4), (-0.02, 0.0, 0.0, 0.01),
             (0.0, 0.015, -0.03, 0.02)),
            (5_200_000, (2e-4, 0.0, -4e-4, 1e-4), (0.0, -0.01, 0.0, 0.0),
             (0.05, -0.01, 0.0, 0.0)),
            (6_200_000, (-2e-4, -1e-4, 0.0, 2e-4), (0.0, 0.0, 0.0, 0.0),
             (0.0, 0.0, 0.0, 0.0)),
        ]
        held, last = None, None
        for offset, dq, qd_cmd, dff in rows:
            q_cmd, tau_ff = q0 + np.asarray(dq), tau_g + np.asarray(dff)
            msg = peer.step(T0 + offset, q_cmd, qd_cmd, tau_ff)
            assert msg is not None, f'no joint state for stamp offset {offset}\n' + proc.output()
            if held is not None:
                y = reference_loop.integrate(model, y, held, (offset - last) * 1e-9)
            last = offset
            z, quat = y[reference_loop.Z], y[reference_loop.QUAT]
            q = ref.ik(z, quat)
            qd = ref.jacobian(z, quat) @ np.concatenate([[y[reference_loop.VZ]],
                                                         y[reference_loop.OMEGA]])
            held = np.clip(tau_ff + KP * ref.G * (q_cmd - q) + KD * ref.G * (np.asarray(qd_cmd)
                                                                             - qd),
                           -LIMIT, LIMIT)
            assert np.abs(np.asarray(msg.position) - q).max() <= 1e-10, (offset, msg.position)
            assert np.abs(np.asarray(msg.velocity) - qd).max() <= 1e-9, (offset, msg.velocity)
            assert np.abs(np.asarray(msg.effort) - held).max() <= 1e-9, (offset, msg.effort)
        assert np.abs(held).max() < LIMIT
