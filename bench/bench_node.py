"""
Benchmark of dynamics_node against a bare relay, at topic level (make bench-node).

This process is the driver: it publishes setpoints (the reference example,
pose + twist + accel with one stamp = the publish time) at ``--rate`` Hz for
``--duration`` s with reliable QoS, and receives ``actuator/command``. The
target runs as a separate process: ``dynamics_node`` as ``ros2 run`` finds it
after ``colcon build``, or the relay (``bench_node.py relay``: the same three
subscriptions matched by stamp, one JointState published per set, no
dynamics). Reported per target and ``qos.depth``: commands received /
setpoints sent, latency publish -> command receipt p50 / p99 / max [ms], and
the target's CPU time per setpoint [us].

The integration suite (``--suites integration``, doc/interface.md "Integration
topics") drives one dynamics_node (``measured_state.max_rate`` 0) and prints:
``setpoint/point`` against the three-topic path in the same process, phases
alternated (CPU per setpoint, p50; aim <= 0.6 x the CPU); a 10,000-point
``trajectory/platform`` published serialized until its ``trajectory/actuators``
arrives (median and max over the repeats; aim <= 100 ms); ``joint_states`` at
``--rate`` beside setpoints at ``--rate`` (commands and measured poses
received / sent: nothing may be lost).

``--targets markers nomarkers`` compares dynamics_node with its markers on
(``markers.rate`` 20 Hz, the default) and off (0), the driver subscribed to
``robot_markers`` in both (markers are built only for a subscriber): the
median of the per-round CPU ratios, aim <= 1.05. ``--targets payload
nopayload`` compares it estimating and adapting the payload
(``payload.estimate``, ``payload.adapt``) with neither, the driver echoing
each command as ``joint_states`` (its efforts with 2e-4 N m of noise) in
both: the median of the per-round CPU ratios, aim <= 1.25.

``--rounds R`` runs relay and node R times per depth, in ABBA order, and
prints medians (CPU per set and p50 per target, and the median of each
round's node / relay ratio). ``--max-latency S`` is the node's
``max_latency``. ``--hogs N`` starts N busy-loop processes for the measured
``--duration`` and keeps driving ``--recovery`` s after they stop; each run
then says how many commands arrived more than S after their stamp, how the
sets sent split into served / counted late / counted lost (pose gaps) /
dropped (partial sets) by the node's status, and the time from the hogs'
stop to the last set not served (0: none after the stop).

``profile`` mode (``python -m bench.bench_node profile --duration 10 --rounds 4
--baseline REV``): dynamics_node in a process of its own, its setpoint
subscriptions served by the lean loop with every take and callback timed
(``bench.timed_spin``), the callees wrapped with timers, driven at
``--rate`` from another process; prints per stage of one three-topic set the
median wall time per call times the calls per set, alternating this checkout
with the whole node and profile of git revision REV (run from a temporary
worktree; ABBA, one process a run).
"""

import argparse
import os
from pathlib import Path
import statistics
import subprocess
import sys
import threading
import time

from devkit import harness
import numpy as np
from upspru_dynamics.core.state import Column
from upspru_dynamics.core.units import NS_PER_S
from upspru_dynamics.logic.shared_parameters import JOINT_NAMES
from upspru_dynamics.nodes.lean_spin import lean_group, LeanSpinner
from upspru_dynamics.testing import reliable, spin_in_thread

REPO = Path(__file__).resolve().parents[1]

DOMAIN = 'bench_node'


def make_executor(kind, context=None):
    """Make a SingleThreadedExecutor ('single'), MultiThreadedExecutor ('multi') or 'events'."""
    from rclpy.executors import MultiThreadedExecutor, SingleThreadedExecutor
    if kind == 'events':
        from rclpy.experimental import EventsExecutor
        return EventsExecutor(context=context)
    if kind == 'multi':
        return MultiThreadedExecutor(context=context)
    return SingleThreadedExecutor(context=context)


# --------------------------------------------------------------------------- relay
def relay_main(depth, executor_kind):
    """Bare relay: pose, twist, accel matched by stamp -> one JointState (no dynamics)."""
    from geometry_msgs.msg import AccelStamped, PoseStamped, TwistStamped
    import rclpy
    from rclpy.executors import ExternalShutdownException
    from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
    from sensor_msgs.msg import JointState

    rclpy.init()
    node = rclpy.create_node('relay')
    qos = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=depth,
                     reliability=ReliabilityPolicy.RELIABLE)
    pub = node.create_publisher(JointState, 'actuator/command', qos)
    out = JointState(name=list(JOINT_NAMES), position=[0.0] * 4,
                     velocity=[0.0] * 4, effort=[0.0] * 4)
    pending = {}

    def make_callback(slot):
        def callback(msg):
            stamp = msg.header.stamp
            key = stamp.sec * NS_PER_S + stamp.nanosec
            entry = pending.get(key)
            if entry is None:
                entry = pending[key] = [None, None, None]
                if len(pending) > 32:
                    del pending[min(pending)]
            entry[slot] = msg
            if entry[0] is not None and entry[1] is not None and entry[2] is not None:
                del pending[key]
                out.header.stamp = stamp
                pub.publish(out)
        return callback

    group = lean_group() if executor_kind == 'lean' else None
    subs = [node.create_subscription(kind, topic, make_callback(slot), qos,
                                     callback_group=group)
            for slot, (kind, topic) in enumerate(((PoseStamped, 'setpoint/pose'),
                                                  (TwistStamped, 'setpoint/twist'),
                                                  (AccelStamped, 'setpoint/accel')))]
    if executor_kind == 'lean':
        spinner = LeanSpinner(node, subs)
    else:
        spinner = make_executor(executor_kind)
        spinner.add_node(node)
    try:
        spinner.spin()
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
    return 0


# -------------------------------------------------------------------------- driver
class Driver:
    """Publishes setpoints at a fixed rate and records the commands' latencies."""

    def __init__(self, namespace, depth, rows, receive_depth=None, markers=False,
                 catch_up='burst', domain=DOMAIN, echo=False):
        import rclpy
        from geometry_msgs.msg import AccelStamped, PoseStamped, TwistStamped
        from sensor_msgs.msg import JointState
        self.rows = rows
        self.catch_up, self.skipped = catch_up, 0        # see paced
        self.context = rclpy.Context()
        rclpy.init(context=self.context, domain_id=harness.domain(domain))
        self.node = rclpy.create_node('bench_driver', namespace=namespace,
                                      context=self.context)
        qos = reliable(depth)
        self.msgs = (PoseStamped(), TwistStamped(), AccelStamped())
        for msg in self.msgs:
            msg.header.frame_id = 'base'
        self.pubs = [self.node.create_publisher(type(m), f'setpoint/{t}', qos)
                     for m, t in zip(self.msgs, ('pose', 'twist', 'accel'))]
        received = qos if receive_depth is None else reliable(receive_depth)
        self.sub = self.node.create_subscription(JointState, 'actuator/command',
                                                 self._on_command, received)
        self.received = []
        self.published = {}         # stamp -> the command's DDS source timestamp [ns]
        self.markers = 0            # robot_markers received (markers=True: subscribed)
        if markers:
            from visualization_msgs.msg import MarkerArray
            self.node.create_subscription(MarkerArray, 'robot_markers', self._on_markers, 10)
        self.echo = None            # echo=True: each command back as joint_states (a plant)
        if echo:
            self.echo = self.node.create_publisher(JointState, 'joint_states', qos)
            self.echo_noise = np.random.default_rng(ECHO_SEED)
        self.recording = False
        self.executor = make_executor('single', self.context)
        self.executor.add_node(self.node)
        self.thread = spin_in_thread(self.executor, self.context)

    def _on_command(self, msg, info):
        now = time.time_ns()
        if self.echo is not None:      # the drives' efforts: the command's, with their noise
            msg.effort = (np.asarray(msg.effort) + self.echo_noise.normal(
                0.0, ECHO_EFFORT_NOISE, len(msg.effort))).tolist()
            self.echo.publish(msg)
        if self.recording:
            stamp = msg.header.stamp
            key = stamp.sec * NS_PER_S + stamp.nanosec
            self.received.append((key, now))
            self.published[key] = info['source_timestamp']

    def _on_markers(self, msg):
        self.markers += self.recording

    def matched(self, timeout=20.0):
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            if all(p.get_subscription_count() for p in self.pubs) and \
                    self.sub.get_publisher_count():
                return True
            time.sleep(0.05)
        return False

    def publish(self, rate, duration, record):
        """Publish for ``duration`` s at ``rate``; the stamps sent (when recording)."""
        from msg_adapters import fill_setpoint
        pose, twist, accel = self.msgs

        def send(r, stamp_ns):
            fill_setpoint(r, pose, twist, accel)
            sec, nsec = divmod(stamp_ns, NS_PER_S)
            for msg in self.msgs:
                msg.header.stamp.sec = sec
                msg.header.stamp.nanosec = nsec
            self.pubs[0].publish(pose)
            self.pubs[1].publish(twist)
            self.pubs[2].publish(accel)
        return self.paced(rate, duration, record, send)

    def paced(self, rate, duration, record, send):
        """
        Call ``send(row, stamp_ns)`` at ``rate`` for ``duration`` s; the stamps (recording).

        ``self.catch_up`` 'burst': the ticks a stall of the driver missed are
        sent at once afterwards; 'skip': after a stall of more than 0.1 s they
        are skipped (counted in ``self.skipped``), as a real-time setpoint
        source (demo_setpoints) restarts its pacing.
        """
        rows = self.rows
        period = 1.0 / rate
        count = int(round(rate * duration))
        skip = self.catch_up == 'skip'
        sent = []
        self.recording = record
        start = time.monotonic()
        i = 0
        while i < count:
            stamp_ns = time.time_ns()
            send(rows[i % len(rows)], stamp_ns)
            if record:
                sent.append(stamp_ns)
            i += 1
            delay = start + i * period - time.monotonic()
            if delay > 0:
                time.sleep(delay)
            elif skip and delay < -0.1:
                missed = int(-delay / period)
                i += missed
                self.skipped += missed
        return sent

    def close(self):
        import rclpy
        rclpy.try_shutdown(context=self.context)
        self.thread.join(2.0)
        self.node.destroy_node()


class IntegrationDriver(Driver):
    """The Driver plus setpoint/point, trajectory/platform (raw) and joint_states."""

    def __init__(self, namespace, depth, rows, q):
        # What this driver receives is kept deep: a loss counted is the node's, not ours.
        super().__init__(namespace, depth, rows, receive_depth=1000)
        from geometry_msgs.msg import PoseStamped
        from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
        from sensor_msgs.msg import JointState
        from trajectory_msgs.msg import (JointTrajectory, MultiDOFJointTrajectory,
                                         MultiDOFJointTrajectoryPoint)
        from geometry_msgs.msg import Transform, Twist
        qos = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=depth,
                         reliability=ReliabilityPolicy.RELIABLE)
        deep = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1000,
                          reliability=ReliabilityPolicy.RELIABLE)
        self.q = q
        self.point = MultiDOFJointTrajectory()
        self.point.header.frame_id = 'base'
        self.point.joint_names = ['platform']
        self.point.points = [MultiDOFJointTrajectoryPoint(
            transforms=[Transform()], velocities=[Twist()], accelerations=[Twist()])]
        self.joints = JointState(name=list(JOINT_NAMES),
                                 position=[0.0] * 4, velocity=[0.0] * 4)
        self.point_pub = self.node.create_publisher(MultiDOFJointTrajectory, 'setpoint/point',
                                                    qos)
        self.trajectory_pub = self.node.create_publisher(MultiDOFJointTrajectory,
                                                         'trajectory/platform', qos)
        self.joint_pub = self.node.create_publisher(JointState, 'joint_states', qos)
        self.poses = []
        self.trajectories = []
        self.extra_subs = [
            self.node.create_subscription(PoseStamped, 'platform/pose', self._on_pose, deep),
            self.node.create_subscription(JointTrajectory, 'trajectory/actuators',
                                          self._on_trajectory, qos, raw=True)]
        from diagnostic_msgs.msg import DiagnosticArray
        self.status = {}
        self.node.create_subscription(DiagnosticArray, '/diagnostics', self._on_status, 10)

    def _on_status(self, msg):
        for status in msg.status:
            if status.name.endswith('singularity watchdog'):
                self.status = harness.key_values(status)

    def _on_pose(self, msg):
        if self.recording:
            self.poses.append(msg.header.stamp.sec * NS_PER_S + msg.header.stamp.nanosec)

    def _on_trajectory(self, raw):
        self.trajectories.append((time.time_ns(), len(raw)))

    def matched(self, timeout=20.0):
        end = time.monotonic() + timeout
        pubs = self.pubs + [self.point_pub, self.trajectory_pub, self.joint_pub]
        subs = [self.sub] + self.extra_subs
        while time.monotonic() < end:
            if all(p.get_subscription_count() for p in pubs) and \
                    all(s.get_publisher_count() for s in subs):
                return True
            time.sleep(0.05)
        return False

    def publish_points(self, rate, duration, record, joints=False):
        """Like ``publish`` with one setpoint/point per setpoint (and a joint state each)."""
        msg = self.point
        point = msg.points[0]
        tr, vel, acc = point.transforms[0], point.velocities[0], point.accelerations[0]
        q = iter(self.q * (int(rate * duration) // len(self.q) + 1))

        def send(r, stamp_ns):
            tr.translation.z = r[Column.Z]
            o = tr.rotation
            o.x, o.y, o.z, o.w = r[Column.ORIENTATION]
            vel.linear.z = r[Column.VZ]
            vel.angular.x, vel.angular.y, vel.angular.z = r[Column.ANGULAR_VELOCITY]
            acc.linear.z = r[Column.AZ]
            acc.angular.x, acc.angular.y, acc.angular.z = r[Column.ANGULAR_ACCELERATION]
            msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(stamp_ns, NS_PER_S)
            self.point_pub.publish(msg)
            if joints:
                js = self.joints
                js.header.stamp = msg.header.stamp
                js.position = next(q)
                self.joint_pub.publish(js)
        return self.paced(rate, duration, record, send)


def integration_suite(args, prefix, rows):
    """setpoint/point vs three topics, a 10,000-point trajectory, joint_states beside."""
    import statistics
    from rclpy.serialization import serialize_message
    from upspru_dynamics import PlatformState, RobotModel
    from devkit.integration_topics import trajectory_msg
    model = RobotModel.default()
    full = np.zeros((len(rows), 31))
    full[:, :Column.ACCEL.stop] = rows
    q = model.solve_batch(PlatformState.from_array(full), parts=False).q.tolist()
    ns = '/bench_integration'
    env = harness.ros_env(DOMAIN, prefix)
    env['UPSPRU_EXECUTOR'] = args.executor
    params = Path(args.workdir) / 'node_integration.yaml'
    params.write_text('/**:\n  ros__parameters:\n    measured_state:\n      max_rate: 0.0\n'
                      f'    qos:\n      depth: {args.integration_depth}\n')
    proc = harness.NodeProcess([harness.executable(prefix, 'dynamics_node'), '--ros-args',
                                '--params-file', params, '-r', f'__ns:={ns}'], env=env)
    driver = IntegrationDriver(ns, args.integration_depth, rows, q)
    phases = {'three topics': [], 'setpoint/point': []}
    try:
        if not driver.matched():
            raise RuntimeError(f'node not matched:\n{proc.output()}')
        driver.publish(args.rate, args.warmup, record=False)
        driver.publish_points(args.rate, args.warmup, record=False)
        time.sleep(0.5)
        cpu0, wall0 = cpu_seconds(proc.proc.pid), time.monotonic()
        time.sleep(3.0)                    # the node's idle CPU (timers, housekeeping)
        idle = (cpu_seconds(proc.proc.pid) - cpu0) / (time.monotonic() - wall0)
        rounds = 4
        phase = args.integration_duration / rounds
        for name in ['three topics', 'setpoint/point'] * rounds:
            time.sleep(0.3)
            driver.received = []
            cpu0, wall0 = cpu_seconds(proc.proc.pid), time.monotonic()
            send = driver.publish if name == 'three topics' else driver.publish_points
            sent = send(args.rate, phase, record=True)
            time.sleep(0.5)
            cpu = cpu_seconds(proc.proc.pid) - cpu0 - idle * (time.monotonic() - wall0)
            driver.recording = False
            sent_set = set(sent)
            lat = [(r - s) * 1e-6 for s, r in driver.received if s in sent_set]
            phases[name].append((len(sent), lat, cpu))
        print(f'integration: one dynamics_node (qos.depth {args.integration_depth}), '
              f'{args.rate:g} Hz, {rounds} x {phase:g} s per path, alternated; idle CPU '
              f'{100 * idle:.1f} %', flush=True)
        summary = {}
        for name, runs in phases.items():
            sent = sum(r[0] for r in runs)
            lat = np.concatenate([r[1] for r in runs])
            cpu = sum(r[2] for r in runs) / max(sent, 1) * 1e6
            summary[name] = (cpu, np.percentile(lat, 50))
            print(f'  {name:>15}: received {lat.size:>6} / sent {sent:>6}  latency p50 '
                  f'{np.percentile(lat, 50):7.3f} ms  p99 {np.percentile(lat, 99):8.3f} ms  '
                  f'cpu {cpu:6.1f} us/setpoint (beyond idle)', flush=True)
        (c3, p3), (c1, p1) = summary['three topics'], summary['setpoint/point']
        print(f'  setpoint/point: {c1 / c3:.2f} x the CPU ({"<=" if c1 / c3 <= 0.6 else ">"} '
              f'0.6), p50 {p1 / p3:.2f} x ({"<" if p1 < p3 else ">="} 1)', flush=True)
        per_round = [(p[2] / p[0]) / (t[2] / t[0]) for t, p in
                     zip(phases['three topics'], phases['setpoint/point'])]
        print(f'  setpoint/point / three topics, CPU per set, median of the {rounds} rounds: '
              f'{statistics.median(per_round):.2f} x', flush=True)

        # A 10,000-point trajectory, serialized once, published raw; repeated.
        times = np.linspace(0.0, 10.0, args.trajectory_points)
        traj = trajectory_msg(full[np.arange(args.trajectory_points) % len(full)],
                              np.round(times * NS_PER_S).astype(np.int64))
        data = serialize_message(traj)
        latencies = []
        for _ in range(args.trajectory_repeats):
            driver.trajectories = []
            t0 = time.time_ns()
            driver.trajectory_pub.publish(data)
            end = time.monotonic() + 10.0
            while not driver.trajectories and time.monotonic() < end:
                time.sleep(0.001)
            if driver.trajectories:
                latencies.append((driver.trajectories[0][0] - t0) * 1e-6)
            time.sleep(0.2)
        med = statistics.median(latencies) if latencies else float('nan')
        print(f'  trajectory of {args.trajectory_points} points ({len(data) / 1e6:.2f} MB in): '
              f'{len(latencies)} / {args.trajectory_repeats} converted, publish -> '
              f'trajectory/actuators received median {med:.1f} ms, max '
              f'{max(latencies, default=float("nan")):.1f} ms ({"<=" if med <= 100 else ">"} '
              '100 ms)', flush=True)

        # joint_states at rate beside setpoints at rate: every one turned into a pose
        # (measured_state.max_rate 0), then at the packaged default rate limit.
        for max_rate in (0.0, 100.0):
            if max_rate:
                harness.ParameterClient(driver, ns).set_ok('measured_state.max_rate', max_rate)
            time.sleep(0.3)
            before = int(driver.status.get('joint_states_received', 0))
            driver.received, driver.poses = [], []
            sent = driver.publish_points(args.rate, args.integration_duration / 4, record=True,
                                         joints=True)
            time.sleep(1.0)
            driver.recording = False
            sent_set = set(sent)
            commands = sum(1 for s, _ in driver.received if s in sent_set)
            poses = sum(1 for s in driver.poses if s in sent_set)
            taken = int(driver.status.get('joint_states_received', 0)) - before
            lost = commands < len(sent) or taken < len(sent) or (not max_rate and
                                                                 poses < len(sent))
            print(f'  joint_states at {args.rate:g} Hz beside setpoint/point at {args.rate:g} Hz, '
                  f'measured_state.max_rate {max_rate:g}: commands {commands} / {len(sent)}, '
                  f'joint states taken {taken} / {len(sent)}, platform/pose {poses} '
                  f'({"LOST SOME" if lost else "nothing lost"})', flush=True)
    finally:
        driver.close()
        proc.stop()


def cpu_seconds(pid):
    """Return utime + stime of a process [s], from /proc."""
    fields = Path(f'/proc/{pid}/stat').read_text().rsplit(')', 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf('SC_CLK_TCK')


def start_hogs(count):
    """Start ``count`` busy-loop processes (CPU hogs); ``stop_hogs`` ends them."""
    return [subprocess.Popen([sys.executable, '-c', 'while True: pass']) for _ in range(count)]


def stop_hogs(hogs):
    """Kill the hog processes started by ``start_hogs`` (by their pid) and reap them."""
    for hog in hogs:
        if hog.poll() is None:
            hog.kill()
    for hog in hogs:
        hog.wait()


def watch_status(driver):
    """Key values of the watchdog status the driver hears last (a dict, updated in place)."""
    from diagnostic_msgs.msg import DiagnosticArray
    status = {}

    def on_status(msg):
        for s in msg.status:
            if s.name.endswith('singularity watchdog'):
                status.clear()
                status.update(harness.key_values(s))
    driver.node.create_subscription(DiagnosticArray, '/diagnostics', on_status, 10)
    return status


def _counts(status):
    return {k: int(status.get(k, 0)) for k in ('setpoints_late', 'setpoints_lost',
                                               'setpoints_dropped', 'commands_published')}


#: Targets the driver answers with joint_states (each command echoed, its efforts with
#: ECHO_EFFORT_NOISE [N m] of noise): dynamics_node estimating and adapting the payload
#: (``payload.estimate``, ``payload.adapt``) and not, for the estimator's cost.
PAYLOAD_TARGETS = ('payload', 'nopayload')
ECHO_EFFORT_NOISE = 2e-4
ECHO_SEED = 5

#: Targets whose robot_markers the driver subscribes to: dynamics_node with ``markers.rate``
#: 20 Hz (the default; built and published) and 0 (off), for the markers' cost.
MARKER_TARGETS = ('markers', 'nomarkers')


def measure(target, depth, args, prefix, rows):
    """One run: start the target, drive it, return a result dict."""
    ns = f'/bench_{target}_{depth}'
    env = harness.ros_env(DOMAIN, prefix)
    env['UPSPRU_EXECUTOR'] = args.executor
    if target != 'relay':
        params = Path(args.workdir) / f'node_{depth}.yaml'
        params.write_text('/**:\n  ros__parameters:\n    qos:\n'
                          f'      depth: {depth}\n'
                          + (f'    max_latency: {float(args.max_latency)!r}\n'
                             if args.max_latency else '')
                          + ('    markers:\n      rate: 0.0\n' if target == 'nomarkers'
                             else '')
                          + ('    payload:\n      estimate: true\n      adapt: true\n'
                             if target == 'payload' else ''))
        argv = [harness.executable(prefix, 'dynamics_node'), '--ros-args', '--params-file',
                params, '-r', f'__ns:={ns}']
        if args.rt_priority:            # SCHED_FIFO: the hogs cannot preempt the node
            argv = ['chrt', '-f', str(args.rt_priority), *argv]
    else:
        argv = [sys.executable, '-m', 'bench.bench_node', 'relay', '--depth', str(depth),
                '--executor', args.executor, '--ros-args', '-r', f'__ns:={ns}']
    proc = harness.NodeProcess(argv, env=env)
    # Under hogs the driver starves too: it receives deep, so that a loss is the target's.
    driver = Driver(ns, depth, rows, receive_depth=1000 if args.hogs else None,
                    markers=target in MARKER_TARGETS, catch_up=args.catch_up,
                    echo=target in PAYLOAD_TARGETS)
    status = watch_status(driver)
    hogs, stopped = [], []
    try:
        if not driver.matched():
            raise RuntimeError(f'{target} not matched:\n{proc.output()}')
        driver.publish(args.rate, args.warmup, record=False)
        time.sleep(0.3)
        before = _counts(status)
        cpu0 = cpu_seconds(proc.proc.pid)
        recovery = args.recovery if args.hogs else 0.0
        if args.hogs:
            hogs = start_hogs(args.hogs)
            timer = threading.Timer(args.duration, lambda: (stop_hogs(hogs),
                                                            stopped.append(time.time_ns())))
            timer.start()
        sent = driver.publish(args.rate, args.duration + recovery, record=True)
        time.sleep(1.0)
        cpu1 = cpu_seconds(proc.proc.pid)
        driver.recording = False
        after = _counts(status)
        final = dict(status)
    finally:
        if hogs:
            timer.cancel()
            stop_hogs(hogs)
        driver.close()
        code = proc.stop()
    sent_set = set(sent)
    lat = np.array([(r - s) * 1e-6 for s, r in driver.received if s in sent_set])
    counts = {k: after[k] - before[k] for k in after}
    served = {s for s, _ in driver.received}
    unserved_after = [s for s in sent if s not in served and stopped and s >= stopped[0]]
    bound_ms = args.max_latency * 1e3
    return {'target': target, 'depth': depth, 'sent': len(sent), 'received': lat.size,
            'skipped': driver.skipped,
            'late': counts['setpoints_late'], 'lost': counts['setpoints_lost'],
            'dropped': counts['setpoints_dropped'],
            'published': counts['commands_published'],
            'over_bound': int((lat > bound_ms).sum()) if args.max_latency else 0,
            'node_ms': np.array([(driver.published[s] - s) * 1e-6 for s, _ in driver.received
                                 if s in sent_set]),
            'recovery_ms': ((max(unserved_after) - stopped[0]) * 1e-6 if unserved_after
                            else 0.0) if stopped else float('nan'),
            'loss': 1.0 - lat.size / max(len(sent), 1),
            'p50': np.percentile(lat, 50) if lat.size else float('nan'),
            'p99': np.percentile(lat, 99) if lat.size else float('nan'),
            'max': lat.max() if lat.size else float('nan'),
            'cpu_us': (cpu1 - cpu0) / max(len(sent), 1) * 1e6, 'exit': code,
            'markers': driver.markers,
            'payload_state': final.get('payload_state', '-')}


# ------------------------------------------------------------------------- profile
#: The per-set path of dynamics_node, as the profile mode times it (wall time per call).
#: Each revision is profiled by its own bench (a baseline runs from its worktree), so a
#: baseline older than these stages shows its own names (e.g. ``setpoint_values_into``).
PROFILE_STAGES = (
    ('take pose', 'rclpy take: DDS sample -> bytes (serialized) or PoseStamped', None),
    ('take twist', 'rclpy take: TwistStamped', None),
    ('take accel', 'rclpy take: AccelStamped', None),
    ('take empty', 'takes that found nothing (round robin: subscriptions with a publisher)',
     None),
    ('sequence gaps', 'losses.SequenceGaps.take_info, 3 per set', None),
    ('read setpoints', 'cdr_setpoint readers: bytes -> (stamp, frame, values), 3 per set',
     tuple(f'msg_adapters.cdr_setpoint:read_{kind}_stamped'
           for kind in ('pose', 'twist', 'accel'))),
    ('sync.add', 'ExactSync.add, 3 per set', 'upspru_dynamics.logic.sync:ExactSync.add'),
    ('setpoint_values_into', 'cdr_setpoint.setpoint_values_into: values -> state row (before)',
     None),
    ('serve', 'Server.serve: lateness, the row, frames, screen, solve, judge, Outcome',
     'upspru_dynamics.logic.serving:Server.serve'),
    ('  write_setpoint', 'serving.write_setpoint: values -> state row (inside serve)',
     'upspru_dynamics.logic.serving:write_setpoint'),
    ('  solve', 'RobotModel.solve(parts=False) (inside serve)',
     'upspru_dynamics.core.model:RobotModel.solve'),
    ('  screen', 'Watchdog.screen (inside serve)',
     'upspru_dynamics.logic.watchdog:Watchdog.screen'),
    ('  judge', 'Watchdog.judge (inside serve)', 'upspru_dynamics.logic.watchdog:Watchdog.judge'),
    ('write command', 'JointStateWriter.write: the command as bytes',
     'msg_adapters.cdr_joint_state:JointStateWriter.write'),
    ('publish command', 'rclpy publish: bytes (or JointState) -> DDS', None),
    ('command history', 'measured.CommandHistory.add',
     'upspru_dynamics.logic.measured:CommandHistory.add'),
    ('status', 'the status (10 Hz, and on each level change)',
     'upspru_dynamics.nodes.managed:ManagedNode.publish_status'),
    ('housekeeping', 'the executor poll of the lean loop (50 ms, and timers due)', None),
)


def profile_node(args):
    """
    One profile run: dynamics_node in this process, its per-set path timed by stage.

    The setpoint subscriptions are served by the lean loop itself with each
    take and callback timed (``bench.timed_spin.TimedSpinner``); the callees
    are wrapped with timers (about 0.2 us each). Prints one JSON line: per
    stage the calls and the median wall time per call [ns]; the sets; the
    process CPU time per set.
    """
    import json
    os.environ.update(harness.ros_env(DOMAIN))
    from bench.timed_spin import StageTimer, time_publishes, time_stages, TimedSpinner
    import rclpy
    from upspru_dynamics.nodes import dynamics_node
    timer = StageTimer('wall')
    times = timer.times
    # public names, timed before the node is built (it captures its readers when configured)
    time_stages(timer, PROFILE_STAGES)
    time_publishes(timer)

    rclpy.init(args=['--ros-args', '-r', '__ns:=/bench_profile', '-p',
                     f'qos.depth:={args.depths[-1]}'])
    node = dynamics_node.DynamicsNode(lean=True)
    spinner = TimedSpinner(node, timer, node.realtime,
                           take_stage=lambda sub: 'take ' + sub.topic_name.rsplit('/', 1)[1])
    print('ready', flush=True)
    spinner.spin_while(lambda: timer.started is None
                       or time.monotonic() < timer.started + args.duration)
    cpu = time.process_time() - timer.cpu0
    sets = max(len(times.get('take pose', ())), 1)
    print(json.dumps({'sets': sets, 'cpu_us': cpu / sets * 1e6, 'stages': {
        name: [len(v), statistics.median(v)] for name, v in times.items()}}), flush=True)
    node.destroy_node()
    rclpy.try_shutdown()
    return 0


def profile_driver(args, rows):
    """Drive the profile run's node: --rate for --duration s (after a warm-up)."""
    driver = Driver('/bench_profile', args.depths[-1], rows)
    try:
        if not driver.matched():
            raise RuntimeError('profile node not matched')
        driver.publish(args.rate, args.duration + 1.0, record=False)
    finally:
        driver.close()
    return 0


def profile(args):
    """Alternate profile runs of this checkout and ``--baseline`` (ABBA); print the medians."""
    import json
    variants = ['current'] + (['baseline'] if args.baseline else [])
    trees = {'current': REPO}
    if args.baseline:
        trees['baseline'] = harness.worktree(args.baseline)
    runs = {v: [] for v in variants}
    for r in range(args.rounds):
        for variant in variants if r % 2 == 0 else variants[::-1]:
            common = ['--duration', str(args.duration), '--rate', str(args.rate),
                      '--depths', str(args.depths[-1])]
            # The baseline's own node and profile, run from its worktree (imports from cwd).
            node = subprocess.Popen([sys.executable, '-m', 'bench.bench_node', 'profile-node',
                                     *common], stdout=subprocess.PIPE, text=True,
                                    cwd=trees[variant])
            assert node.stdout.readline().strip() == 'ready'
            driver = subprocess.Popen([sys.executable, '-m', 'bench.bench_node',
                                       'profile-driver', *common], cwd=REPO)
            result = json.loads(node.stdout.read().strip().splitlines()[-1])
            node.wait()
            driver.wait()
            runs[variant].append(result)
    rev = f' against {args.baseline} (its whole node, from a worktree)' if args.baseline else ''
    print(f'profile: dynamics_node in process, {args.rate:g} Hz for {args.duration:g} s a run, '
          f'{args.rounds} round(s){rev}; load average {os.getloadavg()[0]:.2f}; per stage: '
          'median wall time per call x calls per set [us per set]', flush=True)
    print(f"{'stage':>18} " + ' '.join(f'{v:>10}' for v in variants), flush=True)
    total = dict.fromkeys(variants, 0.0)
    for stage, what, _ in PROFILE_STAGES:
        cells = []
        for v in variants:
            per_set = [res['stages'][stage][0] / res['sets'] * res['stages'][stage][1] * 1e-3
                       for res in runs[v] if stage in res['stages']]
            value = statistics.median(per_set) if per_set else float('nan')
            if not stage.startswith(' ') and per_set:
                total[v] += value
            cells.append(f'{value:10.2f}')
        print(f'{stage:>18} ' + ' '.join(cells) + f'  {what}', flush=True)
    print(f"{'sum of stages':>18} " + ' '.join(f'{total[v]:10.2f}' for v in variants),
          flush=True)
    print(f"{'process CPU/set':>18} " + ' '.join(
        f"{statistics.median(r['cpu_us'] for r in runs[v]):10.2f}" for v in variants)
        + '  (time.process_time: every thread, timers included)', flush=True)
    return 0


def print_bound(res, args):
    """Print the max_latency / hogs lines of one run."""
    bound_ms = args.max_latency * 1e3
    node_ms = res['node_ms']
    print(f"{'':>6}   publish - stamp (the command's DDS source timestamp): max "
          f"{node_ms.max() if node_ms.size else float('nan'):.1f} ms"
          + (f', {int((node_ms > bound_ms).sum())} commands over max_latency {bound_ms:g} ms;'
             f" received over it: {res['over_bound']}" if bound_ms else ''), flush=True)
    if res['target'] == 'node':
        rest = res['sent'] - res['published'] - res['late'] - res['lost']
        print(f"{'':>6}   sent {res['sent']} = published {res['published']} + late "
              f"{res['late']} + lost {res['lost']} (pose gaps) + {rest} more, against "
              f"{res['dropped']} partial sets dropped ("
              + ('every set served, late, lost or dropped' if 0 <= rest <= res['dropped']
                 else 'NOT ACCOUNTED FOR') + '); published, not received by the driver: '
              f"{res['published'] - res['received']}", flush=True)
    if args.hogs:
        if args.catch_up == 'skip':
            print(f"{'':>6}   ticks the starved driver skipped (never sent): {res['skipped']}",
                  flush=True)
        when = f"{res['recovery_ms']:.0f} ms after the hogs stopped"
        recovered = res['recovery_ms'] < (args.recovery - 0.5) * 1e3
        what = 'back to zero loss ' if recovered else 'still losing sets at the end, '
        print(f"{'':>6}   {what}{when}", flush=True)


def median_run(runs):
    """Per key, the median over the runs of one target (numbers only)."""
    return {k: statistics.median(r[k] for r in runs) for k in ('p50', 'loss', 'cpu_us')}


def main():
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('mode', nargs='?', default='bench',
                        choices=['bench', 'relay', 'profile', 'profile-node', 'profile-driver'])
    parser.add_argument('--rate', type=float, default=1000.0, help='setpoints per second')
    parser.add_argument('--duration', type=float, default=30.0, help='measured seconds')
    parser.add_argument('--warmup', type=float, default=2.0, help='unmeasured seconds first')
    parser.add_argument('--depths', type=int, nargs='+', default=[10, 100])
    parser.add_argument('--depth', type=int, default=10, help='(relay mode)')
    parser.add_argument('--targets', nargs='+', default=['relay', 'node'],
                        choices=['relay', 'node', *MARKER_TARGETS, *PAYLOAD_TARGETS],
                        help='node: markers built only for a subscriber (none here); markers / '
                        'nomarkers: markers.rate 20 / 0 Hz, robot_markers subscribed; payload '
                        '/ nopayload: payload.estimate and adapt on / off, each command '
                        'echoed as joint_states')
    parser.add_argument('--executor', default=os.environ.get('UPSPRU_EXECUTOR', 'lean'),
                        choices=['lean', 'single', 'multi', 'events'],
                        help='executor of the relay, and of the node (lean or single)')
    parser.add_argument('--workdir', default='/tmp')
    parser.add_argument('--suites', nargs='+', default=['relay', 'integration'],
                        choices=['relay', 'integration'],
                        help='relay: node vs bare relay; integration: the integration topics')
    parser.add_argument('--integration-duration', type=float, default=20.0,
                        help='measured seconds per path of the point / three-topic comparison')
    parser.add_argument('--integration-depth', type=int, default=100,
                        help='qos.depth of the integration suite (absorbs stalls of a busy host)')
    parser.add_argument('--trajectory-points', type=int, default=10000)
    parser.add_argument('--trajectory-repeats', type=int, default=11)
    parser.add_argument('--rounds', type=int, default=1,
                        help='relay suite: relay and node runs per depth (ABBA), medians')
    parser.add_argument('--hogs', type=int, default=0,
                        help='busy-loop processes running during the measured --duration')
    parser.add_argument('--recovery', type=float, default=5.0,
                        help='seconds driven after the hogs stop (with --hogs)')
    parser.add_argument('--rt-priority', type=int, default=0,
                        help='run dynamics_node under chrt -f N (SCHED_FIFO, needs the right '
                        'to; 0: the normal scheduler)')
    parser.add_argument('--catch-up', choices=['burst', 'skip'], default='burst',
                        help='ticks a stall of the driver missed: sent at once afterwards '
                        '(burst), or skipped after a stall of > 0.1 s, as demo_setpoints does')
    parser.add_argument('--max-latency', type=float, default=0.0,
                        help="the node's max_latency [s] (0: off, the default)")
    parser.add_argument('--baseline', default=None,
                        help='profile: also profile the node of this git revision (from a '
                        'worktree), alternated')
    args, _ = parser.parse_known_args()
    if args.mode == 'relay':
        return relay_main(args.depth, args.executor)
    if args.mode == 'profile':
        return profile(args)
    if args.mode == 'profile-node':
        return profile_node(args)

    from upspru_dynamics.nodes.demo_setpoints import back_and_forth
    rows = back_and_forth(args.rate).tolist()
    if args.mode == 'profile-driver':
        return profile_driver(args, rows)
    prefix = harness.install_prefix()
    print(f'driving at {args.rate:g} Hz for {args.duration:g} s per run, reliable QoS, '
          f'executor {args.executor}, {os.cpu_count()} CPUs, {args.hogs} hog(s)'
          + (f' then {args.recovery:g} s without' if args.hogs else '')
          + f', max_latency {args.max_latency:g} s, load average '
          f'{os.getloadavg()[0]:.2f}', flush=True)
    if 'integration' in args.suites:
        integration_suite(args, prefix, rows)
        print()
    if 'relay' not in args.suites:
        return 0
    results = []
    for depth in args.depths:
        for r in range(args.rounds):
            for target in args.targets if r % 2 == 0 else args.targets[::-1]:
                res = measure(target, depth, args, prefix, rows)
                res['round'] = r
                results.append(res)
                print(f"{res['target']:>6} depth {depth:>4}: received {res['received']:>6} / "
                      f"sent {res['sent']:>6} (loss {100 * res['loss']:6.3f} %)  latency p50 "
                      f"{res['p50']:7.3f} ms  p99 {res['p99']:8.3f} ms  max "
                      f"{res['max']:8.3f} ms  cpu {res['cpu_us']:6.1f} us/setpoint  exit "
                      f"{res['exit']}" + (f"  robot_markers {res['markers']}"
                                          if target in MARKER_TARGETS else ''), flush=True)
                if args.hogs or args.max_latency:
                    print_bound(res, args)
    print()
    for depth in args.depths:
        by = {}
        for r in results:
            if r['depth'] == depth:
                by.setdefault(r['target'], []).append(r)
        if 'node' in by and 'relay' in by:
            node, relay = median_run(by['node']), median_run(by['relay'])
            ratio = node['p50'] / relay['p50']
            extra = 100 * (node['loss'] - relay['loss'])
            cpu = statistics.median(n['cpu_us'] / r['cpu_us'] for n, r in
                                    zip(by['node'], by['relay']))
            print(f'depth {depth:>4}, median of {len(by["node"])} round(s): cpu node '
                  f'{node["cpu_us"]:.1f} us/set, relay {relay["cpu_us"]:.1f} us/set, '
                  f'{cpu:.2f} x (median of the per-round ratios)')
            print(f'depth {depth:>4}: node p50 {node["p50"]:.3f} ms '
                  f'({"<=" if node["p50"] <= 1.0 else ">"} 1 ms), {ratio:.2f} x relay '
                  f'({"<=" if ratio <= 1.3 else ">"} 1.3); loss {extra:+.3f} % vs relay '
                  f'({"<=" if extra <= 0.1 else ">"} +0.1 %)')
        for on_name, off_name, what, aim in (
                ('payload', 'nopayload', 'joint_states echoed: cpu payload estimated and '
                 'adapted', 1.25),
                ('markers', 'nomarkers', 'cpu markers on (20 Hz, subscribed)', 1.05)):
            if on_name in by and off_name in by:
                on, off = median_run(by[on_name]), median_run(by[off_name])
                cpu = statistics.median(a['cpu_us'] / b['cpu_us'] for a, b in
                                        zip(by[on_name], by[off_name]))
                print(f'depth {depth:>4}, median of {len(by[on_name])} round(s): {what} '
                      f'{on["cpu_us"]:.1f} us/set, off {off["cpu_us"]:.1f} us/set, {cpu:.3f} x '
                      f'(median of the per-round ratios; aim <= {aim})')
        if 'payload' in by:
            print(f'payload states at the end: {[r["payload_state"] for r in by["payload"]]}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
