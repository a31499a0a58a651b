"""An integrator's topic-level test with upspru_dynamics.testing (doc/testing.md shows it)."""

import os
import signal
import subprocess
import sys

import numpy as np
from upspru_dynamics import PlatformState, RobotModel
from upspru_dynamics.testing import TopicPeer

DOMAIN = 55 + int(os.environ.get('UPSPRU_TEST_DOMAIN_OFFSET', '0'))  # a domain of its own


def test_dynamics_node_answers_a_setpoint_with_the_cores_command():
    env = dict(os.environ, ROS_DOMAIN_ID=str(DOMAIN))
    node = subprocess.Popen([sys.executable, '-m', 'upspru_dynamics.nodes.dynamics_node',
                             '--ros-args', '-r', '__ns:=/example'], env=env)
    try:
        with TopicPeer('/example', DOMAIN) as peer:
            assert peer.wait_matched(), 'dynamics_node not found'
            state = PlatformState(position=(0, 0, 0.45),
                                  orientation=(0, 0, 0.0871557, 0.9961947))  # yaw 10 deg
            peer.send(state.data, stamp_ns=1_000_000_000)
            command = peer.wait_command(1_000_000_000)
            assert command is not None, peer.explain()
            expected = RobotModel.default().solve(state)
            np.testing.assert_allclose(command.position, expected.q, atol=1e-9)
            np.testing.assert_allclose(command.effort, expected.tau, atol=1e-9)
    finally:
        node.send_signal(signal.SIGINT)
        assert node.wait(10) == 0
# (doc/testing.md shows the lines above, from the imports on)


def test_the_doc_shows_this_example():
    from pathlib import Path
    here = Path(__file__).read_text()
    example = here[here.index('import os'):here.index('# (doc/testing.md shows')]
    doc = (Path(__file__).resolve().parents[2] / 'doc' / 'testing.md').read_text()
    assert example.strip() in doc, 'doc/testing.md example differs from ' + __file__
