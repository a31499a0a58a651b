"""
dynamics_node at topic level: serialized setpoints read as rclpy reads them, bit for bit.

The node takes the setpoint topics serialized and reads them with ``struct``
(``msg_adapters.cdr_setpoint``), and writes ``actuator/command`` as bytes.
Every command here is checked against an answer computed apart from that
code: rclpy's ``deserialize_message`` of the exact bytes sent, solved by the
core (``expected.solve_row``), equal with ``==`` on q, q_dot and effort;
its stamp, names and frame_id; and the command's own bytes (taken by a raw
subscription) must deserialize to the JointState the typed subscription
got. Byte-level cases (a NUL or invalid UTF-8 in a frame_id, bytes after
the payload) are published raw, built here from the CDR layout. One node
process (started as ``ros2 run`` would, default parameters), in its own domain.
"""

import contextlib
import math
import struct
import threading
import time

from devkit import expected, harness
from geometry_msgs.msg import AccelStamped, PoseStamped, TwistStamped, WrenchStamped
import numpy as np
import pytest
from rclpy.serialization import deserialize_message, serialize_message
from sensor_msgs.msg import JointState
from upspru_dynamics.core.state import Column, WIDTH
from upspru_dynamics.core.units import NS_PER_S
from upspru_dynamics.testing import reliable

DOMAIN = 'node_serialized'
NS = '/test_node_serialized'
MODEL = expected.default_model()
ROWS = expected.reference_rows()
NAMES = ['act0', 'act1', 'act2', 'act3']
TOPICS = ('pose', 'twist', 'accel', 'wrench')
TYPES = (PoseStamped, TwistStamped, AccelStamped, WrenchStamped)
PLANAR = (Column.X, Column.Y, Column.VX, Column.VY, Column.AX, Column.AY)
next_stamp = expected.stamp_counter().__next__      # increasing stamps [ns], 1 ms apart


# ------------------------------------------------------------------ bytes and rows
def values_of(msg):
    """Return the doubles of a stamped pose, twist, accel or wrench, in their CDR order."""
    if isinstance(msg, PoseStamped):
        p, o = msg.pose.position, msg.pose.orientation
        return [p.x, p.y, p.z, o.x, o.y, o.z, o.w]
    a, b = ((msg.wrench.force, msg.wrench.torque) if isinstance(msg, WrenchStamped) else
            (msg.twist.linear, msg.twist.angular) if isinstance(msg, TwistStamped) else
            (msg.accel.linear, msg.accel.angular))
    return [a.x, a.y, a.z, b.x, b.y, b.z]


def cdr(msg, frame=None, tail=b'', nul=True):
    """
    Serialize a stamped message here, from the CDR layout, with ``frame`` (bytes) as frame_id.

    XCDR1, little endian: encapsulation ``00 01 00 00``; header.stamp sec
    (int32), nanosec (uint32); frame_id as its length (uint32, the NUL ending
    it counted) and its bytes; zeros aligning the doubles to 8 (counted after
    the encapsulation); the doubles; then ``tail``. ``frame`` None: the
    message's; ``nul`` False: no NUL after it (its length counts its bytes only).
    """
    stamp = msg.header.stamp
    frame = msg.header.frame_id.encode() if frame is None else frame
    frame += b'\x00' if nul else b''
    head = struct.pack('<4siII', b'\x00\x01\x00\x00', stamp.sec, stamp.nanosec,
                       len(frame)) + frame
    head += bytes(-(len(head) - 4) % 8)
    values = values_of(msg)
    return head + struct.pack(f'<{len(values)}d', *values) + tail


def bits(values):
    """Return the bytes of doubles (to compare them bit for bit: -0.0 is not 0.0)."""
    return struct.pack(f'<{len(values)}d', *values)


def wrench_msg(force, torque, frame='base'):
    """Make a WrenchStamped [N, N m] in ``frame``."""
    msg = WrenchStamped()
    msg.header.frame_id = frame
    f, m = msg.wrench.force, msg.wrench.torque
    f.x, f.y, f.z = (float(v) for v in force)
    m.x, m.y, m.z = (float(v) for v in torque)
    return msg


def row_of(pose, twist, accel, wrench=None):
    """Return the state row (31,) of deserialized messages (no wrench: zero)."""
    row = np.zeros(WIDTH)
    row[Column.POSE] = values_of(pose)
    row[Column.TWIST] = values_of(twist)
    row[Column.ACCEL] = values_of(accel)
    if wrench is not None:
        row[Column.WRENCH] = values_of(wrench)
    return row


def sent(row):
    """Return what the setpoint messages of ``row`` carry: its first 19 columns, no jerk."""
    out = np.zeros(WIDTH)
    out[:Column.ACCEL.stop] = row[:Column.ACCEL.stop]
    return out


def bisect(ok, lo, hi):
    """Return adjacent floats (a, b) from lo towards hi with ok(a) and not ok(b)."""
    assert ok(lo) and not ok(hi), (lo, hi)
    while True:
        mid = lo + (hi - lo) / 2
        if not min(lo, hi) < mid < max(lo, hi):
            return lo, hi
        lo, hi = (mid, hi) if ok(mid) else (lo, mid)


# ------------------------------------------------------------------ the peer
class RawCommands:
    """actuator/command taken serialized (``raw=True``): stamp [ns] -> the bytes."""

    def __init__(self, node):
        self.lock = threading.Condition()
        self.data = {}
        self.unreadable = []
        self.sub = node.create_subscription(JointState, 'actuator/command', self._on_command,
                                            reliable(100), raw=True)

    def _on_command(self, data):
        try:
            stamp = deserialize_message(data, JointState).header.stamp
        except Exception as exc:            # noted, not raised: the spin thread would end
            self.unreadable.append((data, exc))
            return
        with self.lock:
            self.data[stamp.sec * NS_PER_S + stamp.nanosec] = data
            self.lock.notify_all()

    def wait(self, stamp_ns, timeout=5.0):
        """Return the bytes of the command stamped ``stamp_ns``, or None after ``timeout`` s."""
        with self.lock:
            self.lock.wait_for(lambda: stamp_ns in self.data, timeout)
            return self.data.get(stamp_ns)


@pytest.fixture(scope='module')
def peer(tmp_path_factory):
    with harness.serving(tmp_path_factory.mktemp('node_serialized'), DOMAIN, NS) as client:
        client.raw = RawCommands(client.node)
        client.wrench = None                    # what rclpy read of the last wrench sent
        client.params = harness.ParameterClient(client, NS)
        assert harness.wait_for(lambda: client.raw.sub.get_publisher_count() > 0, 10.0)
        assert client.wait_status(lambda s: int(harness.key_values(s).get(
            'actuator_command_subscribers', 0)) >= 2, timeout=10.0), client.proc.output()
        yield client


def publish(peer, topic, item):
    """Publish ``item`` (a message, or bytes: raw) on setpoint/<topic>; rclpy's reading of it."""
    k = TOPICS.index(topic)
    data = item if isinstance(item, bytes) else serialize_message(item)
    read = deserialize_message(data, TYPES[k])
    peer.pubs[k].publish(item)
    return read


def hold_wrench(peer, item, settle=0.2):
    """Publish a wrench (message or bytes) for the next sets; give the node ``settle`` s."""
    peer.wrench = publish(peer, 'wrench', item)
    time.sleep(settle)


def zero_wrench(peer):
    """Hold a zero wrench in base again."""
    hold_wrench(peer, wrench_msg((0, 0, 0), (0, 0, 0)))


def assert_same_command(data, cmd):
    """Check the serialized command ``data`` deserializes to ``cmd`` (typed), bit for bit."""
    assert data is not None, f'no serialized command for {cmd.header.stamp}'
    msg = deserialize_message(data, JointState)
    assert msg.header == cmd.header and list(msg.name) == list(cmd.name)
    for field in ('position', 'velocity', 'effort'):
        assert getattr(msg, field).tobytes() == getattr(cmd, field).tobytes(), field
    assert len(data) == len(serialize_message(cmd))


def assert_served(peer, pose, twist, accel):
    """
    Publish one set (each a message or raw bytes); check its command; return it.

    Owed: ``solve_row`` of what rclpy reads of the bytes sent (with the held
    wrench), equal on every value; the setpoint's stamp, ``joint_names``, no
    frame_id. The set must be one rclpy would take: every frame_id 'base'.
    """
    read = [publish(peer, topic, item) for topic, item in zip(TOPICS, (pose, twist, accel))]
    held = [] if peer.wrench is None else [peer.wrench]
    assert [m.header.frame_id for m in read + held] == ['base'] * len(read + held)
    stamp = read[0].header.stamp
    key = stamp.sec * NS_PER_S + stamp.nanosec
    cmd = peer.wait_command(key)
    assert cmd is not None, f'no command for {stamp}:\n{peer.explain(peer.proc)}'
    sol = expected.solve_row(MODEL, row_of(*read, peer.wrench))
    assert (cmd.header.stamp.sec, cmd.header.stamp.nanosec) == (stamp.sec, stamp.nanosec)
    assert cmd.header.frame_id == '' and list(cmd.name) == NAMES
    assert list(cmd.position) == sol.q.tolist()
    assert list(cmd.velocity) == sol.qd.tolist()
    assert list(cmd.effort) == sol.tau.tolist()
    assert_same_command(peer.raw.wait(key), cmd)
    return cmd


def assert_rejected(peer, send, reason, restore=None):
    """
    Check a bad set: ERROR whose reason holds ``reason``; no command; a good set is served.

    ``send()`` publishes it and returns its stamp [ns]; ``restore()``, if
    given, undoes what it left held before the good set.
    """
    mark = peer.status_mark()
    stamp = send()
    status = peer.wait_status(lambda s: harness.level(s) == 2, start=mark)
    assert status is not None, f'no ERROR status:\n{peer.explain(peer.proc)}'
    assert reason in status.message, status.message[:500]
    assert harness.key_values(status)['reason'] == status.message
    if restore is not None:
        restore()
    assert_served(peer, *peer.messages(ROWS[20], next_stamp()))
    assert stamp not in peer.commands and stamp not in peer.raw.data
    return status


def send_set(peer, row, replace=None):
    """Return a ``send`` of ``row`` as a typed set, ``replace`` {topic: f(msg) -> item}."""
    def send():
        stamp = next_stamp()
        msgs = peer.messages(row, stamp)
        for topic, item in zip(TOPICS, msgs):
            publish(peer, topic, (replace or {}).get(topic, lambda m: m)(item))
        return stamp
    return send


@contextlib.contextmanager
def fresh_sync(peer):
    """Let the exact sync forget the stamps it served, before and after (via sync_policy)."""
    def reset():
        peer.params.set_ok('sync_policy', 'latest')
        peer.params.set_ok('sync_policy', 'exact')

    reset()
    try:
        yield
    finally:
        reset()


# ------------------------------------------------------------------ plain sets
def test_typed_sets_are_served_as_rclpy_reads_them(peer):
    for row in ROWS[::5]:
        assert_served(peer, *peer.messages(row, next_stamp()))


def test_sets_serialized_here_read_as_rclpy_reads_them(peer):
    for row in ROWS[2::10]:
        msgs = peer.messages(row, next_stamp())
        for msg in msgs:                        # the bytes built here are the message's
            assert deserialize_message(cdr(msg), type(msg)) == msg
        assert_served(peer, *(cdr(msg) for msg in msgs))


# ------------------------------------------------------------------ frame_id
NUL_FRAMES = [b'base\x00junk', b'base\x00\xff\xfe', b'base\x00\x00\x00'] + [
    b'base\x00' + b'j' * k for k in range(8)]           # every alignment of the doubles


@pytest.mark.parametrize('frame', NUL_FRAMES, ids=repr)
def test_frame_id_ends_at_its_first_nul(peer, frame):
    """A NUL and what follows it on the wire: cut off, on each message of the set and all three."""
    for which in TOPICS[:3] + ('all',):
        msgs = list(peer.messages(ROWS[6], next_stamp()))
        for k in range(3):
            if which in ('all', TOPICS[k]):
                msgs[k] = cdr(msgs[k], frame)
        assert_served(peer, *msgs)


def test_frame_id_without_its_nul_is_read_whole(peer):
    """A length of 4 and 'base', no NUL: rclpy reads 'base'; a length of 0: ''."""
    msgs = peer.messages(ROWS[6], next_stamp())
    assert_served(peer, *(cdr(m, b'base', nul=False) for m in msgs))
    assert_rejected(peer, send_set(peer, ROWS[9], {'accel': lambda m: cdr(m, b'', nul=False)}),
                    "accel frame '' is not base_frame 'base'")


def test_a_typed_frame_id_with_a_nul_is_sent_up_to_it(peer):
    msgs = peer.messages(ROWS[7], next_stamp(), frame='base\x00junk')
    assert all(deserialize_message(serialize_message(m), type(m)).header.frame_id == 'base'
               for m in msgs)
    assert_served(peer, *msgs)


@pytest.mark.parametrize('topic', TOPICS[:3])
@pytest.mark.parametrize('frame', [b'\x00base', b'bas\x00e', b'\x00'], ids=repr)
def test_frame_id_cut_at_a_nul_before_base_is_a_wrong_frame(peer, topic, frame):
    text = frame.partition(b'\x00')[0].decode()
    assert_rejected(peer, send_set(peer, ROWS[9], {topic: lambda m: cdr(m, frame)}),
                    f"{topic} frame '{text}' is not base_frame 'base'")


BAD_UTF8 = [b'bas\xff', b'base\x80', b'base\xe2\x82', b'\xed\xa0\x80base', b'\xc0\xafbase',
            b'\xf4\x90\x80\x80', b'\xffbase\x00base']


@pytest.mark.parametrize('topic', TOPICS)
@pytest.mark.parametrize('frame', BAD_UTF8, ids=repr)
def test_invalid_utf8_frame_is_rejected_with_the_text_rclpy_reads(peer, topic, frame):
    """The reason quotes the frame as rclpy decodes it (U+FFFD for each bad sequence)."""
    k = TOPICS.index(topic)
    msg = (wrench_msg((0, 0, 0), (0, 0, 0)) if topic == 'wrench' else
           peer.messages(ROWS[9], 0)[k])
    text = deserialize_message(cdr(msg, frame), TYPES[k]).header.frame_id
    assert '\ufffd' in text
    reason = f"{topic} frame '{text}' is not base_frame 'base'"
    if topic != 'wrench':
        assert_rejected(peer, send_set(peer, ROWS[9], {topic: lambda m: cdr(m, frame)}),
                        reason)
        return

    def send():
        hold_wrench(peer, cdr(msg, frame))
        return send_set(peer, ROWS[9])()

    try:
        assert_rejected(peer, send, reason, restore=lambda: zero_wrench(peer))
    finally:
        zero_wrench(peer)


LONG = 100_000      # bytes: past 2**16, many DDS fragments


def test_very_long_frame_id_cut_at_a_nul_is_served(peer):
    frame = b'base\x00' + b'x' * LONG
    msgs = peer.messages(ROWS[11], next_stamp())
    assert_served(peer, *(cdr(m, frame) for m in msgs))
    try:
        hold_wrench(peer, cdr(wrench_msg((0.5, 0.0, -20.0), (0.0, 0.1, 0.0)), frame))
        assert_served(peer, *peer.messages(ROWS[12], next_stamp()))
    finally:
        zero_wrench(peer)


@pytest.mark.parametrize('topic', TOPICS[:3])
def test_very_long_wrong_frame_id_is_quoted_whole(peer, topic):
    text = 'f' * LONG

    def frame(msg):
        msg.header.frame_id = text
        return msg

    assert_rejected(peer, send_set(peer, ROWS[9], {topic: frame}),
                    f"{topic} frame '{text}' is not base_frame 'base'")
    raw = b'\xff' + b'g' * LONG
    assert_rejected(peer, send_set(peer, ROWS[9], {topic: lambda m: cdr(m, raw)}),
                    f"{topic} frame '\ufffd{'g' * LONG}' is not base_frame 'base'")


# ------------------------------------------------------------------ values
TINY = [5e-324, -5e-324, 2.2250738585072009e-308, -1e-310]     # denormal doubles


def test_negative_zero_and_denormals_are_taken_as_they_are(peer):
    base = sent(ROWS[13])
    cases = []
    for value in [-0.0] + TINY:
        row = base.copy()
        row[list(PLANAR)] = value                   # within position_tolerance
        cases.append(row)
        row = base.copy()
        row[[Column.QX, Column.QY]] = value
        row[Column.TWIST.start + 2:Column.ACCEL.stop] = value   # v_z .. the accel's last
        cases.append(row)
    row = base.copy()
    row[Column.TWIST.start:Column.ACCEL.stop] = TINY * 3
    cases.append(row)
    for k, row in enumerate(cases):
        msgs = peer.messages(row, next_stamp())
        for msg in msgs:                        # the signs and denormals on the wire
            again = deserialize_message(serialize_message(msg), type(msg))
            assert bits(values_of(again)) == bits(values_of(msg))
        if k % 2:
            msgs = [cdr(m) for m in msgs]
        assert_served(peer, *msgs)


def test_planar_offset_at_position_tolerance_served_one_ulp_past_rejected(peer):
    (tolerance,) = peer.params.get('position_tolerance')
    for column in PLANAR:
        for edge in (tolerance, -tolerance):
            row = sent(ROWS[8])
            row[column] = edge
            assert_served(peer, *peer.messages(row, next_stamp()))
            row[column] = np.nextafter(edge, 2 * edge)
            assert_rejected(peer, send_set(peer, row), 'off zero by more than')


def _quaternion_norm(q):
    x, y, z, w = q
    return math.sqrt(x * x + y * y + z * z + w * w)


@pytest.mark.parametrize('side', [1.0, -1.0])
def test_quaternion_norm_at_quaternion_tolerance_served_one_step_past_rejected(peer, side):
    (tolerance,) = peer.params.get('quaternion_tolerance')
    base = sent(ROWS[12])
    unit = base[Column.ORIENTATION].copy()

    def ok(scale):
        return abs(_quaternion_norm((unit * scale).tolist()) - 1.0) <= tolerance

    inside, outside = bisect(ok, 1.0, 1.0 + side * 4 * tolerance)
    row = base.copy()
    row[Column.ORIENTATION] = unit * inside
    assert_served(peer, *peer.messages(row, next_stamp()))
    row[Column.ORIENTATION] = unit * outside
    assert_rejected(peer, send_set(peer, row), 'quaternion norm')


def test_torque_at_effort_limit_served_one_ulp_past_rejected(peer):
    (limit,) = peer.params.get('effort_limit')
    base = sent(ROWS[20])

    def with_az(value):
        row = base.copy()
        row[Column.AZ] = value
        return row

    def ok(value):
        return np.abs(expected.solve_row(MODEL, with_az(value)).tau).max() <= limit

    inside, outside = bisect(ok, base[Column.AZ], 400.0)
    assert_served(peer, *peer.messages(with_az(inside), next_stamp()))
    assert_rejected(peer, send_set(peer, with_az(outside)), 'above effort_limit')


def test_joint_at_its_limit_served_one_ulp_past_rejected(peer):
    lower, upper = np.asarray(MODEL.joint_limits, dtype=float).T

    def ok(z):
        q = expected.solve_row(MODEL, expected.pose_row(z, 10.0)).q
        return bool(np.all((lower <= q) & (q <= upper)))

    inside, outside = bisect(ok, 0.577, 0.60)
    assert_served(peer, *peer.messages(expected.pose_row(inside, 10.0), next_stamp()))
    assert_rejected(peer, send_set(peer, expected.pose_row(outside, 10.0)),
                    'outside its limits')


# ------------------------------------------------------------------ the wrench
def test_wrench_acts_on_the_next_sets(peer):
    try:
        hold_wrench(peer, wrench_msg((1.0, -2.0, -30.0), (0.1, -0.0, 0.2)))
        cmd = assert_served(peer, *peer.messages(ROWS[15], next_stamp()))
        assert list(cmd.effort) != expected.solve_row(MODEL, sent(ROWS[15])).tau.tolist()
        assert_served(peer, *peer.messages(ROWS[16], next_stamp()))      # still held
        hold_wrench(peer, cdr(wrench_msg((5e-324, -0.0, -25.0), (-1e-310, 0.05, -0.0)),
                              b'base\x00junk', tail=bytes(4)))
        assert_served(peer, *peer.messages(ROWS[17], next_stamp()))
        hold_wrench(peer, serialize_message(wrench_msg((0.0, 0.5, -10.0), (0.0, 0.0, 0.1)))
                    + bytes(4))
        assert_served(peer, *peer.messages(ROWS[17], next_stamp()))
    finally:
        zero_wrench(peer)
    assert_served(peer, *peer.messages(ROWS[18], next_stamp()))


# ------------------------------------------------------------------ stamps
@pytest.mark.parametrize('raw', [False, True], ids=['typed', 'raw'])
@pytest.mark.parametrize('sec', [0, 2 ** 31 - 1])
def test_stamp_with_nanosec_999999999(peer, sec, raw):
    with fresh_sync(peer):
        msgs = peer.messages(ROWS[10], sec * NS_PER_S + 999_999_999)
        assert (msgs[0].header.stamp.sec, msgs[0].header.stamp.nanosec) == (sec, 999_999_999)
        assert_served(peer, *([cdr(m) for m in msgs] if raw else msgs))
    assert_served(peer, *peer.messages(ROWS[11], next_stamp()))


# ------------------------------------------------------------------ bytes after the payload
@pytest.mark.parametrize('tail', [bytes(4), b'\xde\xad\xbe\xef' * 3], ids=['zeros', 'junk'])
@pytest.mark.parametrize('which', TOPICS[:3] + ('all',))
def test_bytes_after_the_payload_are_ignored(peer, which, tail):
    msgs = list(peer.messages(ROWS[18], next_stamp()))
    for k in range(3):
        if which in ('all', TOPICS[k]):
            msgs[k] = serialize_message(msgs[k]) + tail
    assert_served(peer, *msgs)


# ------------------------------------------------------------------ the command's bytes
def test_every_command_bytes_deserialize_to_the_typed_command(peer):
    assert_served(peer, *peer.messages(ROWS[19], next_stamp()))
    assert not peer.raw.unreadable and peer.commands
    for stamp, cmd in list(peer.commands.items()):
        assert_same_command(peer.raw.wait(stamp), cmd)
    assert set(peer.raw.data) == set(peer.commands)
