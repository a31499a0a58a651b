"""
dynamics_node's declared payload at topic level: set at run time, ramped, refused, reset.

Through the node's parameter services, as ``ros2 param set`` would: a bad
``payload.*`` value is refused naming it and the payload served on is the
old one; a new declared payload is ramped over ``payload.transition_time``
of setpoint stamps, from the first setpoint served after the change (the
torque the straight line between the two robots' torques, doc/payload.md),
then served exactly; the status says what is fed forward; ``~/payload/reset``
without an estimate says so. Expected torques come from the core's
``RobotModel.with_payload(...).solve``, solved here.
"""

from devkit import expected, harness
import numpy as np
import pytest
from rclpy.parameter import Parameter
from std_srvs.srv import Trigger
from upspru_dynamics import RobotModel
from upspru_dynamics.core.payload import Payload
from upspru_dynamics.core.trajectory import reference_example

DOMAIN, NS = 'payload_node', '/test_payload_node'
DEFAULT = RobotModel.default()
ROW = reference_example()(np.array([1.7])).data[0]        # moving: every cause acts
RAMP = 0.2                                                  # [s] payload.transition_time
MS = 1_000_000


@pytest.fixture(scope='module')
def served():
    """dynamics_node (built-in defaults, sync exact) and a peer with its parameter client."""
    prefix = harness.install_prefix()
    proc = harness.NodeProcess([harness.executable(prefix, 'dynamics_node'), '--ros-args',
                                '-r', f'__ns:={NS}'], env=harness.ros_env(DOMAIN, prefix))
    with harness.peer_of(proc, DOMAIN, NS) as peer:
        peer.params = harness.ParameterClient(peer, NS)
        peer.now = next(expected.stamp_counter())      # the last stamp used [ns]
        yield peer
        assert peer.proc.alive(), peer.proc.output()
    assert 'Traceback' not in peer.proc.output(), peer.proc.output()


def later(peer, ns=MS):
    """Return a stamp ``ns`` after the last one used (and use it)."""
    peer.now += ns
    return peer.now


def serve(peer, stamp):
    """Send the row with ``stamp`` [ns]; its command's effort (4,), or fail."""
    peer.send(ROW, stamp)
    command = peer.wait_command(stamp, 5.0)
    assert command is not None, peer.explain(peer.proc)
    return np.array(command.effort)


def torque(payload):
    """Return the torque the node owes for ROW with ``payload`` declared (4,) [N m]."""
    return expected.solve_row(DEFAULT.with_payload(payload), ROW).tau


@pytest.mark.parametrize('name, value, problem', [
    ('payload.mass', -1.0, 'out of range'),       # the descriptor's range: rclpy's reason
    ('payload.inertia', [0.001, 0.001, 0.01], 'triangle inequality'),
    ('payload.com', [0.0, 0.0], '3 finite numbers'),
    ('payload.memory', 0.0, '> 0'),
    ('payload.rate', 500.0, 'out of range'),
    ('payload.transition_time', -1.0, 'out of range'),
])
def test_a_bad_payload_value_is_refused_naming_it_and_the_old_serves_on(
        served, name, value, problem):
    before = served.params.get(name)[0]
    result = served.params.try_set(name, value)
    assert not result.successful, f'{name} = {value!r} accepted'
    assert name in result.reason and problem in result.reason, result.reason
    assert served.params.get(name)[0] == before
    np.testing.assert_allclose(serve(served, later(served)), torque(Payload.of(0.0)), rtol=0,
                               atol=1e-9)


def test_a_declared_payload_is_ramped_in_then_served_exactly(served):
    """1.5 kg off-centre set at run time: the straight line over 0.2 s of stamps, then exact."""
    params, none = served.params, Payload.of(0.0)
    load = Payload.of(1.5, [0.03, -0.02, 0.05], [0.01, 0.012, 0.015])
    params.set_ok('payload.transition_time', RAMP)
    try:
        np.testing.assert_allclose(serve(served, later(served)), torque(none), rtol=0,
                                   atol=1e-9)
        for name, value in (('payload.mass', 1.5), ('payload.com', [0.03, -0.02, 0.05]),
                            ('payload.inertia', [0.01, 0.012, 0.015])):
            params.set_ok(name, value)             # each a change, all ramped from the next
        first = later(served, 100 * MS)            # the ramp's first stamp
        old, new = torque(none), torque(load)
        assert np.abs(new - old).min() > 1e-4      # the payload tells apart on every actuator
        efforts = []
        for k in range(0, 9):                      # 0, 30, ..., 240 ms into the ramp
            stamp = first + k * 30 * MS
            served.now = stamp
            share = min(k * 30 * MS / (RAMP * 1e9), 1.0)
            effort = serve(served, stamp)
            efforts.append(effort)
            np.testing.assert_allclose(effort, old + share * (new - old), rtol=0, atol=1e-9,
                                       err_msg=f'{k * 30} ms into the ramp')
        steps = np.abs(np.diff(efforts, axis=0)).max(axis=0)
        assert np.all(steps <= np.abs(new - old) * 30 * MS / (RAMP * 1e9) + 1e-9), steps
        status = served.wait_status(lambda s: harness.key_values(s).get('payload_mass')
                                    == '1.5', start=0)
        assert status is not None, served.explain(served.proc)
        assert harness.key_values(status)['payload_state'] == 'declared'
        np.testing.assert_allclose(serve(served, later(served, 1000 * MS)), new, rtol=0,
                                   atol=1e-9)
    finally:                                       # all at once (mass 0 with inertia: no body)
        result = params.set_atomically(*(Parameter(name, value=value) for name, value in (
            ('payload.mass', 0.0), ('payload.com', [0.0, 0.0, 0.0]),
            ('payload.inertia', [0.0, 0.0, 0.0]), ('payload.transition_time', 0.0))))
        assert result.successful, result.reason
    np.testing.assert_allclose(serve(served, later(served, 100 * MS)), torque(none), rtol=0,
                               atol=1e-9)


def test_reset_without_an_estimate_says_so(served):
    response = served.params.call(Trigger, 'payload/reset', Trigger.Request())
    assert not response.success and 'payload.estimate is false' in response.message
