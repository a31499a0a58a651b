"""
plant_node's ~/reset, measurement noise and status hygiene over DDS.

``~/reset`` (std_srvs/Trigger) puts the plant back at initial_pose at rest
with its counters kept; noise is on ``joint_states`` only and the same for
the same seed; the status ``message`` is a stable phrase (the numbers are
in ``reason``) and a level flipping with every command does not flood
``/diagnostics``, while a WARN of one command held back by the change
limiter still reaches it (the status carries the worst level since the last
one published).
"""

import time

from devkit import harness
import numpy as np
import pytest
from sensor_msgs.msg import JointState
from std_srvs.srv import Trigger
from upspru_dynamics import RobotModel
from upspru_dynamics.core.trajectory import reference_example
from upspru_dynamics.logic.plant_node_parameters import DEFAULTS
from upspru_dynamics.testing import reliable

DOMAIN = 'plant_extras'
NAMES = ['act0', 'act1', 'act2', 'act3']
T0 = 1_000_000_000_000
STATUS = 'plant_node: plant'


@pytest.fixture(scope='module')
def prefix():
    return harness.install_prefix()


@pytest.fixture(scope='module')
def commands():
    t, states = reference_example().sample(1000)
    sol = RobotModel.default().solve_batch(states[:200], parts=False)
    return sol.q, sol.qd, sol.tau


#: [s] the plants' stale_timeout here: longer than any pause of these tests.
PAUSE_TOLERATED = 60.0


class Plant:
    """A plant_node process and a peer publishing commands, recording joint states."""

    def __init__(self, prefix, name, *args):
        self.ns = f'/test_plant_extras_{name}'
        # the tests pause between commands for seconds: no 'no commands' WARN meanwhile (the
        # silence has its own tests: test_silence, test_loop_stalls)
        self.proc = harness.NodeProcess(
            [harness.executable(prefix, 'plant_node'), '--ros-args', '-r', f'__ns:={self.ns}',
             '-p', f'stale_timeout:={PAUSE_TOLERATED}', *args],
            env=harness.ros_env(DOMAIN, prefix))
        self.peer = harness.Peer(DOMAIN, self.ns, command_topic='joint_states')
        self.pub = self.peer.node.create_publisher(JointState, 'actuator/command',
                                                   reliable(1000))
        assert harness.wait_for(lambda: self.pub.get_subscription_count() > 0
                                and self.peer.command_sub.get_publisher_count() > 0
                                and harness.plant_sees_peer(
                                    self.peer.statuses,
                                    ('command_publishers', 'joint_states_subscribers')),
                                15.0), self.proc.output()

    def send(self, stamp, q, qd, tau, names=NAMES):
        msg = JointState(name=list(names), position=[float(v) for v in q],
                         velocity=[float(v) for v in qd], effort=[float(v) for v in tau])
        msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(int(stamp), 10 ** 9)
        self.pub.publish(msg)

    def step(self, stamp, q, qd, tau, names=NAMES):
        self.send(stamp, q, qd, tau, names)
        return self.peer.wait_command(int(stamp), timeout=5.0)

    def run(self, commands, n, start=T0):
        q, qd, tau = commands
        return [self.step(start + k * 1_000_000, q[k], qd[k], tau[k]) for k in range(n)]

    def status(self, predicate, timeout=5.0):
        mark = self.peer.status_mark()
        return self.peer.wait_status(lambda s: s.name == STATUS
                                     and predicate(harness.key_values(s)),
                                     timeout=timeout, start=mark)

    def statuses_since(self, mark):
        """Return the plant's statuses from the peer's status index ``mark`` on."""
        with self.peer.lock:
            return [s for s in self.peer.statuses[mark:] if s.name == STATUS]

    def close(self):
        self.peer.close()
        code = self.proc.stop()
        assert code == 0 and 'Traceback' not in self.proc.output(), self.proc.output()

    def __enter__(self):
        return self

    def __exit__(self, kind, *_):
        if kind is None:
            self.close()
        else:                   # the body's error first; stopped all the same
            self.peer.close()
            self.proc.stop()
        return False


def test_reset_puts_the_plant_back_at_rest_counters_kept(prefix, commands):
    with Plant(prefix, 'reset') as plant:
        first = plant.run(commands, 100)
        assert all(m is not None for m in first), plant.proc.output()
        client = harness.ParameterClient(plant.peer, plant.ns, node_name='plant_node')
        response = client.call(Trigger, 'reset', Trigger.Request())
        assert response.success, response.message
        status = plant.status(lambda v: v['resets'] == '1')
        assert status is not None, plant.peer.explain(plant.proc)
        values = harness.key_values(status)
        assert values['steps'] == '100' and values['commands_received'] == '100'
        assert status.message == 'reset to initial_pose'
        # the same commands again, from a new clock: the same joint states as the first time
        again = plant.run(commands, 100, start=T0 + 10 ** 10)
        assert all(m is not None for m in again)
        err = max(np.abs(np.subtract(a.position, b.position)).max() for a, b in zip(first, again))
        assert err <= 1e-12, err
        status = plant.status(lambda v: v['steps'] == '200')
        values = harness.key_values(status)
        assert values['gaps'] == '0' and values['clock_restarts'] == '0', values


def test_noise_on_joint_states_only_same_for_the_same_seed(prefix, commands):
    noise = ['-p', 'noise.position:=1e-5', '-p', 'noise.velocity:=1e-4', '-p',
             'noise.effort:=1e-3', '-p', 'noise.seed:=11']
    runs, poses = [], []
    for name, args in (('noise_a', noise), ('noise_b', noise), ('clean', [])):
        with Plant(prefix, name, *args) as plant:
            from geometry_msgs.msg import PoseStamped
            got = []
            plant.peer.node.create_subscription(PoseStamped, 'sim/platform_pose', got.append,
                                                reliable(1000))
            time.sleep(0.5)
            runs.append(np.array([np.concatenate([m.position, m.velocity, m.effort])
                                  for m in plant.run(commands, 60)]))
            harness.wait_for(lambda: len(got) >= 60, 5.0)
            poses.append(np.array([[m.pose.position.z, m.pose.orientation.w] for m in got]))
    assert np.array_equal(runs[0], runs[1])                      # same seed, same states
    diff = runs[0] - runs[2]
    assert 3e-6 < diff[:, :4].std() < 3e-5 and 3e-4 < diff[:, 8:].std() < 3e-3
    assert poses[0].shape == (60, 2) and np.array_equal(poses[0], poses[2])   # no noise there
    assert DEFAULTS['noise.seed'] == 0


def test_status_message_is_stable_and_changes_are_rate_limited(prefix, commands):
    with Plant(prefix, 'hygiene', '-p', 'diagnostics_rate:=2.0') as plant:
        q, qd, tau = commands
        mark = plant.peer.status_mark()
        start = time.monotonic()
        plant.run(commands, 5)
        good = T0 + 4_000_000
        for k in range(40):                  # good, bad, good, ...: the level flips each time
            if k % 2:
                plant.step(good + 500_000, q[5], qd[5], tau[5], names=['a', 'b', 'c', 'd'])
            else:
                good += 1_000_000            # one period after the last good one: no gap
                plant.step(good, q[5], qd[5], tau[5])
            time.sleep(0.01)
        time.sleep(0.6)
        elapsed = time.monotonic() - start
        statuses = plant.statuses_since(mark)
        messages = {s.message for s in statuses}
        assert messages <= {'ok', 'command ignored', 'waiting for the first command'}, messages
        assert len(statuses) <= 2.0 * elapsed + 4.0 * elapsed + 3, (len(statuses), elapsed)
        ignored = [s for s in statuses if s.message == 'command ignored']
        assert ignored and 'are not the joints' in harness.key_values(ignored[-1])['reason']


def test_a_one_command_warn_inside_the_limiters_window_reaches_diagnostics(prefix, commands):
    q, qd, tau = commands
    # sent at once: an ignored command (a WARN: a change, published at once), then within a
    # few ms, inside the change limiter's window, ok, a WARN (command gap) and ok again
    stamps = [T0 + k * 1_000_000 for k in range(5)] + [T0 + 14_000_000, T0 + 15_000_000]
    with Plant(prefix, 'latched', '-p', 'diagnostics_rate:=2.0') as plant:
        mark = plant.peer.status_mark()
        plant.send(T0 - 1_000_000, q[0], qd[0], tau[0], names=['a', 'b', 'c', 'd'])
        for k, stamp in enumerate(stamps):
            plant.send(stamp, q[k], qd[k], tau[k])
        assert plant.peer.wait_command(stamps[-1], timeout=5.0) is not None
        time.sleep(1.2)                         # two periodic statuses at 2 Hz
        statuses = plant.statuses_since(mark)
        warned = [s for s in statuses if s.message == 'command gap']
        assert warned, [(s.level, s.message) for s in statuses]
        assert warned[0].level == b'\x01'
        assert harness.key_values(warned[0])['reason'].startswith('command gap: 10.000 ms')
        assert statuses[-1].message == 'ok'     # and after it, the level now
