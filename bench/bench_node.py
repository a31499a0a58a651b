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
"""

import argparse
import os
from pathlib import Path
import sys
import time

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))
sys.path.insert(0, str(REPO / 'test'))           # harness: the checkout's test support

import harness  # noqa: E402, I100
from upspru_dynamics.nodes.lean_spin import lean_group, LeanSpinner  # noqa: E402
from upspru_dynamics.testing import spin_in_thread  # noqa: E402

NS_PER_S = 1_000_000_000
DOMAIN = 29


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
    out = JointState(name=['act0', 'act1', 'act2', 'act3'], position=[0.0] * 4,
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

    def __init__(self, namespace, depth, rows):
        import rclpy
        from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
        from geometry_msgs.msg import AccelStamped, PoseStamped, TwistStamped
        from sensor_msgs.msg import JointState
        self.rows = rows
        self.context = rclpy.Context()
        rclpy.init(context=self.context, domain_id=harness.domain(DOMAIN))
        self.node = rclpy.create_node('bench_driver', namespace=namespace,
                                      context=self.context)
        qos = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=depth,
                         reliability=ReliabilityPolicy.RELIABLE)
        self.msgs = (PoseStamped(), TwistStamped(), AccelStamped())
        for msg in self.msgs:
            msg.header.frame_id = 'base'
        self.pubs = [self.node.create_publisher(type(m), f'setpoint/{t}', qos)
                     for m, t in zip(self.msgs, ('pose', 'twist', 'accel'))]
        self.sub = self.node.create_subscription(JointState, 'actuator/command',
                                                 self._on_command, qos)
        self.received = []
        self.recording = False
        self.executor = make_executor('single', self.context)
        self.executor.add_node(self.node)
        self.thread = spin_in_thread(self.executor, self.context)

    def _on_command(self, msg):
        now = time.time_ns()
        if self.recording:
            stamp = msg.header.stamp
            self.received.append((stamp.sec * NS_PER_S + stamp.nanosec, now))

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
        rows = self.rows
        period = 1.0 / rate
        count = int(round(rate * duration))
        sent = []
        self.recording = record
        start = time.monotonic()
        for i in range(count):
            fill_setpoint(rows[i % len(rows)], pose, twist, accel)
            stamp_ns = time.time_ns()
            sec, nsec = divmod(stamp_ns, NS_PER_S)
            for msg in self.msgs:
                msg.header.stamp.sec = sec
                msg.header.stamp.nanosec = nsec
            self.pubs[0].publish(pose)
            self.pubs[1].publish(twist)
            self.pubs[2].publish(accel)
            if record:
                sent.append(stamp_ns)
            delay = start + (i + 1) * period - time.monotonic()
            if delay > 0:
                time.sleep(delay)
        return sent

    def close(self):
        import rclpy
        rclpy.try_shutdown(context=self.context)
        self.thread.join(2.0)
        self.node.destroy_node()


def cpu_seconds(pid):
    """Return utime + stime of a process [s], from /proc."""
    fields = Path(f'/proc/{pid}/stat').read_text().rsplit(')', 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf('SC_CLK_TCK')


def measure(target, depth, args, prefix, rows):
    """One run: start the target, drive it, return a result dict."""
    ns = f'/bench_{target}_{depth}'
    env = harness.ros_env(DOMAIN, prefix)
    env['UPSPRU_EXECUTOR'] = args.executor
    if target == 'node':
        params = Path(args.workdir) / f'node_{depth}.yaml'
        params.write_text('/**:\n  ros__parameters:\n    qos:\n'
                          f'      depth: {depth}\n')
        argv = [harness.executable(prefix, 'dynamics_node'), '--ros-args', '--params-file',
                params, '-r', f'__ns:={ns}']
    else:
        argv = [sys.executable, __file__, 'relay', '--depth', str(depth), '--executor',
                args.executor, '--ros-args', '-r', f'__ns:={ns}']
    proc = harness.NodeProcess(argv, env=env)
    driver = Driver(ns, depth, rows)
    try:
        if not driver.matched():
            raise RuntimeError(f'{target} not matched:\n{proc.output()}')
        driver.publish(args.rate, args.warmup, record=False)
        time.sleep(0.3)
        cpu0 = cpu_seconds(proc.proc.pid)
        sent = driver.publish(args.rate, args.duration, record=True)
        time.sleep(1.0)
        cpu1 = cpu_seconds(proc.proc.pid)
        driver.recording = False
    finally:
        driver.close()
        code = proc.stop()
    sent_set = set(sent)
    lat = np.array([(r - s) * 1e-6 for s, r in driver.received if s in sent_set])
    return {'target': target, 'depth': depth, 'sent': len(sent), 'received': lat.size,
            'loss': 1.0 - lat.size / max(len(sent), 1),
            'p50': np.percentile(lat, 50) if lat.size else float('nan'),
            'p99': np.percentile(lat, 99) if lat.size else float('nan'),
            'max': lat.max() if lat.size else float('nan'),
            'cpu_us': (cpu1 - cpu0) / max(len(sent), 1) * 1e6, 'exit': code}


def main():
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('mode', nargs='?', default='bench', choices=['bench', 'relay'])
    parser.add_argument('--rate', type=float, default=1000.0, help='setpoints per second')
    parser.add_argument('--duration', type=float, default=30.0, help='measured seconds')
    parser.add_argument('--warmup', type=float, default=2.0, help='unmeasured seconds first')
    parser.add_argument('--depths', type=int, nargs='+', default=[10, 100])
    parser.add_argument('--depth', type=int, default=10, help='(relay mode)')
    parser.add_argument('--targets', nargs='+', default=['relay', 'node'],
                        choices=['relay', 'node'])
    parser.add_argument('--executor', default=os.environ.get('UPSPRU_EXECUTOR', 'lean'),
                        choices=['lean', 'single', 'multi', 'events'],
                        help='executor of the node and the relay')
    parser.add_argument('--workdir', default='/tmp')
    args, _ = parser.parse_known_args()
    if args.mode == 'relay':
        return relay_main(args.depth, args.executor)

    from upspru_dynamics.nodes.demo_setpoints import back_and_forth
    rows = back_and_forth(args.rate).tolist()
    prefix = harness.install_prefix()
    print(f'driving at {args.rate:g} Hz for {args.duration:g} s per run, reliable QoS, '
          f'executor {args.executor}, {os.cpu_count()} CPUs', flush=True)
    results = []
    for depth in args.depths:
        for target in args.targets:
            res = measure(target, depth, args, prefix, rows)
            results.append(res)
            print(f"{res['target']:>6} depth {depth:>4}: received {res['received']:>6} / "
                  f"sent {res['sent']:>6} (loss {100 * res['loss']:6.3f} %)  latency p50 "
                  f"{res['p50']:7.3f} ms  p99 {res['p99']:8.3f} ms  max {res['max']:8.3f} ms"
                  f"  cpu {res['cpu_us']:6.1f} us/setpoint  exit {res['exit']}", flush=True)
    print()
    for depth in args.depths:
        by = {r['target']: r for r in results if r['depth'] == depth}
        if 'node' in by and 'relay' in by:
            node, relay = by['node'], by['relay']
            ratio = node['p50'] / relay['p50']
            extra = 100 * (node['loss'] - relay['loss'])
            print(f'depth {depth:>4}: node p50 {node["p50"]:.3f} ms '
                  f'({"<=" if node["p50"] <= 1.0 else ">"} 1 ms), {ratio:.2f} x relay '
                  f'({"<=" if ratio <= 1.3 else ">"} 1.3); loss {extra:+.3f} % vs relay '
                  f'({"<=" if extra <= 0.1 else ">"} +0.1 %)')
    return 0


if __name__ == '__main__':
    sys.exit(main())
