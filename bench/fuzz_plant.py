"""
Topic-level fuzzer of plant_node: hostile ``actuator/command`` JointStates over real DDS.

A seeded generator (``--seed`` replays a run) makes commands of every
hostile kind: NaN / inf in any field, names renamed, missing, repeated or
extra, arrays of other lengths, empty velocity / effort (zero: valid),
stamps backwards, equal or negative, jumps over ``max_gap`` (the clock
restarts), intervals over ``max_hold`` (a gap), huge finite values (the
drives saturate; the plant may diverge and is reset), and serialized
commands published as bytes, truncated or with a count, a length or bytes
corrupted (the plant reads the bytes: what rclpy refuses to deserialize is
ignored, the rest served as rclpy would read it). Good commands (the
reference example's q, qd, tau) are interleaved; each chunk ends on a good
barrier whose joint state is awaited, so every command is taken in send
order (one topic). ``PlantOracle`` runs what plant_node did before it
read the bytes itself (rclpy's ``deserialize_message``,
``msg_adapters.command_values``, ``simulation.ServoLoop`` with the node's
default parameters), since the plant's time follows the stamps.

Checked: the node is alive, every ``joint_states`` message is finite and
equals the oracle's (in order, bit for bit), and the status counts what the
oracle counts: ``commands_received``, ``commands_ignored``,
``clock_restarts``, ``gaps``, ``steps``, ``diverged``; ``commands_lost`` 0.
"""

import argparse
import collections
import math
import os
from pathlib import Path
import sys
import time

from devkit import harness
import msg_adapters as adapt
import numpy as np
from upspru_dynamics import PlatformState, RobotModel
from upspru_dynamics.core.simulation import Plant, PlantDiverged, ServoDrives, ServoLoop  # noqa
from upspru_dynamics.core.trajectory import reference_example
from upspru_dynamics.core.units import NS_PER_S, S_PER_NS
from upspru_dynamics.logic.plant_node_parameters import DEFAULTS

REPO = Path(__file__).resolve().parents[1]

DEPTH = 1000
STATUS = 'plant_node: plant'
NAMES = tuple(DEFAULTS['joint_names'])
KINDS = {'good': 40, 'value': 12, 'names': 8, 'lengths': 8, 'empty': 5, 'backwards': 7,
         'equal': 3, 'negative': 2, 'jump': 3, 'hold': 5, 'huge': 7, 'bytes': 6}
HOSTILE = (math.nan, -math.nan, math.inf, -math.inf)
KEYS = ('commands_received', 'commands_ignored', 'clock_restarts', 'gaps', 'steps', 'diverged')


class PlantOracle:
    """What plant_node (default parameters) does with each command, as ``_on_command``."""

    def __init__(self):
        model = RobotModel.default()
        z, *quat = DEFAULTS['initial_pose']
        self.initial = PlatformState(position=(0.0, 0.0, z), orientation=quat)
        self.loop = ServoLoop(Plant(model, self.initial),
                              ServoDrives(model.transmission, DEFAULTS['drive.kp'],
                                          DEFAULTS['drive.kd'], DEFAULTS['drive.torque_limit']))
        self.loop.max_gap = DEFAULTS['max_gap']
        self.loop.max_hold = DEFAULTS['max_hold']
        self.origin = None
        self.received = self.ignored = self.diverged = 0

    def command_bytes(self, data):
        """Return (q, qd, tau) for a serialized command, or None; its JointState or None."""
        from rclpy.serialization import deserialize_message
        from sensor_msgs.msg import JointState
        data += bytes(-len(data) % 4)           # DDS delivers the payload padded to 4
        msg = None
        if data[:2] == b'\x00\x01':            # the plant reads CDR_LE only
            try:
                msg = deserialize_message(data, JointState)
            except Exception:                   # rclpy raises RMWError
                msg = None
        if msg is None:
            self.received += 1
            self.ignored += 1
            return None, None
        return self.command(msg), msg

    def command(self, msg):
        """Return (q, qd, tau) of the joint state the node publishes for ``msg``, or None."""
        self.received += 1
        try:
            cmd = adapt.command_values(msg, NAMES)
        except ValueError:
            self.ignored += 1
            return None
        stamp, q_cmd, qd_cmd, effort = cmd.stamp_ns, cmd.q, cmd.qd, cmd.effort
        if self.origin is None:
            self.origin = stamp
        t = (stamp - self.origin) * S_PER_NS
        loop = self.loop
        if loop.check(t, q_cmd, qd_cmd, effort) is not None:
            self.ignored += 1
            return None
        if not DEFAULTS['use_feedforward']:
            effort = [0.0] * 4
        try:
            q, qd, tau = loop.command(t, q_cmd, qd_cmd, effort)
        except PlantDiverged:
            self.diverged += 1
            loop.restart(self.initial)
            return None
        return np.concatenate([np.asarray(q, float), np.asarray(qd, float),
                               np.asarray(tau, float)])

    def counters(self):
        """Return the status counters the node must show."""
        loop = self.loop
        return {'commands_received': self.received, 'commands_ignored': self.ignored,
                'clock_restarts': loop.restarts, 'gaps': loop.gaps, 'steps': loop.steps,
                'diverged': self.diverged}


class PlantGenerator:
    """Seeded hostile commands; ``expected`` the oracle's outputs [(stamp, (12,))] in order."""

    def __init__(self, seed):
        from sensor_msgs.msg import JointState
        self.JointState = JointState
        self.rng = np.random.default_rng(seed)
        model = RobotModel.default()
        t, states = reference_example().sample(400)
        sol = model.solve_batch(states, parts=False)
        self.rows = np.hstack([sol.q, sol.qd, sol.tau])
        self.oracle = PlantOracle()
        self.stamp = 1_000 * NS_PER_S
        self.expected = []
        self.kinds = collections.Counter()
        self._k = 0

    def _msg(self, stamp, names, q, qd, effort):
        msg = self.JointState()
        msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(int(stamp), NS_PER_S)
        msg.name = list(names)
        msg.position, msg.velocity, msg.effort = ([float(v) for v in a] for a in (q, qd, effort))
        return msg

    def _judge(self, msg):
        out = self.oracle.command(msg)
        if out is not None:
            self.expected.append((adapt.stamp_ns(msg.header.stamp), out))
        return msg, out

    def good(self):
        """Make a good command 1 ms after the last."""
        self.stamp += NS_PER_S // 1000
        row = self.rows[self._k % len(self.rows)]
        self._k += 1
        return self._judge(self._msg(self.stamp, NAMES, row[:4], row[4:8], row[8:]))

    def item(self):
        """Make one command of a random kind; (msg, expected output or None)."""
        rng = self.rng
        names = list(KINDS)
        weights = np.array([KINDS[k] for k in names], dtype=float)
        kind = names[int(rng.choice(len(names), p=weights / weights.sum()))]
        self.kinds[kind] += 1
        row = self.rows[self._k % len(self.rows)].copy()
        self._k += 1
        step = NS_PER_S // 1000
        stamp = self.stamp + step
        arrays = [list(row[:4]), list(row[4:8]), list(row[8:])]
        names = list(NAMES)
        if kind == 'value':
            arrays[int(rng.integers(3))][int(rng.integers(4))] = \
                HOSTILE[int(rng.integers(len(HOSTILE)))]
        elif kind == 'names':
            how = int(rng.integers(4))
            if how == 0:
                names[int(rng.integers(4))] = 'wrong'
            elif how == 1:
                k = int(rng.integers(4))
                names[k] = names[(k + 1) % 4]
            elif how == 2:
                names.append('extra')
                arrays = [a + [0.0] for a in arrays]
            else:
                names = names[:3]
                arrays = [a[:3] for a in arrays]
        elif kind == 'lengths':
            k = int(rng.integers(3))
            arrays[k] = arrays[k][:int(rng.integers(1, 4))] if k == 0 or rng.random() < 0.5 \
                else arrays[k] + [0.0]
        elif kind == 'empty':
            arrays[1 + int(rng.integers(2))] = []
        elif kind == 'backwards':
            stamp = self.stamp - int(rng.integers(1, 50 * step))
        elif kind == 'equal':
            stamp = self.stamp
        elif kind == 'negative':
            stamp = -int(rng.integers(1, 10)) * NS_PER_S
        elif kind == 'jump':
            stamp = self.stamp + int(rng.uniform(0.6, 5.0) * NS_PER_S)
        elif kind == 'hold':
            stamp = self.stamp + int(rng.uniform(2.0, 100.0) * 1e6)
        elif kind == 'huge':
            arrays[int(rng.integers(3))][int(rng.integers(4))] = float(
                rng.choice((-1.0, 1.0)) * 10.0 ** rng.uniform(1.0, 308.0))
        elif kind == 'bytes':
            return self._bytes(stamp, names, arrays)
        msg, out = self._judge(self._msg(stamp, names, *arrays))
        if out is not None:                      # taken: the plant's time is its stamp
            self.stamp = max(self.stamp, stamp)
        return msg, out

    def _bytes(self, stamp, names, arrays):
        """Make a serialized command, corrupted (not its stamp); (bytes, expected or None)."""
        from rclpy.serialization import serialize_message
        rng = self.rng
        data = bytearray(serialize_message(self._msg(stamp, names, *arrays)))
        how = int(rng.integers(5))
        if how == 0:                             # truncated anywhere but to nothing: an
            del data[int(rng.integers(1, len(data))):]  # empty payload stalls the DDS stream
        elif how == 1:                           # a count or length: small, or huge
            at = 4 * int(rng.integers(3, len(data) // 4))
            value = int(rng.integers(0, 12)) if rng.random() < 0.7 else int(
                rng.integers(2 ** 16, 2 ** 32))
            data[at:at + 4] = value.to_bytes(4, 'little')
        elif how == 2:                           # random bytes after the stamp changed
            for at in rng.integers(12, len(data), size=int(rng.integers(1, 4))):
                data[at] = int(rng.integers(256))
        elif how == 3:                           # another encapsulation
            data[:2] = bytes([int(rng.integers(2)), int(rng.choice([0, 2, 3, 7, 9, 11]))])
        else:                                    # intact, bytes after the message
            data += bytes(rng.integers(256, size=int(rng.integers(1, 9)), dtype=np.uint8))
        data = bytes(data)
        out, msg = self.oracle.command_bytes(data)
        if out is not None:
            stamp = adapt.stamp_ns(msg.header.stamp)
            self.expected.append((stamp, out))
            self.stamp = max(self.stamp, stamp)
        return data, out


class CommandPeer:
    """A test Peer recording joint_states, with a publisher of actuator/command."""

    def __init__(self, domain, namespace):
        from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
        from sensor_msgs.msg import JointState
        self.peer = harness.Peer(domain, namespace, command_topic='joint_states', depth=DEPTH)
        qos = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=DEPTH,
                         reliability=ReliabilityPolicy.RELIABLE)
        self.pub = self.peer.node.create_publisher(JointState, 'actuator/command', qos)

    def wait_matched(self, timeout=15.0):
        """Wait until the plant and this peer match both ways (and a plant status came)."""
        return harness.wait_for(
            lambda: self.pub.get_subscription_count() > 0
            and self.peer.command_sub.get_publisher_count() > 0
            and harness.plant_sees_peer(self.peer.statuses, harness.PLANT_WIRING[:2]), timeout)

    def close(self):
        """Close the peer."""
        self.peer.close()


def start_plant(prefix, domain, namespace):
    """Start plant_node (default parameters, a status at 20 Hz)."""
    return harness.NodeProcess([harness.executable(prefix, 'plant_node'), '--ros-args',
                                '-r', f'__ns:={namespace}', '-p', 'diagnostics_rate:=20.0'],
                               env=harness.ros_env(domain, prefix))


def _counts(status):
    kv = harness.key_values(status)
    return {k: int(kv.get(k, -1)) for k in KEYS}, kv


def run(count, seed, cpeer, node, log=None):
    """Send ``count`` hostile commands in chunks ending on awaited barriers; the report."""
    gen = PlantGenerator(seed)
    peer = cpeer.peer
    failures = []
    rng = np.random.default_rng(seed + 1)
    items = 0
    start = time.monotonic()
    first, _ = gen.good()
    for _ in range(4):                             # the same again if lost at discovery
        cpeer.pub.publish(first)
        if peer.wait_command(adapt.stamp_ns(first.header.stamp), 3.0) is not None:
            break
    else:
        failures.append('the first command was not answered')
    while items < count and not failures:
        size = min(int(rng.integers(5, 40)), count - items)
        chunk = [gen.item() for _ in range(size)]
        barrier = gen.good()
        chunk.append(barrier)
        for msg, _ in chunk:
            cpeer.pub.publish(msg)
        items += size
        stamp = adapt.stamp_ns(barrier[0].header.stamp)
        if barrier[1] is not None:
            ok = peer.wait_command(stamp, 10.0) is not None
        else:
            received = gen.oracle.received
            ok = peer.wait_status(lambda s: s.name == STATUS and _counts(s)[0][
                'commands_received'] >= received, timeout=10.0) is not None
        if not ok:
            failures.append(f'barrier {stamp} not answered within 10 s '
                            f'(node alive: {node.alive()})')
        if log is not None and items % 2000 < size:
            log(f'  {items} commands, {len(peer.command_log)} joint states')
    want = gen.oracle.counters()
    status = peer.wait_status(lambda s: s.name == STATUS and _counts(s)[0][
        'commands_received'] >= want['commands_received'], timeout=10.0,
        start=0)
    later = peer.wait_status(lambda s: s.name == STATUS, start=peer.status_mark(), timeout=1.0)
    status = later or status
    counters = {}
    if status is None:
        failures.append('no plant status')
    else:
        counters, kv = _counts(status)
        for key, value in want.items():
            if counters[key] != value:
                failures.append(f'status {key} = {counters[key]}, the oracle counts {value}')
        if kv.get('commands_lost') != '0':
            failures.append(f"commands_lost = {kv.get('commands_lost')}")
    with peer.lock:
        got = list(peer.command_log)
    vectors = [np.concatenate([m.position, m.velocity, m.effort]).astype(float) for m in got]
    non_finite = sum(1 for v in vectors if not np.isfinite(v).all())
    if non_finite:
        failures.append(f'{non_finite} joint state(s) not finite')
    stamps = [adapt.stamp_ns(m.header.stamp) for m in got]
    if stamps != [s for s, _ in gen.expected]:
        failures.append(f'{len(got)} joint states, the oracle expects {len(gen.expected)} '
                        '(or not in its order)')
    worst, differ = 0.0, 0
    for v, (_, e) in zip(vectors, gen.expected):
        if v.shape != e.shape or v.view(np.uint64).tolist() != e.view(np.uint64).tolist():
            differ += 1
            if v.shape == e.shape:
                worst = max(worst, float(np.abs(v - e).max()))
    if differ:
        failures.append(f'{differ} joint state(s) differ from the oracle (bit for bit), by up '
                        f'to {worst:.3g}')
    if not node.alive():
        failures.append(f'plant_node died (exit {node.proc.poll()})')
    if 'Traceback' in node.output():
        failures.append('a traceback in the plant output')
    return {'items': items, 'kinds': dict(gen.kinds), 'expected_states': len(gen.expected),
            'joint_states_seen': len(got), 'oracle': want, 'counters': counters,
            'max_error': worst, 'elapsed': time.monotonic() - start, 'failures': failures}


def format_report(res, seed):
    """Human-readable counts of a run."""
    kinds = ', '.join(f'{k} {v}' for k, v in res['kinds'].items())
    return '\n'.join([
        f'plant fuzz seed {seed}: {res["items"]} commands ({kinds}) + barriers in '
        f'{res["elapsed"]:.1f} s',
        f'  joint states expected {res["expected_states"]}, seen {res["joint_states_seen"]}; '
        f'max |state - oracle| {res["max_error"]:.3g}',
        f'  oracle {res["oracle"]}',
        f'  node   {res["counters"]}',
        '  ' + ('PASS' if not res['failures'] else 'FAIL: ' + '; '.join(res['failures']))])


def main():
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--count', type=int, default=20_000)
    parser.add_argument('--seed', type=int, default=None)
    parser.add_argument('--domain', default='bench_fuzz_plant')
    args = parser.parse_args()
    seed = args.seed if args.seed is not None else int.from_bytes(os.urandom(4), 'little')
    print(f'plant fuzz seed {seed} (replay: --seed {seed})', flush=True)
    prefix = harness.install_prefix()
    ns = f'/fuzz_plant_{os.getpid()}'
    node = start_plant(prefix, args.domain, ns)
    res, code = harness.run_matched(
        node, lambda: CommandPeer(args.domain, ns),
        lambda cpeer: run(args.count, seed, cpeer, node, log=lambda s: print(s, flush=True)))
    if res is None:
        print('plant not matched:\n' + node.output())
        return 1
    print(format_report(res, seed))
    print(f'  node exit {code}')
    return 0 if not res['failures'] and code == 0 else 1


if __name__ == '__main__':
    sys.exit(main())
