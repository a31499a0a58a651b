"""
dynamics_node and plant_node as managed (lifecycle) nodes over lifecycle_msgs.

With ``autostart: false`` a node waits unconfigured; every transition of
lifecycle_msgs is driven through the standard ``~/change_state`` and
checked with ``~/get_state``: configure (a failing one: an unreadable
model answers false, the node stays unconfigured and alive), activate,
deactivate, cleanup, shutdown from each primary state (the process exits
0), and transitions the state does not offer (refused, node alive).
Inactive, nothing is served and setpoints are counted.
"""

from contextlib import contextmanager
import time

from devkit import expected, harness
from lifecycle_msgs.msg import State, Transition
from lifecycle_msgs.srv import ChangeState, GetState
import numpy as np
import pytest
from rclpy.parameter import Parameter
from sensor_msgs.msg import JointState
from upspru_dynamics import RobotModel
from upspru_dynamics.testing import reliable

DOMAIN = 'lifecycle'
NAMES = ['act0', 'act1', 'act2', 'act3']
WIRING = ('command_publishers', 'joint_states_subscribers')


@pytest.fixture(scope='module')
def prefix():
    return harness.install_prefix()


def start(prefix, exe, ns, *args):
    return harness.NodeProcess([harness.executable(prefix, exe), '--ros-args', '-r',
                                f'__ns:={ns}', '-p', 'autostart:=false', '-p',
                                'diagnostics_rate:=20.0', *args],
                               env=harness.ros_env(DOMAIN, prefix))


@contextmanager
def running(prefix, exe, ns, *args, **peer_options):
    """
    Start ``exe`` unconfigured in ``ns`` (``start``) and a peer; yield (process, peer).

    At the end the peer closes and the process stops: it must exit 0, no traceback.
    """
    proc = start(prefix, exe, ns, *args)
    peer = harness.Peer(DOMAIN, ns, **peer_options)
    try:
        yield proc, peer
    finally:
        peer.close()
        code = proc.stop()
    assert code == 0 and 'Traceback' not in proc.output(), proc.output()


class Lifecycle:
    """The lifecycle services of one node, called from a peer."""

    def __init__(self, peer, ns, node):
        self.client = harness.ParameterClient(peer, ns, node_name=node)

    def state(self):
        return self.client.call(GetState, 'get_state', GetState.Request()).current_state.label

    def change(self, transition_id=0, label=''):
        request = ChangeState.Request(transition=Transition(id=transition_id, label=label))
        return self.client.call(ChangeState, 'change_state', request, attempts=1).success


def wait_exit(proc, timeout=10.0):
    end = time.monotonic() + timeout
    while proc.alive() and time.monotonic() < end:
        time.sleep(0.05)
    return None if proc.alive() else proc.proc.returncode


def shut_down(life, proc, transition):
    """Shut the node down by ``transition``: finalized, its process exits 0."""
    assert life.change(transition)
    assert wait_exit(proc) == 0, proc.output()


def status_of(peer, name, predicate, timeout=5.0):
    mark = peer.status_mark()
    return peer.wait_status(lambda s: s.name == name and predicate(harness.key_values(s)),
                            timeout=timeout, start=mark)


def test_dynamics_node_every_transition(prefix):
    ns = '/test_lifecycle_dynamics'
    with running(prefix, 'dynamics_node', ns, '-p',
                 'model_file:=/nonexistent/robot.yaml') as (proc, peer):
        life = Lifecycle(peer, ns, 'dynamics_node')
        assert life.state() == 'unconfigured', proc.output()
        # not offered in this state: refused, the node lives on
        assert not life.change(Transition.TRANSITION_ACTIVATE)
        assert not life.change(label='deactivate')
        assert proc.alive() and life.state() == 'unconfigured'
        # configure fails (unreadable model): false, logged, still unconfigured and alive
        assert not life.change(Transition.TRANSITION_CONFIGURE)
        assert life.state() == 'unconfigured' and proc.alive()
        assert 'configure failed' in proc.output() and "'model_file'" in proc.output()
        client = harness.ParameterClient(peer, ns)
        client.set_ok('model_file', '')
        assert life.change(Transition.TRANSITION_CONFIGURE)
        assert life.state() == 'inactive'
        assert peer.wait_matched(), proc.output()
        model = RobotModel.default()
        row = expected.pose_row(0.45, 10.0)
        stamp = 1_000_000_000_000
        # inactive: nothing served, setpoints counted
        for k in range(3):
            peer.send(row, stamp + k)
        assert peer.wait_command(stamp + 2, timeout=1.0) is None
        status = status_of(peer, 'dynamics_node: singularity watchdog',
                           lambda v: v['setpoints_inactive'] == '3')
        assert status is not None, peer.explain(proc)
        assert harness.key_values(status)['lifecycle_state'] == 'inactive'
        # active: served
        assert life.change(Transition.TRANSITION_ACTIVATE) and life.state() == 'active'
        peer.send(row, stamp + 10)
        expected.assert_command(peer.wait_command(stamp + 10), expected.solve_row(model, row))
        status = status_of(peer, 'dynamics_node: singularity watchdog',
                           lambda v: v['lifecycle_state'] == 'active')
        assert status is not None and harness.key_values(status)['commands_published'] == '1'
        assert not life.change(Transition.TRANSITION_CONFIGURE)        # not from active
        # deactivate: inactive again
        assert life.change(Transition.TRANSITION_DEACTIVATE) and life.state() == 'inactive'
        peer.send(row, stamp + 20)
        assert peer.wait_command(stamp + 20, timeout=1.0) is None
        assert status_of(peer, 'dynamics_node: singularity watchdog',
                         lambda v: v['setpoints_inactive'] == '4') is not None
        # cleanup: unconfigured, its topics gone
        assert life.change(Transition.TRANSITION_CLEANUP) and life.state() == 'unconfigured'
        assert harness.wait_for(lambda: peer.pubs[0].get_subscription_count() == 0, 10.0)
        # configure, activate again: serving as before
        assert life.change(Transition.TRANSITION_CONFIGURE)
        assert life.change(Transition.TRANSITION_ACTIVATE) and life.state() == 'active'
        assert peer.wait_matched(), proc.output()
        peer.send(row, stamp + 30)
        assert peer.wait_command(stamp + 30) is not None, peer.explain(proc)
        # shutdown from active: finalized, the process exits 0
        shut_down(life, proc, Transition.TRANSITION_ACTIVE_SHUTDOWN)


def test_plant_node_every_transition(prefix):
    ns = '/test_lifecycle_plant'
    with running(prefix, 'plant_node', ns, command_topic='joint_states') as (proc, peer):
        pub = peer.node.create_publisher(JointState, 'actuator/command', reliable(100))
        life = Lifecycle(peer, ns, 'plant_node')
        assert life.state() == 'unconfigured', proc.output()
        assert not life.change(Transition.TRANSITION_CLEANUP) and proc.alive()
        assert life.change(Transition.TRANSITION_CONFIGURE) and life.state() == 'inactive'
        assert harness.wait_for(lambda: pub.get_subscription_count() > 0
                                and peer.command_sub.get_publisher_count() > 0
                                and harness.plant_sees_peer(peer.statuses, WIRING), 15.0), \
            proc.output()

        def send(stamp):
            msg = JointState(name=NAMES, position=[0.4] * 4, velocity=[0.0] * 4,
                             effort=[0.0] * 4)
            msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(stamp, 10 ** 9)
            pub.publish(msg)

        t0 = 1_000_000_000_000
        send(t0)
        assert peer.wait_command(t0, timeout=1.0) is None
        status = status_of(peer, 'plant_node: plant', lambda v: v['commands_inactive'] == '1')
        assert status is not None, peer.explain(proc)
        assert harness.key_values(status)['lifecycle_state'] == 'inactive'
        assert life.change(Transition.TRANSITION_ACTIVATE) and life.state() == 'active'
        send(t0 + 1_000_000)
        state = peer.wait_command(t0 + 1_000_000)
        assert state is not None and np.all(np.isfinite(state.position)), peer.explain(proc)
        assert life.change(Transition.TRANSITION_DEACTIVATE) and life.state() == 'inactive'
        send(t0 + 2_000_000)
        assert peer.wait_command(t0 + 2_000_000, timeout=1.0) is None
        # shutdown from inactive
        shut_down(life, proc, Transition.TRANSITION_INACTIVE_SHUTDOWN)


def test_shutdown_from_unconfigured_and_autostart(prefix):
    ns = '/test_lifecycle_unconfigured'
    proc = start(prefix, 'plant_node', ns)
    auto = harness.NodeProcess([harness.executable(prefix, 'dynamics_node'), '--ros-args',
                                '-r', f'__ns:={ns}_auto'], env=harness.ros_env(DOMAIN, prefix))
    peer = harness.Peer(DOMAIN, ns)
    try:
        assert Lifecycle(peer, f'{ns}_auto', 'dynamics_node').state() == 'active'
        life = Lifecycle(peer, ns, 'plant_node')
        assert life.state() == 'unconfigured'
        shut_down(life, proc, Transition.TRANSITION_UNCONFIGURED_SHUTDOWN)
        assert State.PRIMARY_STATE_FINALIZED == 4
    finally:
        peer.close()
        codes = proc.stop(), auto.stop()
    assert codes == (0, 0), proc.output() + auto.output()
    assert 'Traceback' not in proc.output() + auto.output()


def test_run_time_parameters_while_unconfigured_are_checked(prefix):
    ns = '/test_lifecycle_parameters'
    with running(prefix, 'dynamics_node', ns) as (proc, peer):
        client = harness.ParameterClient(peer, ns)
        assert not client.try_set('markers.rate', 101.0).successful
        assert not client.set_atomically(Parameter('watchdog.error_threshold', value=0.5)) \
            .successful
        client.set_ok('markers.rate', 5.0)
        life = Lifecycle(peer, ns, 'dynamics_node')
        assert life.change(label='configure') and life.state() == 'inactive'
        assert life.change(label='activate') and life.state() == 'active'
        assert proc.alive()
