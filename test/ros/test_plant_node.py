"""
plant_node over real DDS: the core's simulation, bad input, parameters.

Commands come from a test publisher, one at a time (each answered before the
next), so the run is deterministic and compared with ``simulation.simulate``
of the same commands.
"""

import math

from devkit import harness, plant_peer
import numpy as np
import pytest
from upspru_dynamics import RobotModel
from upspru_dynamics.core.simulation import PlantIndex, simulate
from upspru_dynamics.core.trajectory import reference_example

DOMAIN = 'plant_node'
NS = '/test_plant_node'
NAMES = list(plant_peer.NAMES)
T0 = 1_000_000_000_000          # first stamp [ns]


@pytest.fixture(scope='module')
def prefix():
    return harness.install_prefix()


def start_plant(prefix, namespace, *ros_args):
    return harness.NodeProcess([harness.executable(prefix, 'plant_node'), '--ros-args',
                                '-r', f'__ns:={namespace}', '-p', 'diagnostics_rate:=20.0',
                                *ros_args], env=harness.ros_env(DOMAIN, prefix))


@pytest.fixture
def plant(prefix, request):
    ns = f'{NS}_{request.node.name.split("[")[0][5:]}'
    with plant_peer.matched(start_plant(prefix, ns), DOMAIN, ns) as peer:
        yield peer


def test_joint_states_match_the_core_simulation(plant):
    model = RobotModel.default()
    t, states = reference_example().sample(1000)
    n = 600
    t, states = t[:n], states[:n]
    sol = model.solve_batch(states, parts=False)
    got_q, got_tau, got_qd = [], [], []
    for k in range(n):
        msg = plant.step(T0 + k * 1_000_000, sol.q[k], sol.qd[k], sol.tau[k])
        assert msg is not None, f'no joint state for command {k}\n' + plant.proc.output()
        assert list(msg.name) == NAMES
        got_q.append(msg.position)
        got_qd.append(msg.velocity)
        got_tau.append(msg.effort)
    core = simulate(model, t, states)
    assert np.abs(np.array(got_q) - core.q).max() <= 1e-9
    pose = plant.poses.get(T0 + (n - 1) * 1_000_000)
    assert pose is not None and pose.header.frame_id == 'base'
    p, o = pose.pose.position, pose.pose.orientation
    assert (p.x, p.y) == (0.0, 0.0)
    pose_error = np.array([p.z, o.x, o.y, o.z, o.w]) - core.plant[-1, PlantIndex.POSE]
    assert np.abs(pose_error).max() <= 1e-9
    assert np.abs(np.array(got_tau) - core.tau).max() <= 1e-9
    assert np.abs(np.array(got_qd)).max() > 0.0
    status = plant.status(lambda v: v['steps'] == str(n))
    assert status is not None, plant.peer.explain(plant.proc)
    values = harness.key_values(status)
    assert values['commands_received'] == str(n) and values['commands_ignored'] == '0'
    assert float(values['time']) == pytest.approx((T0 + (n - 1) * 1_000_000) * 1e-9, abs=1e-9)
    assert float(values['step_time_median_ms']) > 0.0


def test_bad_commands_are_ignored_and_counted(plant):
    model = RobotModel.default()
    state = reference_example()(np.array([0.0]))[0]
    sol = model.solve(state)
    q, qd, tau = sol.q, sol.qd, sol.tau
    assert plant.step(T0, q, qd, tau) is not None
    stamp = T0 + 10_000_000
    bad = [
        ({'q': [math.nan, *q[1:]]}, 'non-finite position'),
        ({'effort': [0.0, math.inf, 0.0, 0.0]}, 'non-finite effort'),
        ({'names': ['act0', 'act1', 'act2', 'wrong']}, 'are not the joints'),
        ({'names': NAMES[:3], 'q': q[:3], 'qd': qd[:3], 'effort': tau[:3]},
         'are not the joints'),
        ({'qd': qd[:2]}, 'velocity has 2 values'),
        ({'stamp': T0 - 1_000_000}, 'before the plant time'),
    ]
    for count, (change, reason) in enumerate(bad, start=1):
        args = {'stamp': stamp, 'q': q, 'qd': qd, 'effort': tau, 'names': NAMES}
        args.update(change)
        plant.send(args['stamp'], args['q'], args['qd'], args['effort'], args['names'])
        status = plant.status(lambda v: v['commands_ignored'] == str(count))
        assert status is not None, (reason, plant.peer.explain(plant.proc))
        assert reason in harness.key_values(status)['reason'], reason
    assert not plant.peer.wait_command(stamp, timeout=0.2)
    # a jump over max_gap (0.5 s) restarts the clock without integrating the gap
    first = plant.peer.commands[T0]
    jump = T0 + 2_000_000_000
    after = plant.step(jump, q, qd, tau)
    assert after is not None and np.allclose(after.position, first.position, atol=1e-12)
    status = plant.status(lambda v: v['clock_restarts'] == '1')
    assert status is not None, plant.peer.explain(plant.proc)
    values = harness.key_values(status)
    assert values['steps'] == '2' and values['commands_ignored'] == str(len(bad))
    # still alive, finite, and serving
    nxt = plant.step(jump + 1_000_000, q, qd, tau)
    assert nxt is not None and np.all(np.isfinite(nxt.position)) and plant.proc.alive()
    # an interval over max_hold (1.5 ms): integrated, but counted and said (commands missing)
    assert plant.step(jump + 11_000_000, q, qd, tau) is not None
    status = plant.status(lambda v: v['gaps'] == '1')
    assert status is not None, plant.peer.explain(plant.proc)
    values = harness.key_values(status)
    assert values['longest_hold_ms'] == '10.000' and values['commands_lost'] == '0'
    assert values['clock_restarts'] == '1' and values['steps'] == '4'


def test_run_time_parameters(plant):
    client = harness.ParameterClient(plant.peer, plant.peer.node.get_namespace(),
                                     node_name='plant_node')
    result = client.try_set('drive.kp', -1.0)
    assert not result.successful and 'drive.kp' in result.reason and '0.0' in result.reason
    result = client.try_set('joint_names', ['a', 'a', 'b', 'c'])
    assert not result.successful and 'joint_names' in result.reason
    result = client.try_set('payload.inertia', [0.001, 0.001, 0.01])      # no rigid body
    assert not result.successful and 'payload.inertia' in result.reason, result.reason
    assert 'triangle inequality' in result.reason, result.reason
    status = plant.status(lambda v: v['parameters_rejected'] == '3')
    assert status is not None, plant.peer.explain(plant.proc)
    client.set_ok('drive.kp', 0.05)
    client.set_ok('use_feedforward', False)
    assert client.get('drive.kp', 'use_feedforward') == [0.05, False]
    # the new gain and no feedforward act: the torque is the P term alone
    q = np.array([0.4, 0.4, 0.4, 0.4])
    state = plant.step(T0, q + 0.001, [0.0] * 4, [0.3] * 4)
    assert state is not None
    transmission = RobotModel.default().transmission
    expected = 0.05 * transmission * (q + 0.001 - np.array(state.position))
    assert np.allclose(state.effort, np.clip(expected, -1, 1), atol=1e-12)


def run_with(prefix, tmp_path, params, timeout=20.0):
    return harness.run_with_params(prefix, 'plant_node', params, tmp_path, DOMAIN, f'{NS}_startup',
                                   timeout)


@pytest.mark.parametrize('params, name', [
    ({'drive': {'kp': -0.1}}, 'drive.kp'),
    ({'drive': {'kd': float('nan')}}, 'drive.kd'),
    ({'drive': {'torque_limit': 0.0}}, 'drive.torque_limit'),
    ({'max_gap': -1.0}, 'max_gap'),
    ({'initial_pose': [0.4, 0.0, 0.0, 0.5, 0.5]}, 'initial_pose'),
    ({'initial_pose': [0.4, 0.0, 0.0]}, 'initial_pose'),
    ({'model_file': '/nonexistent/robot.yaml'}, 'model_file'),
    ({'joint_names': ['a', 'b', 'b', 'c']}, 'joint_names'),
    ({'diagnostics_rate': 0.0}, 'diagnostics_rate'),
    ({'use_feedforward': 'yes'}, 'use_feedforward'),
    ({'payload': {'mass': -1.0}}, 'payload.mass'),
    ({'payload': {'inertia': [0.001, 0.001, 0.01]}}, 'payload.inertia'),
    ({'payload': {'com': [0.0, 0.0]}}, 'payload.com'),
])
def test_invalid_parameter_at_start_up(prefix, tmp_path, params, name):
    code, output = run_with(prefix, tmp_path, params)
    assert code == 2, output
    assert f"'{name}'" in output and 'allowed' in output, output
    assert 'Traceback' not in output, output
