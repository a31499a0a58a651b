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

Three parts: ``fuzz_generator`` (the seeded items and held-input updates),
``fuzz_oracle`` (what the node must do: it judges with the node's own
``serving.Server`` and ``LatestSync``, so the fuzzer models only the
transport, the synchronisation and the held inputs) and this runner (sends,
waits on barriers and probes, checks). The oracle judges every complete
set as the node must, in send order: sets with strictly increasing stamps
complete in send order whatever the interleaving of the three topics, so
the outcome is deterministic, as long as the sync keeps every set until it
completes. It keeps at most 32 partial sets, none more than
max_setpoint_age (100 ms of stamps) behind the newest, and the node takes
one message per topic a round from what DDS has delivered: a topic whose
delivery lags (a busy machine) lets the others run ahead, and a longer
burst then loses complete sets to the bound (they are counted as dropped,
not lost). So a chunk, sent back to back and ended by a barrier the node
must serve before the next is sent, holds at most ``MAX_CHUNK`` items
(31 sets, 33 ms of stamps), and within it no topic runs more than
``SKEW_LIMIT`` messages ahead by what is sent: the verdict does not depend
on the machine's speed.
Checked after a run: no NaN or infinity on ``actuator/command``; no
command for a rejected or never-complete set; every set the oracle
serves (every good one among them) is served as often as the oracle
serves it (once; in ``latest`` a resent pose is judged
again), in the oracle's order, and matches the core to 1e-9; the node is
alive; the watchdog's counters equal the fuzzer's: ``setpoints_received``
= sets judged, ``commands_published`` = commands seen,
``setpoints_rejected`` = the rest (``latest``: nothing dropped, no partial
sets).

Integration inputs (``fuzz_integration``, all modes): between chunks,
now and then, joint states (good, and hostile: names missing or repeated,
lengths that differ, NaN / inf, unreachable lengths; the node must stay
alive, publish only finite ``platform/pose`` / ``platform/twist``, and
count each in ``joint_states_received``) and whole trajectories on
``trajectory/platform`` while the node is idle (judged by the oracle with
``trajectory_judge`` and the held wrench; the node's counters must agree,
and a converted one's ``trajectory/actuators`` match the core to 1e-9;
one the oracle rejects publishes nothing); and, instead of a set chunk,
a chunk of ``setpoint/point`` messages (good and hostile: values, frames,
counts of points and lists, times before 0, truncated bytes), one topic,
so judged in send order like sets, ending on a good point barrier.

Modes. The default (``make fuzz``) is ``sync_policy: exact`` with no
wrench. ``--wrench`` adds updates of the held external wrench
(``setpoint/wrench``, at the platform COM) between chunks: good ones, zero,
NaN / inf / 1e308 / denormals in any component, huge finite ones (beyond
``effort_limit`` or the core's 1e6 bound), wrong frames, and bursts of
poisoned wrenches ending in a good one (only the latest holds). The oracle
models the node: a wrench's six values enter the state as it arrives and
stay until the next one; its frame is checked with every later setpoint,
after the pose, twist and accel frames (wrong: rejected, no latch); a
non-finite component rejects the setpoint at screening; finite ones are
solved with (beyond the core's bound: rejected with the pose's singularity
measures, which may latch; a torque above the limit: ERROR), and served
torques include them. Wrench messages carry no stamp semantics.

``--sync-policy latest`` starts the node with ``sync_policy: latest``; the
items then are poses only (every one judged: duplicates, reordered and
zero stamps too, and ``age_edge``, a pose exactly ``max_setpoint_age``
-1 / 0 / +1 ns after a held twist or accel stamp). As in the node, each
pose is computed with the twist and the accel received last; one not
received yet, or whose stamp is more than ``max_setpoint_age`` behind the
pose's, counts as zero (a WARN; its frame is then not checked); ages are
integer ns, so one from the future counts. Twist and accel change only by
updates between chunks (fresh, stale, future, zero and near-the-limit
stamps, NaN / inf, x/y offsets, huge rates, wrong frames); no partial
sets. ``--wrench`` combines with it.

Determinism of updates. Messages on different topics are not ordered over
DDS (the node's loop takes a pose before a twist that came first), so an
update of a held input is sent only when the node is idle (the previous
barrier judged), followed by a probe: a good set the oracle judges under
every candidate (the old value, each message sent, the new value), chosen
so that the new value's outcome (served with its numbers, or rejected) is
told apart from every other one's, and nothing else is sent until the
node's verdict is known (its command, or a status whose
``setpoints_received`` counts the probe; ``commands_published`` then tells
served from rejected). A verdict matching the new value proves it in force
(taken before the probe was judged, nothing else in flight); one matching
an older candidate (``late``: the update not taken yet) commits that
branch and probes again. An update no probe tells apart (e.g. bad after
bad) is redrawn, so at most one held input is bad at a time. Within a
chunk held messages are only resent unchanged (``wrench_repeat``,
``motion_repeat``), which the node may take at any point without changing
an outcome. A barrier the oracle rejects (a bad held input) is awaited by
its count instead of a command; a run ends on a served barrier (held
inputs restored first), so every command is in the log. Probes are judged
sets like any other (counted, checked).

Discovery: a message sent before the node's side has matched the peer can
be lost, so the first barrier (the same messages) is resent if it is not
served within 3 s, and an update is resent unchanged after 10 late probes.
The node runs with ``qos.depth`` 1000 (and the fuzzer's topics too) so that
bursts are queued rather than overwritten; a message the transport still
loses is a failure named as such: the node reports it (``messages_lost``,
from publication sequence gaps), so a loss is told from a wrong answer.
"""

import argparse
import collections
import os
from pathlib import Path
import sys
import time

import numpy as np

from bench.fuzz_generator import Generator, good_rows  # noqa: F401, I100 (good_rows: tests)
from bench.fuzz_integration import (Integration, JOINTS_P, POINT_P,
                                    TRAJECTORY, TRAJECTORY_P)
from bench.fuzz_oracle import (command_vector, NS_PER_S, Oracle, TOLERANCE,  # noqa: F401
                               TOPIC_NAMES)
from devkit import harness
from devkit import integration_topics
from upspru_dynamics.core.state import Column

REPO = Path(__file__).resolve().parents[1]

DOMAIN = 'bench_fuzz_node'
DEPTH = 1000
#: Probes sent for one update before giving up; late probes before it is resent.
PROBE_LIMIT = 50
RESEND_AFTER = 10
#: Most items in a chunk (+ its barrier): within the sync's 32 partial sets.
MAX_CHUNK = 31
#: The first barrier: attempts (the same messages) and seconds to wait for each.
FIRST_ATTEMPTS, FIRST_WAIT = 4, 3.0


def start_node(prefix, domain, namespace, workdir, extra=None, sync_policy='exact'):
    """Start dynamics_node as ``ros2 run`` would, queues deep enough for the bursts."""
    tag = namespace.strip('/').replace('/', '_')
    params = Path(workdir) / f'fuzz_params_{os.getpid()}_{tag}.yaml'
    text = (f'/**:\n  ros__parameters:\n    qos:\n      depth: {DEPTH}\n'
            '    measured_state:\n      max_rate: 0.0\n')       # every joint state taken
    if sync_policy != 'exact':
        text += f'    sync_policy: {sync_policy}\n'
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


def publish(peer, pairs):
    """Publish ``(topic, msg)`` pairs in order."""
    pubs = peer.pubs
    for topic, msg in pairs:
        pubs[topic].publish(msg)


def received_at_least(count):
    """Predicate: a status whose setpoints_received is at least ``count``."""
    return lambda s: int(harness.key_values(s).get('setpoints_received', '0')) >= count


def await_judged(gen, peer, mark, timeout=10.0):
    """
    Wait until the node has judged the last set sent (a barrier); True if it did.

    Served: its command. Rejected (a bad held input): a status counting it.
    """
    stamp, outcome = gen.judged[-1]
    if outcome is not None:
        return peer.wait_command(stamp, timeout) is not None
    return peer.wait_status(received_at_least(len(gen.judged)), timeout,
                            start=mark) is not None


def observe(peer, stamp, counts, mark, timeout=10.0):
    """
    Wait for the node's verdict on a probe at ``stamp``: its (12,) command, None or a string.

    None: rejected; a string: what went wrong.

    ``counts``: the oracle's (received, published, rejected) before the probe.
    Nothing else is in flight, so a status that counts the probe says
    whether it was served (then its command follows) or rejected.
    """
    received, published, rejected = counts
    end = time.monotonic() + timeout
    index = mark
    served = False
    with peer.lock:
        while True:
            msg = peer.commands.get(stamp)
            if msg is not None:
                return command_vector(msg)
            while not served and index < len(peer.statuses):
                kv = harness.key_values(peer.statuses[index])
                index += 1
                got = int(kv.get('setpoints_received', '0'))
                if got < received + 1:
                    continue
                now = (got, int(kv['commands_published']), int(kv['setpoints_rejected']))
                if now == (received + 1, published, rejected + 1):
                    return None
                if now != (received + 1, published + 1, rejected):
                    return (f'node counters (received, published, rejected) {now}, the '
                            f'oracle expects {(received + 1, published, rejected + 1)} or '
                            f'{(received + 1, published + 1, rejected)}')
                served = True                        # counted as served: wait for it
            left = end - time.monotonic()
            if left <= 0:
                return f'no verdict within {timeout:g} s (served: {served})'
            peer.lock.wait(left)


def transition(gen, peer, label, msgs, plan, failures):
    """Send an update of a held input, then probe until the node is known to use it."""
    gen.updates[label] += 1
    publish(peer, [(plan.topic, msg) for msg in msgs])
    for attempt in range(PROBE_LIMIT):
        if attempt and attempt % RESEND_AFTER == 0:   # lost (a reader not matched yet)?
            publish(peer, [(plan.topic, msgs[-1])])     # the same again: nothing new
        wd = gen.oracle.watchdog
        counts = (wd.setpoints_received, wd.commands_published, wd.setpoints_rejected)
        mark = peer.status_mark()
        publish(peer, plan.msgs)
        verdict = observe(peer, plan.stamp, counts, mark)
        if isinstance(verdict, str):
            failures.append(f'probe {plan.stamp} after {label}: {verdict}')
            return
        plan = gen.settle(plan, verdict)
        if plan is None:
            return
        if isinstance(plan, str):
            failures.append(plan)
            return
    failures.append(f'{label}: not in force after {PROBE_LIMIT} probes')


def finalize(gen, peer, failures):
    """End on a served barrier (held inputs restored if need be): every command is logged."""
    for _ in range(3):
        if failures or gen.judged[-1][1] is not None:
            return
        for topic in gen.held_topics():
            update = gen.update(topic, restore=True)
            if update is not None:
                transition(gen, peer, *update, failures)
        mark = peer.status_mark()
        barrier = gen.barrier()
        publish(peer, barrier[1])
        if not await_judged(gen, peer, mark):
            failures.append(f'final barrier setpoint {barrier[2]} not judged within 10 s')
        gen.barrier_stamp = barrier[2]
    if not failures and gen.judged[-1][1] is None:
        time.sleep(1.0)                              # could not restore: let commands land


def attach_integration(peer):
    """
    Add the integration topics to ``peer`` (once): pubs POINT, TRAJECTORY, JOINTS, recorders.

    Returns the ``integration_topics.Integration``, or None if it does not match the node.
    """
    ext = getattr(peer, 'fuzz_integration', None)
    if ext is None:
        ext = integration_topics.Integration(peer, depth=DEPTH)
        peer.fuzz_integration = ext
        peer.pubs = list(peer.pubs[:4]) + [ext.point_pub, ext.trajectory_pub, ext.joint_pub]
    return ext if ext.matched() else None


def trajectory_problem(msg, expected):
    """Say how a trajectory/actuators message differs from the oracle's; None if it does not."""
    stamp, q, qd, qdd, effort, tfs = expected
    if (msg.header.stamp.sec, msg.header.stamp.nanosec) != tuple(stamp):
        return f'stamp {msg.header.stamp} is not {stamp}'
    if len(msg.points) != len(q):
        return f'{len(msg.points)} points, the oracle converts {len(q)}'
    got = np.array([list(p.positions) + list(p.velocities) + list(p.accelerations)
                    + list(p.effort) for p in msg.points], dtype=float)
    if got.shape != (len(q), 16) or not np.isfinite(got).all():
        return f'points of shape {got.shape}, finite: {bool(np.isfinite(got).all())}'
    error = float(np.abs(got - np.hstack([q, qd, qdd, effort])).max())
    if error > TOLERANCE:
        return f'points differ from the core by up to {error:.3g}'
    times = [[p.time_from_start.sec, p.time_from_start.nanosec] for p in msg.points]
    if times != np.asarray(tfs).tolist():
        return 'time_from_start not copied'
    return None


def send_trajectory(gen, integ, peer, ext, failures):
    """Send one trajectory while the node is idle; check its answer (whole, or nothing)."""
    kind, raw, expected = integ.trajectory()
    wd = gen.oracle.watchdog
    want = (wd.trajectories_converted, wd.trajectories_rejected)
    mark, out_mark = peer.status_mark(), ext.count('trajectory')

    def counted(status):
        kv = harness.key_values(status)
        return (int(kv.get('trajectories_converted', 0))
                + int(kv.get('trajectories_rejected', 0))) >= sum(want)

    peer.pubs[TRAJECTORY].publish(raw)
    status = peer.wait_status(counted, timeout=10.0, start=mark)
    if status is None:
        failures.append(f'trajectory ({kind}) not judged within 10 s')
        return
    kv = harness.key_values(status)
    got = (int(kv['trajectories_converted']), int(kv['trajectories_rejected']))
    if got != want:
        failures.append(f'trajectory ({kind}): node (converted, rejected) {got}, the oracle '
                        f'{want}')
        return
    if expected is not None:
        out = ext.wait('trajectory', out_mark, timeout=10.0)
        problem = 'not published' if out is None else trajectory_problem(out[0], expected)
        if problem is not None:
            failures.append(f'trajectory ({kind}) converted: trajectory/actuators {problem}')


def run(count, seed, peer, node, rate=5000.0, burst=(24, MAX_CHUNK + 1), log=None, wrench=False,
        sync_policy='exact', integration=True):
    """
    Send ``count`` complete-or-not items through ``peer``; return the report dict.

    Items go in chunks published back to back (bursts of ``burst`` items now
    and then), paced to ``rate`` items/s on average; each chunk ends with a
    good barrier set whose command (or, rejected, whose count) is awaited.
    ``wrench``: update the held wrench between chunks; ``sync_policy`` is
    the node's (``latest``: poses only, twist and accel updated between chunks).
    ``integration``: point chunks, trajectories and joint states too (fuzz_integration).
    """
    rng = np.random.default_rng(seed + 1)
    gen = Generator(seed, Oracle(latest=sync_policy == 'latest'), good_rows(), wrench=wrench)
    failures = []
    integ = ext = None
    if integration:
        ext = attach_integration(peer)
        if ext is None:
            failures.append('the integration topics did not match the node')
            return report(gen, peer, node, failures, 0.0, 0)
        integ = Integration(gen, seed)
    items = 0
    start = time.monotonic()
    next_report = start + 5.0
    gen.barrier_stamp = None
    first = gen.barrier()
    for _ in range(FIRST_ATTEMPTS):     # the same messages again if lost at discovery
        publish(peer, first[1])
        if peer.wait_command(first[2], FIRST_WAIT) is not None:
            break
    else:
        failures.append(f'the first good setpoint {first[2]} was not served')
        return report(gen, peer, node, failures, time.monotonic() - start, items)
    gen.barrier_stamp = first[2]
    while items < count and not failures:
        size = int(rng.integers(*burst)) if rng.random() < 0.1 else int(rng.integers(5, 24))
        size = min(size, count - items)
        for topic in gen.due_updates():              # the node is idle: the barrier is in
            update = gen.update(topic)
            if update is not None:
                transition(gen, peer, *update, failures)
        if failures:
            break
        points = False
        if integ is not None:
            if integ.rng.random() < JOINTS_P:          # no outcome depends on them
                publish(peer, integ.joint_states())
            if integ.rng.random() < TRAJECTORY_P:      # idle: the held inputs are known
                send_trajectory(gen, integ, peer, ext, failures)
                if failures:
                    break
            points = integ.rng.random() < POINT_P
        gen.new_chunk()
        if points:                                     # one topic: taken in send order
            chunk = [integ.point_item() for _ in range(size)]
            chunk.append(integ.point_barrier())
        else:
            chunk = [gen.item() for _ in range(size)]
            chunk.append(gen.barrier())
        t0 = time.monotonic()
        mark = peer.status_mark()
        for _, msgs, _ in chunk:
            publish(peer, msgs)
        items += size
        barrier = chunk[-1][2]
        if not await_judged(gen, peer, mark):
            failures.append(f'barrier setpoint {barrier} not judged within 10 s '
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
    finalize(gen, peer, failures)
    if integ is not None:                            # joint states still on the way?
        peer.wait_status(lambda s: int(harness.key_values(s).get('joint_states_received', 0))
                         >= integ.joint_states_sent, timeout=10.0)
    return report(gen, peer, node, failures, time.monotonic() - start, items, integ)


def check_integration(integ, ext, counters, failures):
    """Check the integration outputs: trajectories whole or not, finite measured poses."""
    converted = sum(1 for _, e in integ.trajectories if e is not None)
    outputs = ext.count('trajectory')
    with ext.lock:
        poses = list(ext.received['pose'])
        twists = list(ext.received['twist'])
    bad = 0
    for msg in poses:
        p, o = msg.pose.position, msg.pose.orientation
        if not (np.isfinite([p.x, p.y, p.z, o.x, o.y, o.z, o.w]).all()
                and msg.header.frame_id == 'base'):
            bad += 1
    for msg in twists:
        v, w = msg.twist.linear, msg.twist.angular
        bad += not np.isfinite([v.x, v.y, v.z, w.x, w.y, w.z]).all()
    matched = 0
    for msg in poses:
        row = integ.good_joint_states.get(msg.header.stamp.sec * NS_PER_S
                                          + msg.header.stamp.nanosec)
        if row is not None and abs(msg.pose.position.z - row[Column.Z]) <= 1e-6:
            matched += 1
    info = {'trajectories': len(integ.trajectories), 'trajectories_converted': converted,
            'trajectory_outputs': outputs, 'joint_states_sent': integ.joint_states_sent,
            'platform_poses': len(poses), 'platform_twists': len(twists),
            'good_joint_states': len(integ.good_joint_states), 'good_poses_matched': matched}
    if outputs != converted:
        failures.append(f'{outputs} trajectory/actuators message(s) for {converted} '
                        'trajectories the oracle converts')
    if bad:
        failures.append(f'{bad} platform/pose or platform/twist message(s) not finite '
                        '(or not in base)')
    if counters:
        for key, want in (('trajectories_converted', converted),
                          ('trajectories_rejected', len(integ.trajectories) - converted),
                          ('joint_states_received', integ.joint_states_sent)):
            if counters.get(key) != want:
                failures.append(f'diagnostics {key} = {counters.get(key)}, the fuzzer '
                                f'counts {want}')
    if len(poses) > integ.joint_states_sent:
        failures.append(f'{len(poses)} platform/pose for {integ.joint_states_sent} joint states')
    return info


def report(gen, peer, node, failures, elapsed, items, integ=None):
    """Check everything the node did against the oracle; counts and failures."""
    judged = len(gen.judged)
    expected = [(s, e) for s, e in gen.judged if e is not None]
    served = len(expected)
    status = final_status(peer, judged)
    with peer.lock:
        log = list(peer.command_log)
    stamps = [m.header.stamp.sec * NS_PER_S + m.header.stamp.nanosec for m in log]
    non_finite = sum(1 for m in log if not np.isfinite(command_vector(m)).all())
    if non_finite:
        failures.append(f'{non_finite} command(s) with NaN or infinity')
    want, got = collections.Counter(s for s, _ in expected), collections.Counter(stamps)
    surplus = sum(got[s] - want[s] for s in got if want[s] and got[s] > want[s])
    if surplus:
        failures.append(f'{surplus} duplicate command(s)')
    unexpected = sorted(s for s in got if not want[s])
    if unexpected:
        failures.append(f'{len(unexpected)} command(s) for sets the node must not serve, '
                        f'e.g. stamps {unexpected[:5]}')
    missing = want - got
    if missing:
        missing_good = set(missing) & set(gen.good)
        failures.append(f'{sum(missing.values())} served set(s) missing '
                        f'({len(missing_good)} good), e.g. {sorted(missing)[:5]}')
    in_order = stamps == [s for s, _ in expected]
    if not (surplus or unexpected or missing or in_order):
        failures.append('commands not in the order the oracle judged the sets')
    worst = 0.0
    pairs = zip(log, (e for _, e in expected)) if in_order else (
        (m, gen.expected.get(s)) for s, m in zip(stamps, log))
    for msg, exp in pairs:
        if exp is not None:
            worst = max(worst, float(np.abs(command_vector(msg) - exp).max()))
    if worst > TOLERANCE:
        failures.append(f'commands differ from the core by up to {worst:.3g} '
                        f'(> {TOLERANCE:g})')
    counters = {}
    if status is None:
        failures.append('no watchdog status received')
    else:
        kv = harness.key_values(status)
        counters = {k: int(kv[k]) for k in ('setpoints_received', 'commands_published',
                                            'setpoints_rejected', 'setpoints_dropped')}
        counters['partial_sets'] = int(kv.get('partial_sets', -1))
        counters['setpoints_lost'] = int(kv.get('setpoints_lost', 0))
        counters['messages_lost'] = int(kv.get('messages_lost', 0))
        for key in ('trajectories_converted', 'trajectories_rejected',
                    'joint_states_received'):
            counters[key] = int(kv.get(key, -1))
        want = {'setpoints_received': judged, 'commands_published': len(log),
                'setpoints_rejected': judged - served}
        if gen.latest:                               # no synchronisation, nothing dropped
            want.update(setpoints_dropped=0, partial_sets=0)
        for key, value in want.items():
            if counters[key] != value:
                failures.append(f'diagnostics {key} = {counters[key]}, the fuzzer counts '
                                f'{value}')
        if counters['messages_lost']:             # the transport, not the node's judgement
            failures.append(f"the node reports {counters['messages_lost']} message(s) lost "
                            f"on the way ({counters['setpoints_lost']} poses): a transport "
                            'loss, not a wrong answer (deeper queues or a slower rate)')
    integration = {}
    kinds = dict(gen.kinds)
    if integ is not None:
        integration = check_integration(integ, peer.fuzz_integration, counters, failures)
        kinds.update(integ.kinds)
    if not node.alive():
        failures.append(f'the node died (exit {node.proc.poll()})')
    output = node.output()
    if 'Traceback' in output:
        failures.append('a traceback in the node output')
    return {'items': items, 'sets_sent': gen.sent_sets, 'judged': judged,
            'served_expected': served, 'good': len(gen.good),
            'rejected_expected': judged - served, 'commands_seen': len(log),
            'max_error': worst, 'kinds': kinds, 'counters': counters,
            'integration': integration,
            'sync_policy': 'latest' if gen.latest else 'exact', 'wrench': gen.wrench,
            'updates': dict(sorted(gen.updates.items())), 'probes': gen.probes,
            'late': gen.late, 'served_with_wrench': gen.served_with_wrench,
            'served_with_zeroed': gen.served_with_zeroed,
            'node_log_bytes': len(output), 'elapsed': elapsed, 'failures': failures}


def format_report(res, seed):
    """Human-readable counts of a run."""
    kinds = ', '.join(f'{k} {v}' for k, v in res['kinds'].items())
    mode = f'sync {res.get("sync_policy", "exact")}' + (', wrench' if res.get('wrench') else '')
    lines = [
        f'seed {seed} ({mode}): {res["items"]} fuzz items ({kinds}) + barriers in '
        f'{res["elapsed"]:.1f} s',
        f'  complete sets judged {res["judged"]} (good {res["good"]}): served '
        f'{res["served_expected"]}, rejected {res["rejected_expected"]}; commands seen '
        f'{res["commands_seen"]}; max |command - core| {res["max_error"]:.3g}']
    if res.get('updates'):
        updates = ', '.join(f'{k} {v}' for k, v in res['updates'].items())
        lines.append(f'  held-input updates {sum(res["updates"].values())} ({updates}); '
                     f'probes {res["probes"]} (judged before their update: {res["late"]})')
        lines.append(f'  served with a non-zero wrench {res["served_with_wrench"]}, with '
                     f'twist/accel counted as zero {res["served_with_zeroed"]}')
    if res.get('integration'):
        lines.append(f'  integration: {res["integration"]}')
    lines += [
        f'  node diagnostics: {res["counters"]}',
        f'  node log {res["node_log_bytes"]} bytes',
        '  ' + ('PASS' if not res['failures'] else 'FAIL: ' + '; '.join(res['failures']))]
    return '\n'.join(lines)


def main():
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--count', type=int, default=100_000, help='fuzz items (>= 100000)')
    parser.add_argument('--seed', type=int, default=None, help='replay a seed')
    parser.add_argument('--rate', type=float, default=5000.0, help='mean items per second')
    parser.add_argument('--domain', default=DOMAIN,
                        help='ROS_DOMAIN_ID, or a name in devkit.domains (before the offset)')
    parser.add_argument('--workdir', default='/tmp')
    parser.add_argument('--wrench', action='store_true',
                        help='update the held external wrench (good and hostile) too')
    parser.add_argument('--sync-policy', choices=('exact', 'latest'), default='exact',
                        help="the node's sync_policy (latest: poses, held twist and accel)")
    args = parser.parse_args()
    seed = args.seed if args.seed is not None else int.from_bytes(os.urandom(4), 'little')
    print(f'fuzz seed {seed} (replay: --seed {seed})', flush=True)
    prefix = harness.install_prefix()
    ns = f'/fuzz_{os.getpid()}'
    node = start_node(prefix, args.domain, ns, args.workdir, sync_policy=args.sync_policy)
    res, code = harness.run_matched(
        node, lambda: harness.Peer(args.domain, ns, depth=DEPTH),
        lambda peer: run(args.count, seed, peer, node, rate=args.rate,
                         log=lambda s: print(s, flush=True), wrench=args.wrench,
                         sync_policy=args.sync_policy),
        matched=lambda peer: peer.wait_matched(wrench=args.wrench))
    if res is None:
        print('node not matched:\n' + node.output())
        return 1
    print(format_report(res, seed))
    print(f'  node exit {code}')
    if res['failures'] and 'Traceback' in node.output():
        print('node output (from the first traceback):\n'
              + node.output()[node.output().index('Traceback'):][:4000])
    return 0 if not res['failures'] and code == 0 else 1


if __name__ == '__main__':
    sys.exit(main())
