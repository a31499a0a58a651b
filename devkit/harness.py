"""
Process and topic harness of our node tests and benchmarks (needs this checkout).

- ``install_prefix()``: ``colcon build`` of this repository into a temporary
  workspace (once per process), the install prefix of upspru_dynamics;
  ``prefix_of(tree)``: the same of another source tree, e.g. ``worktree(rev)``
  (a git worktree of an older revision, for a bench's baseline);
  ``colcon_build(ws)``: the same build of a workspace already laid out.
- ``executable(prefix, name)``: the path ``ros2 run upspru_dynamics <name>``
  would run (ament index prefix + ``lib/upspru_dynamics/<name>``).
- ``ros_env(domain, prefix)``: the environment a sourced workspace gives,
  on a private ROS_DOMAIN_ID with discovery limited to localhost.
- ``NodeProcess``: one executable as a child process, stopped with SIGINT;
  ``serving(...)``: dynamics_node with given parameters and its matched Peer.
- ``Peer``: the public ``upspru_dynamics.testing.TopicPeer`` (setpoint
  publisher and command recorder, spun in a thread) on a test domain;
  ``peer_of(proc, ...)``: a context with a Peer matched with a process;
  ``run_matched(proc, make_peer, work)``: a program's run against a process
  (its result and the process's exit code).
- ``ParameterClient``: the node's parameter services, called from a Peer.
- ``wait_for(predicate, timeout)``: poll until it holds.

Rows to send and the command the node owes them: ``devkit.expected``; domain
numbers: ``devkit.domains``.
"""

import atexit
from contextlib import contextmanager
import functools
import os
from pathlib import Path
import shutil
import signal
import subprocess
import sys
import tempfile
import time

from upspru_dynamics.testing import (  # noqa: F401 (re-exported)
    counts_all, key_values, level, TopicPeer)

from . import domains

REPO = Path(__file__).resolve().parents[1]
PACKAGE = 'upspru_dynamics'


def domain(domain_id):
    """
    ``domain_id`` (a number, its digits, or a name in ``domains.REGISTRY``) shifted by the offset.

    The offset is ``UPSPRU_TEST_DOMAIN_OFFSET`` (default 0): two checkouts
    testing on one machine at once set different offsets, so their nodes
    never hear each other. A shifted id above ``domains.MAX_DOMAIN`` is refused.
    """
    named = isinstance(domain_id, str) and not domain_id.isdigit()   # '10': a command line's
    base = domains.of(domain_id) if named else int(domain_id)
    shifted = base + int(os.environ.get('UPSPRU_TEST_DOMAIN_OFFSET', '0'))
    if not 0 <= shifted <= domains.MAX_DOMAIN:
        raise ValueError(f'test domain {base} + UPSPRU_TEST_DOMAIN_OFFSET = {shifted} is outside '
                         f'0..{domains.MAX_DOMAIN} (Fast DDS refuses it); use a smaller offset')
    return shifted


@functools.lru_cache(maxsize=None)
def install_prefix():
    """Build the package with colcon into a temporary workspace; return its install prefix."""
    if not (REPO / 'package.xml').is_file():
        raise RuntimeError(f'{REPO} is not the package source (no package.xml)')
    return prefix_of(REPO)


def worktree(rev):
    """Make a git worktree of revision ``rev`` of this checkout (removed at exit); its path."""
    tree = Path(tempfile.mkdtemp(prefix='upspru_rev_')) / 'tree'
    atexit.register(shutil.rmtree, tree.parent, True)          # last (atexit: in reverse)
    subprocess.run(['git', '-C', str(REPO), 'worktree', 'add', '-q', '--detach', str(tree), rev],
                   check=True)
    atexit.register(subprocess.run, ['git', '-C', str(REPO), 'worktree', 'remove', '--force',
                                     str(tree)], check=False)
    return tree


def prefix_of(tree):
    """Build the package of the source tree ``tree`` with colcon (a temporary workspace)."""
    ws = Path(tempfile.mkdtemp(prefix='upspru_ws_'))
    atexit.register(shutil.rmtree, ws, True)
    (ws / 'src').mkdir()
    (ws / 'src' / PACKAGE).symlink_to(tree)
    return colcon_build(ws)


def colcon_build(ws):
    """Run ``colcon build`` on ``ws/src`` (logs in ``ws/log``); return our install prefix."""
    ws = Path(ws)
    colcon = Path(sys.executable).parent / 'colcon'
    cmd = [str(colcon) if colcon.exists() else 'colcon', 'build', '--base-paths',
           str(ws / 'src'), '--build-base', str(ws / 'build'), '--install-base',
           str(ws / 'install')]
    env = dict(os.environ, COLCON_LOG_PATH=str(ws / 'log'))
    result = subprocess.run(cmd, cwd=ws, env=env, capture_output=True, text=True, timeout=300)
    if result.returncode != 0:
        raise RuntimeError(f'colcon build failed:\n{result.stdout}\n{result.stderr}')
    return ws / 'install' / PACKAGE


def _site_packages(prefix):
    return prefix / 'lib' / f'python{sys.version_info.major}.{sys.version_info.minor}' \
        / 'site-packages'


def ros_env(domain_id, prefix=None, base=None):
    """Environment of a sourced workspace (AMENT_PREFIX_PATH, PYTHONPATH) on ``domain_id``."""
    env = dict(os.environ if base is None else base)
    env['ROS_DOMAIN_ID'] = str(domain(domain_id))
    env['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    env.pop('ROS_STATIC_PEERS', None)
    env['PYTHONUNBUFFERED'] = '1'
    env['RCUTILS_LOGGING_BUFFERED_STREAM'] = '0'
    if prefix is not None:
        env['AMENT_PREFIX_PATH'] = os.pathsep.join(
            [str(prefix)] + [p for p in env.get('AMENT_PREFIX_PATH', '').split(os.pathsep)
                             if p])
        env['PYTHONPATH'] = os.pathsep.join(
            [str(_site_packages(prefix))] + [p for p in env.get('PYTHONPATH', '').split(
                os.pathsep) if p])
    return env


def executable(prefix, name):
    """Return the path ``ros2 run upspru_dynamics name`` runs, under ``prefix``."""
    from ament_index_python.packages import get_package_prefix
    saved = os.environ.get('AMENT_PREFIX_PATH')
    os.environ['AMENT_PREFIX_PATH'] = str(prefix)
    try:
        found = Path(get_package_prefix(PACKAGE))
    finally:
        if saved is None:
            del os.environ['AMENT_PREFIX_PATH']
        else:
            os.environ['AMENT_PREFIX_PATH'] = saved
    path = found / 'lib' / PACKAGE / name
    if not os.access(path, os.X_OK):
        raise FileNotFoundError(f'{path} is not an executable')
    return path


class NodeProcess:
    """A child process running one executable; ``stop()`` sends SIGINT, then SIGKILL."""

    def __init__(self, argv, env, log_path=None):
        self.argv = [str(a) for a in argv]
        self.log_path = Path(log_path or tempfile.mktemp(prefix='upspru_node_', suffix='.log'))
        self._log = open(self.log_path, 'w')
        self.proc = subprocess.Popen(self.argv, env=env, stdout=self._log,
                                     stderr=subprocess.STDOUT)

    def alive(self):
        """Tell whether the process still runs."""
        return self.proc.poll() is None

    def output(self):
        """Return everything the process wrote so far (stdout and stderr)."""
        if not self._log.closed:
            self._log.flush()
        return self.log_path.read_text()

    def wait(self, timeout):
        """Wait for the exit; return the code."""
        return self.proc.wait(timeout)

    def stop(self, sig=signal.SIGINT, timeout=10.0):
        """Stop the process (``sig``, then SIGKILL); return its code."""
        if self.proc.poll() is None:
            self.proc.send_signal(sig)
            try:
                self.proc.wait(timeout)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait()
        self._log.close()
        return self.proc.returncode


class Peer(TopicPeer):
    """``testing.TopicPeer`` on the test domain ``domain(domain_id)``, in ``namespace``."""

    def __init__(self, domain_id, namespace, command_topic='actuator/command', depth=100):
        super().__init__(namespace, domain(domain_id), command_topic, depth)


def run_with_params(prefix, executable_name, params, workdir, domain_id, namespace,
                    timeout=20.0):
    """
    Run an executable on a ``--params-file`` of ``params`` until it exits; (code, output).

    For start-up checks: a node refusing a parameter exits by itself (stopped after
    ``timeout`` s otherwise).
    """
    import yaml
    path = Path(workdir) / 'params.yaml'
    path.write_text(yaml.safe_dump({'/**': {'ros__parameters': params}}))
    return run_to_exit([executable(prefix, executable_name), '--ros-args', '--params-file',
                        path, '-r', f'__ns:={namespace}'], ros_env(domain_id, prefix), timeout)


def run_to_exit(argv, env, timeout=20.0):
    """Run ``argv`` until it exits (stopped after ``timeout`` s otherwise); (code, output)."""
    proc = NodeProcess(argv, env=env)
    try:
        code = proc.wait(timeout)
    finally:
        proc.stop()
    return code, proc.output()


@contextmanager
def peer_of(proc, domain_id, namespace, wrench=True, **peer_options):
    """
    Yield a ``Peer`` matched with the node process ``proc``; close both on exit.

    ``peer.proc`` is the process; ``wrench``: wait for the wrench subscription too.
    """
    peer = None
    try:
        peer = Peer(domain_id, namespace, **peer_options)
        assert peer.wait_matched(wrench=wrench), proc.output()
        peer.proc = proc
        yield peer
    finally:
        if peer is not None:
            peer.close()
        proc.stop()


def run_matched(proc, make_peer, work, matched=None):
    """
    Return (``work(peer)``, the exit code of ``proc``), ``peer = make_peer()`` matched with it.

    ``matched(peer)`` (default ``peer.wait_matched()``) false: the result is None and
    ``work`` does not run. The peer is closed and ``proc`` stopped in any case (a
    program's main; a test asserts the match with ``peer_of``).
    """
    peer = result = None
    try:
        peer = make_peer()
        if matched(peer) if matched else peer.wait_matched():
            result = work(peer)
    finally:
        if peer is not None:
            peer.close()
        code = proc.stop()
    return result, code


def serving(workdir, domain_id, namespace, parameters=None, **peer_options):
    """
    Start dynamics_node as ``ros2 run`` does with ``parameters`` (a dict, nested or dotted).

    Returns ``peer_of`` the process: a context yielding its matched Peer.
    """
    import yaml
    prefix = install_prefix()
    argv = [executable(prefix, 'dynamics_node'), '--ros-args']
    if parameters:
        path = Path(workdir) / 'params.yaml'
        path.write_text(yaml.safe_dump({'/**': {'ros__parameters': parameters}}))
        argv += ['--params-file', path]
    proc = NodeProcess(argv + ['-r', f'__ns:={namespace}'], env=ros_env(domain_id, prefix))
    return peer_of(proc, domain_id, namespace, **peer_options)


PLANT_STATUS = 'plant_node: plant'
PLANT_WIRING = ('command_publishers', 'joint_states_subscribers', 'sim_platform_pose_subscribers')


def plant_sees_peer(statuses, keys=PLANT_WIRING):
    """Say whether one of ``statuses`` is plant_node's, matched on each of ``keys``."""
    return any(s.name == PLANT_STATUS and counts_all(s, keys) for s in list(statuses))


def wait_for(predicate, timeout):
    """Poll ``predicate`` until it holds or ``timeout`` s have passed; its last value."""
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if predicate():
            return True
        time.sleep(0.02)
    return predicate()


def settled(peer, read, timeout=15.0):
    """
    Return ``read(status)`` once two statuses in a row read the same (nothing left in flight).

    ``peer``: a ``TopicPeer`` hearing the node's statuses; AssertionError
    with the node's output if they do not settle within ``timeout`` s.
    """
    end = time.monotonic() + timeout
    last = None
    while time.monotonic() < end:
        status = peer.wait_status(lambda s: True, start=peer.status_mark(), timeout=1.0)
        if status is None:
            continue
        now = read(status)
        if now == last:
            return now
        last = now
        time.sleep(0.3)
    raise AssertionError('the node did not settle: ' + peer.explain(peer.proc))


class ParameterClient:
    """The parameter services of the node ``node_name`` in ``namespace``, from ``peer``."""

    def __init__(self, peer, namespace, node_name='dynamics_node'):
        self.peer, self.base = peer, f'{namespace}/{node_name}'

    def call(self, kind, service, request, attempts=3):
        """
        Call one service of the node and return its response.

        A request sent as the service is discovered may go before its reply
        path is matched, and its answer never comes (seen once in CI: 5 s
        without a reply from a node that was up): asked again, up to
        ``attempts`` times. Use it for requests that may be repeated.
        """
        client = self.peer.node.create_client(kind, f'{self.base}/{service}')
        try:
            assert client.wait_for_service(timeout_sec=5.0), service
            for _ in range(attempts):
                future = client.call_async(request)
                if wait_for(future.done, 5.0):
                    return future.result()
                client.remove_pending_request(future)
            raise AssertionError(f'{service}: no reply to {attempts} requests')
        finally:
            self.peer.node.destroy_client(client)

    def set_each(self, *params):
        """set_parameters: one SetParametersResult per rclpy ``Parameter``."""
        from rcl_interfaces.srv import SetParameters
        return self.call(SetParameters, 'set_parameters', SetParameters.Request(
            parameters=[p.to_parameter_msg() for p in params])).results

    def set_atomically(self, *params):
        """set_parameters_atomically: one SetParametersResult for all."""
        from rcl_interfaces.srv import SetParametersAtomically
        return self.call(SetParametersAtomically, 'set_parameters_atomically',
                         SetParametersAtomically.Request(
                             parameters=[p.to_parameter_msg() for p in params])).result

    def try_set(self, name, value):
        """Set one parameter; its SetParametersResult (successful, reason)."""
        from rclpy.parameter import Parameter
        (result,) = self.set_each(Parameter(name, value=value))
        return result

    def set_ok(self, name, value):
        """Set one parameter that must be accepted."""
        result = self.try_set(name, value)
        assert result.successful, f'{name} = {value!r} refused: {result.reason}'

    def get(self, *names):
        """Return the current values of the parameters ``names`` (a list)."""
        from rcl_interfaces.srv import GetParameters
        from rclpy.parameter import parameter_value_to_python
        values = self.call(GetParameters, 'get_parameters',
                           GetParameters.Request(names=list(names))).values
        return [parameter_value_to_python(v) for v in values]
