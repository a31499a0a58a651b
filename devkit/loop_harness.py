"""
The closed loop demo_setpoints -> dynamics_node -> plant_node as processes, and a recorder.

For the closed-loop tests and the bench (``harness`` builds and starts the
executables). ``ClosedLoop`` starts the plant and the controller, waits
until they see each other, then starts ``demo_setpoints`` (stamps on its
schedule, a rest phase first); ``Recorder`` keeps every command's q and
every joint state's q by stamp, and the plant's and the controller's
statuses; ``Recorder.diagnosis()`` puts the counters that tell a lossy run
(a backlog beyond the history depth) from a bad controller in one line.
"""

import os
import threading
import time

from upspru_dynamics.core.units import NS_PER_S, S_PER_NS
from upspru_dynamics.logic.loop_wiring import (loop_demo_arguments, LOOP_DEPTH,
                                               LOOP_MAX_SETPOINT_AGE)

from . import harness

#: History depth used on every link of the loop (a backlog is served late, not dropped).
DEPTH = LOOP_DEPTH


class Recorder:
    """Commands (q_cmd), joint states (q, effort) by stamp [ns]; plant, controller statuses."""

    def __init__(self, domain_id, namespace):
        import rclpy
        from rclpy.executors import SingleThreadedExecutor
        from upspru_dynamics.testing import reliable
        from diagnostic_msgs.msg import DiagnosticArray
        from geometry_msgs.msg import InertiaStamped
        from sensor_msgs.msg import JointState
        self.context = rclpy.Context()
        rclpy.init(context=self.context, args=[], domain_id=harness.domain(domain_id))
        self.node = rclpy.create_node('loop_recorder', namespace=namespace,
                                      context=self.context)
        qos = reliable(DEPTH)
        self.lock = threading.Lock()
        self.commands, self.states, self.statuses = {}, {}, []
        self.efforts = {}                     # each command's effort, by stamp
        self.controller_statuses = []
        self.estimates = []                   # the controller's payload/estimate messages
        self.command_sub = self.node.create_subscription(
            JointState, 'actuator/command', self._on_command, qos)
        self.state_sub = self.node.create_subscription(
            JointState, 'joint_states', self._on_state, qos)
        self.node.create_subscription(DiagnosticArray, '/diagnostics', self._on_status, 100)
        self.node.create_subscription(InertiaStamped, 'payload/estimate', self._on_estimate, 10)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self._thread = threading.Thread(target=self._spin, daemon=True)
        self._thread.start()

    @staticmethod
    def _stamp(msg):
        return msg.header.stamp.sec * NS_PER_S + msg.header.stamp.nanosec

    def _on_command(self, msg):
        with self.lock:
            stamp = self._stamp(msg)
            self.commands[stamp] = tuple(msg.position)
            self.efforts[stamp] = tuple(msg.effort)

    def _on_state(self, msg):
        with self.lock:
            self.states[self._stamp(msg)] = tuple(msg.position)

    def _on_estimate(self, msg):
        with self.lock:
            self.estimates.append(msg)

    def _on_status(self, msg):
        with self.lock:
            for s in msg.status:
                if s.name.endswith(': plant'):
                    self.statuses.append(s)
                elif s.name.startswith('dynamics_node'):
                    self.controller_statuses.append(s)

    def _spin(self):
        try:
            while self.context.ok():
                self.executor.spin_once(timeout_sec=0.05)
        except Exception:
            pass

    def errors(self):
        """(stamps (M,) [ns], q - q_cmd (M, 4) [m]) over the stamps both were recorded at."""
        import numpy as np
        with self.lock:
            common = sorted(set(self.commands) & set(self.states))
            err = [np.subtract(self.states[k], self.commands[k]) for k in common]
        return np.array(common, dtype=np.int64), np.array(err).reshape(-1, 4)

    def last_status(self):
        """Return the latest plant status's key values (dict), or {}."""
        with self.lock:
            return harness.key_values(self.statuses[-1]) if self.statuses else {}

    def last_controller_status(self):
        """Return the latest dynamics_node status's key values (dict), or {}."""
        with self.lock:
            return (harness.key_values(self.controller_statuses[-1])
                    if self.controller_statuses else {})

    def plant_caught_up(self):
        """Tell whether the latest plant status is at (or past) the last joint state recorded."""
        with self.lock:
            last = max(self.states, default=None)
        time_ = self.last_status().get('time', 'none')
        return last is not None and time_ != 'none' and float(time_) >= last * S_PER_NS - 1e-6

    def gaps(self, threshold_ns=1_500_000):
        """(count, longest [ms]) of jumps over ``threshold_ns`` between recorded commands."""
        with self.lock:
            stamps = sorted(self.commands)
        jumps = [b - a for a, b in zip(stamps, stamps[1:]) if b - a > threshold_ns]
        return len(jumps), max(jumps, default=0) * 1e-6

    def diagnosis(self):
        """One line: the counters that say whether the loop lost anything on the way."""
        plant, controller = self.last_status(), self.last_controller_status()
        count, longest = self.gaps()
        keys = (('plant', plant, ('commands_received', 'steps', 'gaps', 'longest_hold_ms',
                                  'clock_restarts', 'commands_lost', 'commands_ignored',
                                  'diverged', 'saturated', 'step_time_median_ms',
                                  'step_time_p99_ms', 'reason')),
                ('dynamics_node', controller, ('setpoints_received', 'commands_published',
                                               'setpoints_dropped', 'setpoints_lost',
                                               'setpoints_rejected', 'messages_lost',
                                               'dds_messages_lost', 'reason')))
        parts = [f'{name}: ' + ', '.join(f'{k} {values.get(k, "-")}' for k in names)
                 for name, values, names in keys]
        parts.append(f'recorded command stamps: {count} jump(s) over 1.5 ms, '
                     f'longest {longest:.1f} ms')
        return '; '.join(parts)

    def close(self):
        """Shut the recorder down."""
        import rclpy
        rclpy.try_shutdown(context=self.context)
        self._thread.join(2.0)
        self.executor.shutdown(0.5)
        self.node.destroy_node()


#: demo_setpoints' log line when it moved its schedule to the clock: at the first answer, or
#: while the loop was still starting (no answer yet for flow_timeout), more than START_LAG
#: behind: each one jump of the stamps the plant counts (a gap or a clock restart), of the
#: rest pose, the motion whole. (The closed loop's usual start lags less: caught up, no move.)
SCHEDULE_MOVED = 'the schedule moved to the clock'


def rest_moves(demo_output):
    """
    Count demo_setpoints' moves of its schedule while the loop started (INFO, at rest).

    A move after answers came (the loop stalled or refused: a WARN, which may
    skip setpoints of the motion) is not counted: a test that allows the plant
    one jump per move counted here allows only jumps of the rest pose.
    """
    return sum(1 for line in demo_output.splitlines()
               if SCHEDULE_MOVED in line and '[INFO]' in line and 'still at rest' in line)


class ClosedLoop:
    """
    ``with ClosedLoop(prefix, domain, ns, plant_params) as loop``: the three nodes, recorded.

    ``plant_params``: ``-p`` overrides of plant_node (e.g. ``use_feedforward:=false``);
    ``demo_params``: those of demo_setpoints, after the loop's own
    (``loop_demo_arguments``; e.g. ``setpoint_topics:=pose_twist_accel``);
    ``hold`` [s]: demo_setpoints' rest phase; ``children``: name -> (argv, root)
    of a program run in place of that executable (argv before ``--ros-args``,
    with ``root`` first on PYTHONPATH; the profile benches); ``controller_params``:
    ``-p`` overrides of dynamics_node; ``recorder``: what records the loop,
    made as ``recorder(domain_id, namespace)`` (default ``Recorder``; it needs
    ``node``, ``state_sub`` and ``close()``). Every process is stopped on exit
    (their exit codes in ``codes``).
    """

    def __init__(self, prefix, domain_id, namespace, plant_params=(), hold=2.0, rate=1000.0,
                 demo_params=(), children=None, controller_params=(), recorder=None):
        self.prefix, self.domain_id, self.namespace = prefix, domain_id, namespace
        self.plant_params, self.hold, self.rate = list(plant_params), hold, rate
        self.demo_params = list(demo_params)
        self.controller_params = list(controller_params)
        self.make_recorder = recorder or Recorder
        self.children = dict(children or {})
        self.procs, self.codes, self.recorder = [], {}, None

    def _start(self, name, *args):
        env = harness.ros_env(self.domain_id, self.prefix)
        argv = [harness.executable(self.prefix, name)]
        if name in self.children:
            argv, root = self.children[name]
            env['PYTHONPATH'] = os.pathsep.join([str(root), env.get('PYTHONPATH', '')])
        proc = harness.NodeProcess([*argv, '--ros-args', '-r', f'__ns:={self.namespace}', *args],
                                   env=env)
        self.procs.append((name, proc))
        return proc

    def __enter__(self):
        try:
            plant_args = [a for p in self.plant_params for a in ('-p', p)]
            self.plant = self._start('plant_node', *plant_args)
            config = self.prefix / 'share' / 'upspru_dynamics' / 'config' / 'dynamics_node.yaml'
            self.controller = self._start('dynamics_node', '--params-file', config, '-p',
                                          f'qos.depth:={DEPTH}', '-p',
                                          f'max_setpoint_age:={LOOP_MAX_SETPOINT_AGE}',
                                          *[a for p in self.controller_params for a in ('-p', p)])
            self.recorder = self.make_recorder(self.domain_id, self.namespace)
            node = self.recorder.node
            ok = harness.wait_for(lambda: node.count_publishers('actuator/command') >= 1
                                  and node.count_subscribers('actuator/command') >= 2
                                  and self.recorder.state_sub.get_publisher_count() >= 1, 20.0)
            assert ok, self.output()
            time.sleep(0.5)
            self.demo = self._start('demo_setpoints', '-p', 'stamps:=schedule', '-p',
                                    f'start_hold:={self.hold}', '-p', f'qos.depth:={DEPTH}',
                                    '-p', f'rate:={self.rate}', *loop_demo_arguments(),
                                    *[a for p in self.demo_params for a in ('-p', p)])
        except BaseException:
            self.__exit__(None, None, None)
            raise
        return self

    def rest_moves(self):
        """demo_setpoints' moves of its schedule at rest as the loop started (``rest_moves``)."""
        return rest_moves(self.demo.output())

    def output(self):
        """Every process's output, labelled."""
        return '\n'.join(f'--- {name}\n{proc.output()[-3000:]}' for name, proc in self.procs)

    def __exit__(self, *exc):
        for name, proc in reversed(self.procs):
            self.codes[name] = proc.stop()
        if self.recorder is not None:
            self.recorder.close()
        return False
