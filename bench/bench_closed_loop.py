#!/usr/bin/env python3
"""
Benchmark of the closed loop demo_setpoints -> dynamics_node -> plant_node at 1 kHz.

Runs the loop (as ``closed_loop.launch.py`` configures it) for ``--seconds``
of motion after the 2 s rest phase and prints: the commands sent, served and
lost on each link; the wall time against the stamps' span, and over the motion
(from the end of the rest phase's 2 s of commands on: the real-time factor,
which a slow start, the loop still being discovered, does not dilute);
the plant's step time (its callback: take, integrate, publish; median and
p99 from its status); the core's share of it (``ServoLoop.command``, timed
here in-process on the same commands); each process's CPU use (from the
first command on: the share of the wall time, and the CPU time per command
served, which a loaded machine's slower loop does not dilute; their sum
times the rate: the cores the loop needs at full speed); the tracking
error. Not a test: numbers to read.

``--baseline REV`` also runs the loop of git revision REV (a worktree and a
second colcon build), alternating with this checkout (ABBA, ``--rounds``
runs each), and prints the medians of both.

``--profile``: plant_node and demo_setpoints run in processes of this bench
(``profile-plant``, ``profile-demo``) where each stage of their work per
message is timed (the lean loop itself, ``bench.timed_spin.TimedSpinner``,
times every take and callback; the callees are wrapped with timers, ~0.5 us
each); prints per stage the median time per call times the calls per
command [us per command], and each process's CPU time per command, for
this checkout and ``--baseline`` (REV's own profile of its own nodes, run
from its worktree). The stages are timed from outside by public names
(``timed_spin.time_stages`` of the tables here, ``time_publishes``). ``--clock thread`` (default)
times the stages in the main thread's CPU time, which a loaded machine's
preemptions do not inflate; ``wall`` in wall time.
"""

import argparse
import json
import os
from pathlib import Path
import signal
import statistics
import sys
import tempfile
import time

from bench.timed_spin import StageTimer, time_publishes, time_stages, TimedSpinner
from devkit import harness
from devkit.loop_harness import ClosedLoop
import numpy as np
from upspru_dynamics import RobotModel
from upspru_dynamics.core.simulation import Plant, ServoDrives, ServoLoop
from upspru_dynamics.core.trajectory import reference_example
from upspru_dynamics.core.units import NS_PER_S, S_PER_NS

REPO = Path(__file__).resolve().parents[1]
_JS, _SP = 'msg_adapters.cdr_joint_state:', 'msg_adapters.cdr_setpoint:'
_PLANT, _NODES = 'upspru_dynamics.logic.plant_server:PlantServer.', 'upspru_dynamics.nodes.'
#: plant_node's work per command, as the profile times it (time per call): stage, what it
#: is, what is timed ('module:name', ``timed_spin.time_stages``; None: timed otherwise).
PLANT_STAGES = (
    ('take', 'rclpy take of actuator/command: a JointState (or its bytes, raw)', None),
    ('take empty', 'takes that found nothing', None),
    ('sequence gaps', 'losses.SequenceGaps.take_info', None),
    ('read command', 'the bytes reader', _JS + 'JointStateCommands.read'),
    ('server.command', 'checks, ServoLoop, levels, PlantOutcome', _PLANT + 'command'),
    ('  core', 'RK4 + drives (inside server.command)',
     'upspru_dynamics.core.simulation:ServoLoop.command'),
    ('fill joint state', 'the joint state as bytes', _JS + 'JointStateWriter.write'),
    ('publish joint_states', 'rclpy publish: JointState (or bytes) -> DDS', None),
    ('fill pose', 'the ground truth as bytes', _SP + 'PoseStampedWriter.write_platform'),
    ('publish platform_pose', 'rclpy publish of sim/platform_pose', None),
    ('step time', 'the step-time histogram', _PLANT + 'step_time'),
    ('callback rest', 'the command callback minus the stages above it', None),
    ('status', '10 Hz, and on level changes', _NODES + 'managed:ManagedNode.publish_status'),
    ('housekeeping', 'the executor poll of the lean loop (every 50 ms)', None),
)
#: demo_setpoints' work per setpoint set (three messages, or one point).
DEMO_STAGES = (
    ('take answers', 'rclpy takes of the loop_topics and their stamps',
     _NODES + 'demo_setpoints:DemoSetpoints.take_answers'),
    ('fill', 'the writers: three, or the point',
     (_SP + 'SetpointWriter.write', 'msg_adapters.cdr:SinglePointWriter.write')),
    ('publish pose', 'rclpy publish of setpoint/pose', None),
    ('publish twist', 'rclpy publish of setpoint/twist', None),
    ('publish accel', 'rclpy publish of setpoint/accel', None),
    ('publish point', 'rclpy publish of setpoint/point (setpoint_topics: point, the loop)', None),
    ('tick rest', 'tick minus the stages above it', None),
    ('housekeeping', 'the executor poll (every 50 ms)', None),
)


def cpu_seconds(pid):
    """User + system CPU time [s] of a process (Linux /proc)."""
    with open(f'/proc/{pid}/stat') as handle:
        fields = handle.read().rsplit(')', 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf('SC_CLK_TCK')


def core_step_us(count=3000):
    """Median time [us] of ``ServoLoop.command`` (one RK4 step + drives) at 1 kHz."""
    model = RobotModel.default()
    t, states = reference_example().sample(1000.0)
    sol = model.solve_batch(states, parts=False)
    loop = ServoLoop(Plant(model, states[0]), ServoDrives(model.transmission))
    rows = list(zip(t.tolist(), sol.q.tolist(), sol.qd.tolist(), sol.tau.tolist()))[:count]
    times = []
    for tk, q, qd, tau in rows:
        start = time.perf_counter()
        loop.command(tk, q, qd, tau)
        times.append(time.perf_counter() - start)
    return statistics.median(times) * 1e6


def newest_state(rec):
    """Return the stamp [ns] of the joint state ``rec`` received last."""
    with rec.lock:
        return next(reversed(rec.states))


def run_loop(prefix, args, children=None):
    """One closed-loop run; a dict of its numbers (and the lines to print)."""
    want = int((2.0 + args.seconds) * args.rate)
    with ClosedLoop(prefix, args.domain, '/bench_closed_loop', rate=args.rate,
                    children=children, demo_params=args.demo_param) as loop:
        rec = loop.recorder
        procs = {name: proc.proc.pid for name, proc in loop.procs}
        harness.wait_for(lambda: len(rec.commands) >= 1, 60.0)
        cpu0 = {name: cpu_seconds(pid) for name, pid in procs.items()}
        wall0, served0 = time.monotonic(), len(rec.states)
        rest = int(2.0 * args.rate)
        if not harness.wait_for(lambda: len(rec.states) >= rest, 60.0):
            raise RuntimeError(f'the loop answered {len(rec.states)} joint states in 60 s, '
                               f'fewer than the rest phase ({rest}): is the plant running?')
        motion0 = (time.monotonic(), newest_state(rec))
        harness.wait_for(lambda: len(rec.states) >= want, 4 * args.seconds + 60.0)
        wall, served = time.monotonic() - wall0, len(rec.states) - served0
        motion = time.monotonic() - motion0[0], (newest_state(rec) - motion0[1]) * S_PER_NS
        cpu = {name: cpu_seconds(pid) - cpu0[name] for name, pid in procs.items()}
        time.sleep(0.5)                                 # a last plant status
        stamps, errors = rec.errors()
        status = rec.last_status()
    commands = np.array(sorted(rec.commands))
    span = (commands[-1] - commands[0]) * S_PER_NS
    expected = int(round(span * args.rate)) + 1
    step = np.diff(commands)
    gaps = step > 1.5 * NS_PER_S / args.rate
    moving = commands[1:] > commands[0] + 2.5 * NS_PER_S          # after the rest phase (2 s)
    missing = int(np.round(step[gaps & moving] * args.rate * S_PER_NS).sum()
                  - (gaps & moving).sum())
    shares = {name: 100 * c / wall for name, c in cpu.items()}
    per_command = {name: c / max(served, 1) * 1e6 for name, c in cpu.items()}
    lines = [
        f'commands recorded {len(commands)} over a stamp span of {span:.3f} s '
        f'(expected {expected}: {expected - len(commands)} lost or never sent, in '
        f'{int(gaps.sum())} gaps; after the rest phase {missing} in '
        f'{int((gaps & moving).sum())} gaps); joint states {len(rec.states)}',
        f"plant: commands_received {status.get('commands_received')}, steps "
        f"{status.get('steps')}, ignored {status.get('commands_ignored')}, clock_restarts "
        f"{status.get('clock_restarts')}, diverged {status.get('diverged')}",
        f'wall time {wall:.2f} s for {span:.2f} s of stamps; the motion {motion[0]:.2f} s for '
        f'{motion[1]:.2f} s: real-time factor {motion[1] / motion[0]:.3f}',
        f"plant step time (callback) median {status.get('step_time_median_ms')} ms, "
        f"p99 {status.get('step_time_p99_ms')} ms",
        'CPU use over the run: ' + ', '.join(f'{n} {s:.0f} %' for n, s in shares.items())
        + f' (total {sum(shares.values()) / 100:.2f} cores)',
        'CPU per command served: ' + ', '.join(f'{n} {c:.0f} us' for n, c in
                                               per_command.items())
        + f' (total {sum(per_command.values()):.0f} us: '
        f'{sum(per_command.values()) * args.rate * 1e-6:.2f} cores at {args.rate:g} Hz)',
        f'tracking max |q - q_cmd| per actuator [m]: {np.abs(errors).max(0)} '
        f'({len(stamps)} matched stamps)',
        f'exit codes {loop.codes}',
    ]
    return {'lines': lines, 'rtf': motion[1] / motion[0], 'lost': expected - len(commands),
            'states': len(rec.states), 'commands': len(commands), 'cpu': shares,
            'cores': sum(shares.values()) / 100, 'per_command': per_command,
            'cores_at_rate': sum(per_command.values()) * args.rate * 1e-6,
            'step_median_ms': float(status.get('step_time_median_ms', 'nan')),
            'step_p99_ms': float(status.get('step_time_p99_ms', 'nan')),
            'tracking': float(np.abs(errors).max()) if len(errors) else float('nan'),
            'codes': dict(loop.codes)}


def print_medians(runs):
    """Print the median over the runs of each variant, side by side."""
    variants = list(runs)
    rows = [('real-time factor', lambda r: r['rtf'], '.3f'),
            ('commands lost', lambda r: r['lost'], '.0f'),
            ('plant step median [ms]', lambda r: r['step_median_ms'], '.4f'),
            ('plant step p99 [ms]', lambda r: r['step_p99_ms'], '.4f'),
            ('total cores', lambda r: r['cores'], '.3f'),
            ('cores at the full rate', lambda r: r['cores_at_rate'], '.3f')]
    for name in runs[variants[0]][0]['cpu']:
        rows.append((f'{name} CPU [%]', lambda r, n=name: r['cpu'][n], '.1f'))
    for name in runs[variants[0]][0]['cpu']:
        rows.append((f'{name} [us/command]', lambda r, n=name: r['per_command'][n], '.0f'))
    rows.append(('tracking max [m]', lambda r: r['tracking'], '.3e'))
    print(f"{'median of ' + str(len(runs[variants[0]])) + ' run(s)':>26} "
          + ' '.join(f'{v:>12}' for v in variants), flush=True)
    for label, get, fmt in rows:
        print(f'{label:>26} ' + ' '.join(
            f'{statistics.median(get(r) for r in runs[v]):>12{fmt}}' for v in variants),
            flush=True)


def bench(args):
    """Run the loop's real executables: this checkout, alternating with --baseline (ABBA)."""
    prefixes = {'current': harness.install_prefix()}
    if args.baseline:
        prefixes['baseline'] = harness.prefix_of(harness.worktree(args.baseline))
    variants = list(prefixes)
    want = int((2.0 + args.seconds) * args.rate)
    print(f'closed loop at {args.rate:g} Hz for 2 s rest + {args.seconds:g} s '
          f'({want} commands), {os.cpu_count()} cores, load average '
          f'{os.getloadavg()[0]:.2f}; variants {", ".join(variants)}'
          + (f' (baseline: {args.baseline})' if args.baseline else ''), flush=True)
    runs = {v: [] for v in variants}
    for r in range(args.rounds):
        for variant in variants if r % 2 == 0 else variants[::-1]:
            res = run_loop(prefixes[variant], args)
            runs[variant].append(res)
            print(f'--- {variant}, round {r + 1} (load average {os.getloadavg()[0]:.2f})',
                  flush=True)
            for line in res['lines']:
                print('  ' + line, flush=True)
    print(f'of which the core (ServoLoop.command) median {core_step_us():.0f} us')
    if args.rounds > 1 or args.baseline:
        print_medians(runs)


# ------------------------------------------------------------------------- profile
def _run_until_sigint(run, context):
    """Call ``run()``; an end by SIGINT (or an error while the context shuts down) returns."""
    from rclpy.executors import ExternalShutdownException
    try:
        run()
    except (ExternalShutdownException, KeyboardInterrupt):
        pass
    except Exception:
        if context.ok():
            raise


def _write_result(path, timer):
    counted, cpu = timer.count, (timer.cpu1 or 0.0) - (timer.cpu0 or 0.0)
    stages = {name: [len(v), statistics.median(v)] for name, v in timer.times.items() if v}
    probe = StageTimer('thread' if timer.clock is time.thread_time_ns else 'wall')
    noop = probe.wrap('noop', lambda: None)
    for _ in range(2000):
        noop()
    Path(path).write_text(json.dumps({'count': counted, 'cpu_us': cpu / max(counted, 1) * 1e6,
                                      'stages': stages,
                                      'timer_ns': statistics.median(probe.times['noop'])}))


def profile_plant(args, ros_args):
    """plant_node in this process, served by the lean loop with its stages timed, until SIGINT."""
    import rclpy
    from upspru_dynamics.nodes import plant_node
    timer = StageTimer(args.clock)
    time_stages(timer, PLANT_STAGES)
    time_publishes(timer)
    rclpy.init(args=ros_args)
    node = plant_node.PlantNode(lean=True)
    inside = ('read command', 'server.command', 'fill joint state', 'publish joint_states',
              'fill pose', 'publish platform_pose', 'step time', 'status')

    def served(subscription, callback):
        return timer.counted(timer.rest('callback rest', callback, inside))
    spinner = TimedSpinner(node, timer, node.realtime, callback=served)
    _run_until_sigint(spinner.spin, node.context)
    _write_result(args.out, timer)
    return 0


def profile_demo(args, ros_args):
    """demo_setpoints in this process with its per-set stages timed, until SIGINT."""
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.signals import SignalHandlerOptions
    from upspru_dynamics.nodes import demo_setpoints
    timer = StageTimer(args.clock)
    time_stages(timer, DEMO_STAGES)
    time_publishes(timer)
    rclpy.init(args=ros_args, signal_handler_options=SignalHandlerOptions.NO)
    stop = []
    signal.signal(signal.SIGINT, lambda *_: stop.append(rclpy.try_shutdown()))
    node = demo_setpoints.DemoSetpoints()
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    executor.spin_once = timer.wrap('housekeeping', executor.spin_once)
    inside = ('fill', 'publish pose', 'publish twist', 'publish accel', 'publish point')
    tick = timer.counted(timer.rest('tick rest', node.tick, inside))

    def timed_tick(*a):
        if timer.started is None:       # the first tick starts the count
            timer.start()
        return tick(*a)
    node.tick = timed_tick
    _run_until_sigint(lambda: node.run(executor), node.context)
    _write_result(args.out, timer)
    return 0


def profile(args):
    """Profile runs of this checkout and --baseline, alternating (ABBA); the median table."""
    trees = {'current': REPO}
    if args.baseline:
        trees['baseline'] = harness.worktree(args.baseline)
    prefixes = {v: harness.install_prefix() if tree == REPO else harness.prefix_of(tree)
                for v, tree in trees.items()}
    variants = list(trees)
    tmp = Path(tempfile.mkdtemp(prefix='upspru_profile_out_'))
    results = {v: {'plant': [], 'demo': [], 'loop': []} for v in variants}
    print(f'profile: the closed loop at {args.rate:g} Hz, 2 s rest + {args.seconds:g} s a run, '
          f'{args.rounds} round(s), plant_node and demo_setpoints timed in process'
          + (f'; baseline {args.baseline} (its whole loop and profile, from a worktree)'
             if args.baseline else ''), flush=True)
    for r in range(args.rounds):
        for variant in variants if r % 2 == 0 else variants[::-1]:
            tree = trees[variant]
            outs = {k: tmp / f'{k}-{variant}-{r}.json' for k in ('plant', 'demo')}
            # each revision's own profile of its own nodes (its bench, from its tree)
            children = {name: ([sys.executable, str(tree / 'bench' / 'bench_closed_loop.py'),
                                f'profile-{k}', '--out', str(outs[k]), '--clock', args.clock],
                               tree)
                        for k, name in (('plant', 'plant_node'), ('demo', 'demo_setpoints'))}
            res = run_loop(prefixes[variant], args, children)
            results[variant]['loop'].append(res)
            print(f'--- {variant}, round {r + 1}: RTF {res["rtf"]:.3f}, lost {res["lost"]}, '
                  + ', '.join(f'{n} {s:.0f} %' for n, s in res['cpu'].items())
                  + f' (load average {os.getloadavg()[0]:.2f})', flush=True)
            for k, path in outs.items():
                results[variant][k].append(json.loads(path.read_text()))
    for kind, stages, unit in (('plant', PLANT_STAGES, 'command'),
                               ('demo', DEMO_STAGES, 'setpoint set')):
        print(f'{kind}: median {args.clock} time per call x calls per {unit} '
              f'[us per {unit}]',
              flush=True)
        print(f"{'stage':>22} " + ' '.join(f'{v:>10} {"calls":>6}' for v in variants),
              flush=True)
        total = dict.fromkeys(variants, 0.0)
        for stage, what, _ in stages:
            cells = []
            for v in variants:
                runs = [res for res in results[v][kind] if stage in res['stages']]
                per = [res['stages'][stage][0] / res['count'] * res['stages'][stage][1] * 1e-3
                       for res in runs]
                calls = [res['stages'][stage][0] / res['count'] for res in runs]
                value = statistics.median(per) if per else float('nan')
                if per and not stage.startswith(' '):
                    total[v] += value
                cells.append(f'{value:10.2f} '
                             f'{statistics.median(calls) if calls else float("nan"):6.2f}')
            print(f'{stage:>22} ' + ' '.join(cells) + f'  {what}', flush=True)
        print(f"{'sum of stages':>22} " + ' '.join(f'{total[v]:10.2f}' for v in variants),
              flush=True)
        print(f"{'process CPU/' + unit:>22} " + ' '.join(
            f"{statistics.median(r['cpu_us'] for r in results[v][kind]):10.2f}"
            for v in variants) + '  (time.process_time, every thread)', flush=True)
        print(f"{'timer overhead/call':>22} " + ' '.join(
            f"{statistics.median(r['timer_ns'] for r in results[v][kind]) * 1e-3:10.2f}"
            for v in variants) + '  (a timed no-op: in each stage measured)', flush=True)
    print_medians({v: results[v]['loop'] for v in variants})
    return 0


def main():
    argv = sys.argv[1:]
    ros_args = []
    if '--ros-args' in argv:
        k = argv.index('--ros-args')
        argv, ros_args = argv[:k], ['--ros-args', *argv[k + 1:]]
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[1])
    parser.add_argument('mode', nargs='?', default='bench',
                        choices=['bench', 'profile-plant', 'profile-demo'])
    parser.add_argument('--seconds', type=float, default=30.0, help='motion after the rest')
    parser.add_argument('--rate', type=float, default=1000.0, help='setpoint rate [Hz]')
    parser.add_argument('--domain', default='bench_closed_loop',
                        help='ROS_DOMAIN_ID or its name in devkit.domains (+ offset)')
    parser.add_argument('--rounds', type=int, default=1, help='runs of each variant (ABBA)')
    parser.add_argument('--baseline', default='',
                        help='git revision of plant_node, demo_setpoints and plant_server to '
                        'alternate with')
    parser.add_argument('--profile', action='store_true',
                        help='time the stages of plant_node and demo_setpoints in process')
    parser.add_argument('--clock', default='thread', choices=['thread', 'wall'],
                        help="profile: time the stages in the thread's CPU time or wall time")
    parser.add_argument('--out', default='', help='(profile children) result file')
    parser.add_argument('--demo-param', action='append', default=[], metavar='NAME:=VALUE',
                        help='a parameter of demo_setpoints (repeatable), e.g. '
                        'setpoint_topics:=point')
    args = parser.parse_args(argv)
    if args.mode == 'profile-plant':
        return profile_plant(args, ros_args)
    if args.mode == 'profile-demo':
        return profile_demo(args, ros_args)
    if args.profile:
        return profile(args)
    return bench(args)


if __name__ == '__main__':
    sys.exit(main())
