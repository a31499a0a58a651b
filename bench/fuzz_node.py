"""
Topic-level fuzzer of dynamics_node: hostile setpoints over real DDS (make fuzz).

A seeded generator (the seed is printed; ``--seed`` replays a run) makes
setpoint sets of every hostile kind: NaN, +-inf, +-1e308 and denormals in
any field of pose, twist and accel; quaternions of random norm (0 too); x/y
offsets; poses beyond the joint limits and at or near the singular valley
(zero yaw); wrong and empty frame ids; duplicate, reordered and zero stamps;
partial sets (a pose with no matching twist or accel, mismatched stamps);
bursts far above the rate. Known-good setpoints (the reference example) are
interleaved throughout; some of them are barriers the fuzzer waits for.

An oracle in this process judges every complete set as the node must
(``Watchdog`` screening and judging, ``RobotModel.solve`` for the numbers),
in send order: sets with strictly increasing stamps complete in send order
whatever the interleaving of the three topics, so the outcome is
deterministic. Checked after a run: no NaN or infinity on
``actuator/command``; no command for a rejected or never-complete set;
every set the oracle serves (every good one among them) is served, once,
and matches the core to 1e-9; the node is alive; the watchdog's counters
equal the fuzzer's: ``setpoints_received`` = complete sets sent,
``commands_published`` = commands seen, ``setpoints_rejected`` = the rest.

The node runs with ``qos.depth`` 1000 (and the fuzzer's topics too) so that
bursts are queued, not overwritten: every message sent reaches the node.
"""

import argparse
import math
import os
from pathlib import Path
import sys
import time

import numpy as np

REPO = Path(__file__).resolve().parents[1]
if str(REPO) not in sys.path:
    sys.path.insert(0, str(REPO))

from msg_adapters import fill_setpoint  # noqa: E402, I100
from upspru_dynamics import PlatformState, RobotModel  # noqa: E402
from upspru_dynamics.nodes import harness  # noqa: E402
from upspru_dynamics.trajectory import euler_to_quaternion, reference_example  # noqa: E402
from upspru_dynamics.watchdog import ERROR, Watchdog, WatchdogConfig  # noqa: E402

NS_PER_S = 1_000_000_000
DOMAIN = 30
DEPTH = 1000
BASE = 'base'
#: Values put into any field.
HOSTILE = (math.nan, -math.nan, math.inf, -math.inf, 1e308, -1e308, 5e-324, -5e-324,
           2.2250738585072014e-309, -1e-310, 1.7976931348623157e308, 1e30, -1e30, 1e6, 0.0)
BAD_FRAMES = ('', 'world', 'Base', 'base ', ' base', 'bas', 'base/', 'bäse', 'x' * 300)
QUAT_NORMS = (0.0, 1e-300, 1e-8, 0.5, 0.99, 0.9989, 0.9995, 0.99999, 1.000001, 1.0005,
              1.0011, 1.01, 2.0, 1e10, 1e300)
PLANAR = (0, 1, 7, 8, 13, 14)
#: Kind of item -> weight in the mix.
KINDS = {'good': 28, 'value': 22, 'quaternion': 8, 'planar': 7, 'limits': 5, 'valley': 7,
         'random_pose': 4, 'frame': 5, 'partial': 6, 'duplicate': 3, 'reordered': 3,
         'zero_stamp': 2}


def good_rows():
    """Known-good setpoint rows (19 columns): the reference example, 401 samples."""
    return reference_example()(np.linspace(0.0, 4.0, 401)).data[:, :19].copy()


# ---------------------------------------------------------------------------- oracle
class Oracle:
    """Judges complete sets as dynamics_node does (default parameters); keeps the latch."""

    def __init__(self, model=None):
        import msg_adapters as adapt
        self.adapt = adapt
        self.model = model or RobotModel.default()
        self.state = PlatformState.zeros()
        self.data = self.state.data
        self.watchdog = Watchdog(WatchdogConfig(joint_limits=self.model.joint_limits))

    def judge(self, pose, twist, accel):
        """(q, qd, effort) as one (12,) array if the node must serve the set, else None."""
        adapt, wd, data = self.adapt, self.watchdog, self.data
        if any(m.header.frame_id != BASE for m in (pose, twist, accel)):
            wd.reject('frame')
            return None
        adapt.pose_into(pose, data)
        adapt.twist_into(twist, data)
        adapt.accel_into(accel, data)
        if wd.screen(data) is not None:
            wd.reject('screen')
            return None
        try:
            sol = self.model.solve(self.state, parts=False)
        except ValueError:
            try:
                det, icond = self.model.singularity(self.state.position, self.state.orientation)
            except ValueError:
                det, icond = math.nan, math.nan
            wd.reject('solve', None, det, icond)
            return None
        wd.judge(sol.q, sol.qd, sol.tau, sol.det_jacobian, sol.inverse_condition)
        if wd.level == ERROR:
            return None
        wd.published()
        return np.concatenate([sol.q, sol.qd, sol.tau]).astype(float)


# ------------------------------------------------------------------------- generator
class Generator:
    """
    Seeded source of setpoint items: ``(kind, [(topic, msg), ...], judged_stamp | None)``.

    ``judged_stamp`` is the stamp [ns] of a complete, fresh set the node must
    judge (its expected outcome is in ``expected``), else None.
    """

    def __init__(self, seed, oracle, rows):
        from geometry_msgs.msg import AccelStamped, PoseStamped, TwistStamped
        self.types = (PoseStamped, TwistStamped, AccelStamped)
        self.rng = np.random.default_rng(seed)
        self.oracle = oracle
        self.rows = rows
        self.stamp = 1_700_000_000 * NS_PER_S         # fresh stamps: strictly increasing
        self.first_stamp = self.stamp
        self.barrier_stamp = None                     # newest stamp known to be served
        self.expected = {}                            # judged stamp -> (12,) or None
        self.good = []                                # stamps of known-good sets
        self.kinds = dict.fromkeys(KINDS, 0)
        self.sent_sets = 0
        self.previous = None                          # messages of the previous complete set
        self._field = 0                               # cycles through all 19 fields
        names = list(KINDS)
        weights = np.array([KINDS[k] for k in names], dtype=float)
        self._names, self._p = names, weights / weights.sum()

    # ------------------------------------------------------------------ messages
    def next_stamp(self):
        """Return a fresh stamp: 1 ms (+ a few us) after the previous one."""
        self.stamp += NS_PER_S // 1000 + int(self.rng.integers(0, 50)) * 1000
        return self.stamp

    def messages(self, row, stamp, frames=(BASE, BASE, BASE)):
        """Pose, twist and accel messages of a 19-column row, all at ``stamp`` [ns]."""
        pose, twist, accel = (t() for t in self.types)
        for msg, frame in zip((pose, twist, accel), frames):
            msg.header.frame_id = frame
            msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(int(stamp), NS_PER_S)
        fill_setpoint(row, pose, twist, accel)
        return pose, twist, accel

    def good_row(self):
        return self.rows[int(self.rng.integers(len(self.rows)))].copy()

    # --------------------------------------------------------------------- items
    def complete(self, kind, row, frames=(BASE, BASE, BASE)):
        """Make a complete set at a fresh stamp, judged by the oracle."""
        stamp = self.next_stamp()
        msgs = self.messages(row, stamp, frames)
        self.expected[stamp] = self.oracle.judge(*msgs)
        if kind == 'good':
            self.good.append(stamp)
        self.previous = msgs
        self.sent_sets += 1
        return kind, list(enumerate(msgs)), stamp

    def barrier(self):
        """Make a known-good set the runner waits for."""
        return self.complete('good', self.good_row())

    def item(self):
        """One item of a random kind."""
        kind = self._names[int(self.rng.choice(len(self._names), p=self._p))]
        if kind in ('duplicate', 'reordered', 'zero_stamp') and (
                self.previous is None or self.barrier_stamp is None):
            kind = 'good'
        self.kinds[kind] += 1
        return getattr(self, '_' + kind)(kind)

    def _good(self, kind):
        return self.complete(kind, self.good_row())

    def _value(self, kind):
        row = self.good_row()
        rng = self.rng
        for _ in range(int(rng.integers(1, 4))):
            col = self._field if rng.random() < 0.5 else int(rng.integers(19))
            self._field = (self._field + 1) % 19
            row[col] = HOSTILE[int(rng.integers(len(HOSTILE)))]
        return self.complete(kind, row)

    def _quaternion(self, kind):
        row = self.good_row()
        rng = self.rng
        norm = QUAT_NORMS[int(rng.integers(len(QUAT_NORMS)))] if rng.random() < 0.7 \
            else float(rng.uniform(0.0, 3.0))
        if norm == 0.0 or rng.random() < 0.1:
            row[3:7] = 0.0 if norm == 0.0 else rng.normal(size=4) * norm
        else:
            row[3:7] *= norm
        return self.complete(kind, row)

    def _planar(self, kind):
        row = self.good_row()
        rng = self.rng
        for col in rng.choice(PLANAR, size=int(rng.integers(1, 4)), replace=False):
            row[col] = float(rng.choice((-1.0, 1.0)) * 10.0 ** rng.uniform(-7.0, -2.0))
        return self.complete(kind, row)

    def _pose(self, z, roll_deg, pitch_deg, yaw_deg):
        row = np.zeros(19)
        row[2] = z
        row[3:7] = euler_to_quaternion(math.radians(roll_deg), math.radians(pitch_deg),
                                       math.radians(yaw_deg))
        if self.rng.random() < 0.5:                           # with some motion
            row[9], row[15] = self.rng.normal(0.0, 0.05), self.rng.normal(0.0, 0.5)
            row[10:13] = self.rng.normal(0.0, 0.05, 3)
        return row

    def _limits(self, kind):
        rng = self.rng
        z = float(rng.choice((rng.uniform(0.05, 0.36), rng.uniform(0.55, 1.0))))
        return self.complete(kind, self._pose(z, rng.normal(0, 5), rng.normal(0, 5),
                                              rng.uniform(-30, 30)))

    def _valley(self, kind):
        rng = self.rng
        yaw = 0.0 if rng.random() < 0.3 else float(rng.normal(0.0, 1.5))
        tilt = 0.0 if rng.random() < 0.5 else 1.0
        return self.complete(kind, self._pose(float(rng.uniform(0.38, 0.52)),
                                              tilt * rng.normal(0, 2), tilt * rng.normal(0, 2),
                                              yaw))

    def _random_pose(self, kind):
        rng = self.rng
        row = self.good_row()
        row[2] = rng.uniform(0.0, 1.0)
        quat = rng.normal(size=4)
        row[3:7] = quat / np.linalg.norm(quat)
        return self.complete(kind, row)

    def _frame(self, kind):
        rng = self.rng
        frames = [BASE, BASE, BASE]
        for k in rng.choice(3, size=int(rng.integers(1, 4)), replace=False):
            frames[k] = BAD_FRAMES[int(rng.integers(len(BAD_FRAMES)))]
        return self.complete(kind, self.good_row(), tuple(frames))

    def _partial(self, kind):
        """Make a proper subset of a set (fresh stamps), or a set with mismatched stamps."""
        rng = self.rng
        stamp = self.next_stamp()
        msgs = self.messages(self.good_row(), stamp)
        if rng.random() < 0.3:                                 # stamps that do not match
            other = self.next_stamp()
            k = int(rng.integers(3))
            msgs[k].header.stamp.sec, msgs[k].header.stamp.nanosec = divmod(other, NS_PER_S)
            return kind, list(enumerate(msgs)), None
        keep = [k for k in range(3) if rng.random() < 0.5]
        if len(keep) == 3:
            keep = keep[:2]
        if not keep:
            keep = [0]                                         # a pose alone
        return kind, [(k, msgs[k]) for k in keep], None

    def _duplicate(self, kind):
        """Resend the previous complete set, the same messages (same stamp): judged once."""
        return kind, list(enumerate(self.previous)), None

    def _reordered(self, kind):
        """Make a complete set stamped before a set already served: dropped."""
        rng = self.rng
        stamp = int(rng.integers(self.first_stamp - NS_PER_S, self.barrier_stamp + 1))
        return kind, list(enumerate(self.messages(self.good_row(), stamp))), None

    def _zero_stamp(self, kind):
        return kind, list(enumerate(self.messages(self.good_row(), 0))), None


# ---------------------------------------------------------------------------- runner
def start_node(prefix, domain, namespace, workdir, extra=None):
    """Start dynamics_node as ``ros2 run`` would, queues deep enough for the bursts."""
    params = Path(workdir) / f'fuzz_params_{os.getpid()}.yaml'
    text = f'/**:\n  ros__parameters:\n    qos:\n      depth: {DEPTH}\n'
    params.write_text(text + (extra or ''))
    argv = [harness.executable(prefix, 'dynamics_node'), '--ros-args', '--params-file',
            params, '-r', f'__ns:={namespace}']
    return harness.NodeProcess(argv, env=harness.ros_env(domain, prefix))


def final_status(peer, expected_received, timeout=10.0):
    """Return the first status whose setpoints_received reaches the count (or the last)."""
    def reached(status):
        value = harness.key_values(status).get('setpoints_received', '0')
        return int(value) >= expected_received

    status = peer.wait_status(reached, timeout=timeout)
    if status is None and peer.statuses:
        status = peer.statuses[-1]
    if status is not None:                           # one more, to see nothing follows
        later = peer.wait_status(lambda s: True, start=peer.status_mark(), timeout=1.0)
        status = later or status
    return status


def run(count, seed, peer, node, rate=5000.0, burst=(50, 400), log=None):
    """
    Send ``count`` complete-or-not items through ``peer``; return the report dict.

    Items go in chunks published back to back (bursts of ``burst`` items now
    and then), paced to ``rate`` items/s on average; each chunk ends with a
    good barrier set whose command is awaited.
    """
    rng = np.random.default_rng(seed + 1)
    gen = Generator(seed, Oracle(), good_rows())
    pubs = peer.pubs
    failures = []
    items = 0
    start = time.monotonic()
    next_report = start + 5.0
    gen.barrier_stamp = None
    first = gen.barrier()
    for topic, msg in first[1]:
        pubs[topic].publish(msg)
    if peer.wait_command(first[2], 10.0) is None:
        failures.append(f'the first good setpoint {first[2]} was not served')
        return report(gen, peer, node, failures, time.monotonic() - start, items)
    gen.barrier_stamp = first[2]
    while items < count and not failures:
        size = int(rng.integers(*burst)) if rng.random() < 0.1 else int(rng.integers(5, 40))
        size = min(size, count - items)
        chunk = [gen.item() for _ in range(size)]
        chunk.append(gen.barrier())
        t0 = time.monotonic()
        for _, msgs, _ in chunk:
            for topic, msg in msgs:
                pubs[topic].publish(msg)
        items += size
        barrier = chunk[-1][2]
        if peer.wait_command(barrier, 10.0) is None:
            failures.append(f'barrier setpoint {barrier} not served within 10 s '
                            f'(node alive: {node.alive()})')
            break
        gen.barrier_stamp = barrier
        pause = len(chunk) / rate - (time.monotonic() - t0)
        if pause > 0:
            time.sleep(pause)
        if log is not None and time.monotonic() > next_report:
            next_report += 5.0
            log(f'  {items} items, {len(peer.command_log)} commands, '
                f'{time.monotonic() - start:.0f} s')
    return report(gen, peer, node, failures, time.monotonic() - start, items)


def report(gen, peer, node, failures, elapsed, items):
    """Check everything the node did against the oracle; counts and failures."""
    judged = len(gen.expected)
    served = {s for s, e in gen.expected.items() if e is not None}
    status = final_status(peer, judged)
    with peer.lock:
        log = list(peer.command_log)
    stamps = [m.header.stamp.sec * NS_PER_S + m.header.stamp.nanosec for m in log]
    non_finite = sum(1 for m in log if not np.isfinite(
        np.concatenate([m.position, m.velocity, m.effort])).all())
    if non_finite:
        failures.append(f'{non_finite} command(s) with NaN or infinity')
    seen = set(stamps)
    if len(seen) != len(stamps):
        failures.append(f'{len(stamps) - len(seen)} duplicate command(s)')
    unexpected = seen - served
    if unexpected:
        kinds = sorted(unexpected)[:5]
        failures.append(f'{len(unexpected)} command(s) for sets the node must not serve, '
                        f'e.g. stamps {kinds}')
    missing = served - seen
    if missing:
        missing_good = missing & set(gen.good)
        failures.append(f'{len(missing)} served set(s) missing ({len(missing_good)} good), '
                        f'e.g. {sorted(missing)[:5]}')
    worst = 0.0
    for stamp, msg in zip(stamps, log):
        exp = gen.expected.get(stamp)
        if exp is None:
            continue
        got = np.concatenate([msg.position, msg.velocity, msg.effort])
        worst = max(worst, float(np.abs(got - exp).max()))
    if worst > 1e-9:
        failures.append(f'commands differ from the core by up to {worst:.3g} (> 1e-9)')
    counters = {}
    if status is None:
        failures.append('no watchdog status received')
    else:
        kv = harness.key_values(status)
        counters = {k: int(kv[k]) for k in ('setpoints_received', 'commands_published',
                                            'setpoints_rejected', 'setpoints_dropped')}
        counters['partial_sets'] = int(kv.get('partial_sets', -1))
        want = {'setpoints_received': judged, 'commands_published': len(log),
                'setpoints_rejected': judged - len(served)}
        for key, value in want.items():
            if counters[key] != value:
                failures.append(f'diagnostics {key} = {counters[key]}, the fuzzer counts '
                                f'{value}')
    if not node.alive():
        failures.append(f'the node died (exit {node.proc.poll()})')
    output = node.output()
    if 'Traceback' in output:
        failures.append('a traceback in the node output')
    return {'items': items, 'sets_sent': gen.sent_sets, 'judged': judged,
            'served_expected': len(served), 'good': len(gen.good),
            'rejected_expected': judged - len(served), 'commands_seen': len(log),
            'max_error': worst, 'kinds': dict(gen.kinds), 'counters': counters,
            'node_log_bytes': len(output), 'elapsed': elapsed, 'failures': failures}


def format_report(res, seed):
    """Human-readable counts of a run."""
    kinds = ', '.join(f'{k} {v}' for k, v in res['kinds'].items())
    lines = [
        f'seed {seed}: {res["items"]} fuzz items ({kinds}) + barriers in {res["elapsed"]:.1f} s',
        f'  complete sets judged {res["judged"]} (good {res["good"]}): served '
        f'{res["served_expected"]}, rejected {res["rejected_expected"]}; commands seen '
        f'{res["commands_seen"]}; max |command - core| {res["max_error"]:.3g}',
        f'  node diagnostics: {res["counters"]}',
        f'  node log {res["node_log_bytes"]} bytes',
        '  ' + ('PASS' if not res['failures'] else 'FAIL: ' + '; '.join(res['failures']))]
    return '\n'.join(lines)


def main():
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--count', type=int, default=100_000, help='fuzz items (>= 100000)')
    parser.add_argument('--seed', type=int, default=None, help='replay a seed')
    parser.add_argument('--rate', type=float, default=5000.0, help='mean items per second')
    parser.add_argument('--domain', type=int, default=31)
    parser.add_argument('--workdir', default='/tmp')
    args = parser.parse_args()
    seed = args.seed if args.seed is not None else int.from_bytes(os.urandom(4), 'little')
    print(f'fuzz seed {seed} (replay: --seed {seed})', flush=True)
    prefix = harness.install_prefix()
    ns = f'/fuzz_{os.getpid()}'
    node = start_node(prefix, args.domain, ns, args.workdir)
    peer = None
    try:
        peer = harness.Peer(args.domain, ns, depth=DEPTH)
        if not peer.wait_matched(wrench=False):
            print('node not matched:\n' + node.output())
            return 1
        res = run(args.count, seed, peer, node, rate=args.rate,
                  log=lambda s: print(s, flush=True))
    finally:
        if peer is not None:
            peer.close()
        code = node.stop()
    print(format_report(res, seed))
    print(f'  node exit {code}')
    return 0 if not res['failures'] and code == 0 else 1


if __name__ == '__main__':
    sys.exit(main())
