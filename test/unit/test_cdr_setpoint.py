"""
The serialized setpoint readers and writers (msg_adapters.cdr_setpoint), no DDS.

rclpy's own serializer and deserializer are the oracle both ways: values
compared bit for bit (NaN payloads, signalling NaNs, infinities, -0.0,
denormals), frame_ids of every length mod 8 (empty and non-ASCII), every
truncation of a valid message, and random corruptions, which the readers must
refuse with ``CdrError`` exactly when rclpy refuses them (and otherwise read
the same thing).
"""

import struct

from devkit.hostile_floats import HOSTILE
from geometry_msgs.msg import AccelStamped, PoseStamped, TwistStamped, WrenchStamped
import msg_adapters as adapt
from msg_adapters import cdr_setpoint as codec
from msg_adapters import setpoint_into, stamp_ns, wrench_into
from msg_adapters.cdr import CdrError
from msg_adapters.trajectory import fill_pose
import numpy as np
import pytest
from rclpy.serialization import deserialize_message, serialize_message
from upspru_dynamics import RobotModel
from upspru_dynamics.core.state import Column, WIDTH
from upspru_dynamics.logic.serving import Server, write_setpoint
from upspru_dynamics.logic.watchdog import Watchdog

RNG = np.random.default_rng(23)
FRAMES = ['', 'b', 'ba', 'bas', 'base', 'base_', 'base_l', 'base_li', 'base_link',
          'é', 'bâse', '基座', 'frame/with/slashes/and_a_long_tail_of_text_0123456789']
STAMPS = [(0, 0), (17, 999_999_999), (-1, 5), (-2 ** 31, 0), (2 ** 31 - 1, 2 ** 32 - 1),
          (-3, 4_000_000_000)]
# (message type, payload attribute, its two/three sub-messages and their fields, reader)
KINDS = {
    'pose': (PoseStamped, 'pose', (('position', 'xyz'), ('orientation', 'xyzw')),
             codec.read_pose_stamped),
    'twist': (TwistStamped, 'twist', (('linear', 'xyz'), ('angular', 'xyz')),
              codec.read_twist_stamped),
    'accel': (AccelStamped, 'accel', (('linear', 'xyz'), ('angular', 'xyz')),
              codec.read_accel_stamped),
    'wrench': (WrenchStamped, 'wrench', (('force', 'xyz'), ('torque', 'xyz')),
               codec.read_wrench_stamped),
}


def bits(values):
    """Return the uint64 bit patterns of floats (NaNs compared by payload)."""
    return np.asarray(values, dtype=np.float64).view(np.uint64).tolist()


def random_values(n):
    """Return n floats: normal values mixed with hostile ones."""
    out = RNG.normal(scale=10.0, size=n).tolist()
    for k in RNG.choice(n, size=int(RNG.integers(0, n + 1)), replace=False):
        out[k] = HOSTILE[int(RNG.integers(len(HOSTILE)))]
    return out


def make(kind, values, frame='base', stamp=(17, 999_999_999)):
    """Make a message of ``kind`` holding ``values`` in column order."""
    msg_type, attr, parts, _ = KINDS[kind]
    msg = msg_type()
    msg.header.frame_id = frame
    msg.header.stamp.sec, msg.header.stamp.nanosec = stamp
    payload = getattr(msg, attr)
    values = list(values)
    for name, axes in parts:
        sub = getattr(payload, name)
        for axis in axes:
            setattr(sub, axis, values.pop(0))
    return msg


def message_values(kind, msg):
    """Return the payload of a message in column order (as read by attribute)."""
    _, attr, parts, _ = KINDS[kind]
    payload = getattr(msg, attr)
    return [getattr(getattr(payload, name), axis) for name, axes in parts for axis in axes]


def width(kind):
    return 7 if kind == 'pose' else 6


def rclpy_read(kind, data):
    """(stamp_ns, stamp, frame_id, values bits) by rclpy, or None if rclpy refuses."""
    try:
        msg = deserialize_message(data, KINDS[kind][0])
    except Exception:               # rclpy raises RMWError (a fast-CDR exception)
        return None
    s = msg.header.stamp
    return stamp_ns(s), (s.sec, s.nanosec), msg.header.frame_id, bits(message_values(kind, msg))


def ours(kind, data):
    """Return the same by our reader, or None if it raises CdrError (nothing else)."""
    try:
        ns, stamp, frame, values = KINDS[kind][3](data)
    except CdrError as exc:
        assert str(exc)
        return None
    assert isinstance(values, tuple) and len(values) == width(kind)
    return ns, stamp, frame, bits(values)


# ------------------------------------------------------------------- reading
@pytest.mark.parametrize('kind', KINDS)
@pytest.mark.parametrize('frame', FRAMES)
def test_read_matches_rclpy(kind, frame):
    for stamp in STAMPS:
        values = random_values(width(kind))
        msg = make(kind, values, frame, stamp)
        data = serialize_message(msg)
        got = ours(kind, data)
        assert got == rclpy_read(kind, data)
        assert got == (stamp_ns(msg.header.stamp), stamp, frame, bits(values))
        # bytes-like buffers, and the payload padding DDS may leave after the message
        for buffer in (bytearray(data), memoryview(data), data + b'\x00\x00\x00',
                       data + bytes(RNG.integers(256, size=9, dtype=np.uint8))):
            assert ours(kind, buffer) == got


def test_hostile_values_each_field():
    for kind in KINDS:
        for k in range(width(kind)):
            for value in HOSTILE:
                values = [1.0] * width(kind)
                values[k] = value
                data = serialize_message(make(kind, values))
                assert ours(kind, data)[3] == bits(values) == rclpy_read(kind, data)[3]


@pytest.mark.parametrize('twist_none, accel_none', [(False, False), (True, False),
                                                    (False, True), (True, True)])
def test_the_reads_into_the_row_match_setpoint_into(twist_none, accel_none):
    # the node's path: the readers' parts, written by serving.write_setpoint
    for _ in range(200):
        frame = FRAMES[int(RNG.integers(len(FRAMES)))]
        msgs = [make(kind, random_values(width(kind)), frame)
                for kind in ('pose', 'twist', 'accel')]
        raw = [serialize_message(m) for m in msgs]
        if twist_none:
            msgs[1] = raw[1] = None
        if accel_none:
            msgs[2] = raw[2] = None
        garbage = RNG.normal(size=WIDTH)
        expected, got = garbage.copy(), garbage.copy()
        setpoint_into(*(None if m is None else deserialize_message(serialize_message(m),
                                                                   type(m)) for m in msgs),
                      expected)
        readers = (codec.read_pose_stamped, codec.read_twist_stamped, codec.read_accel_stamped)
        write_setpoint(got, *(None if r is None else read(r) for read, r in zip(readers, raw)))
        assert bits(got) == bits(expected)


def test_a_wrench_read_and_held_matches_wrench_into():
    server = Server(RobotModel.default(), Watchdog())
    for frame in FRAMES:
        msg = make('wrench', random_values(6), frame, (5, 6))
        data = serialize_message(msg)
        expected = RNG.normal(size=WIDTH)
        wrench_into(deserialize_message(data, WrenchStamped), expected)
        stamp_ns, stamp, frame_id, values = codec.read_wrench_stamped(data)
        assert (stamp_ns, stamp, frame_id) == (5_000_000_006, (5, 6), frame)
        server.hold_wrench(frame_id, values)
        assert bits(server.state.data[Column.WRENCH]) == bits(expected[Column.WRENCH])
        assert bits(values) == bits(message_values('wrench', msg))
        with pytest.raises(CdrError):
            codec.read_wrench_stamped(data[:-1])


@pytest.mark.parametrize('kind', KINDS)
@pytest.mark.parametrize('frame', ['', 'b', 'base', 'base_li', '基座'])
def test_every_truncation_refused(kind, frame):
    data = serialize_message(make(kind, random_values(width(kind)), frame))
    for cut in range(len(data)):
        with pytest.raises(CdrError, match=KINDS[kind][0].__name__) as info:
            KINDS[kind][3](data[:cut])
        assert any(word in str(info.value) for word in ('truncated', 'too short',
                                                        'runs past the end')), info.value
        assert rclpy_read(kind, data[:cut]) is None         # rclpy refuses them too


def test_refusals_name_the_problem():
    data = serialize_message(make('pose', [0.0] * 7, 'bas'))
    with pytest.raises(ValueError, match=r'PoseStamped: 0 bytes, too short'):
        codec.read_pose_stamped(b'')
    with pytest.raises(CdrError, match='not little-endian CDR .encapsulation 00000000'):
        codec.read_pose_stamped(b'\x00\x00\x00\x00' + data[4:])
    for enc in (b'\x00\x03', b'\x00\x07', b'\x01\x01', b'\xff\xff'):
        with pytest.raises(CdrError, match='not little-endian CDR'):
            codec.read_twist_stamped(enc + data[2:])
    huge = data[:12] + struct.pack('<I', 2 ** 32 - 1) + data[16:]
    with pytest.raises(CdrError, match='frame_id of 4294967295 bytes runs past the end of '
                                       'the 76-byte message'):
        codec.read_accel_stamped(huge)
    with pytest.raises(CdrError, match=r'message truncated \(75 bytes, 76 needed\)'):
        codec.read_pose_stamped(data[:-1])
    # the options bytes are not read: rclpy ignores them too (DDS puts padding counts there)
    assert ours('pose', data[:2] + b'\x00\x03' + data[4:]) == ours('pose', data)


@pytest.mark.parametrize('kind', KINDS)
def test_strange_frame_ids_as_rclpy(kind):
    """frame_id bytes rclpy's serializer never writes: read as rclpy reads them."""
    data = serialize_message(make(kind, random_values(width(kind)), 'abc'))
    tail = data[20:]                        # the payload, at 20 for a string of 4 bytes
    cases = {'length 0': struct.pack('<I', 0) + b'\x00' * 4,
             'no NUL': struct.pack('<I', 4) + b'abcd',
             'NUL inside': struct.pack('<I', 4) + b'a\x00c\x00',
             'NUL first': struct.pack('<I', 4) + b'\x00bc\x00',
             'bad UTF-8': struct.pack('<I', 4) + b'\xff\xfe\x80\x00',
             'cut UTF-8': struct.pack('<I', 4) + b'a\xe5\x9f\x00',
             'surrogate': struct.pack('<I', 4) + b'\xed\xa0\x80\x00'}
    for name, middle in cases.items():
        buf = data[:12] + middle + tail
        got = ours(kind, buf)
        assert got is not None and got == rclpy_read(kind, buf), name
    assert ours(kind, data[:12] + cases['NUL inside'] + tail)[2] == 'a'
    assert ours(kind, data[:12] + cases['bad UTF-8'] + tail)[2] == '\ufffd' * 3


@pytest.mark.parametrize('kind', KINDS)
def test_corruptions_refused_exactly_when_rclpy_refuses(kind):
    valid = [serialize_message(make(kind, random_values(width(kind)), frame))
             for frame in ('', 'bas', 'base_link', '基座')]
    for trial in range(1500):
        data = bytearray(valid[trial % len(valid)])
        for i in RNG.integers(0, 24 if trial % 2 else len(data), size=int(RNG.integers(1, 4))):
            data[i] = int(RNG.integers(256))
        if trial % 5 == 0:                  # a small length (the realistic corruption)
            data[12:16] = struct.pack('<I', int(RNG.integers(0, 40)))
        if trial % 7 == 0:
            del data[int(RNG.integers(len(data))):]
        data = bytes(data)
        got = ours(kind, data)
        if data[:2] != b'\x00\x01':
            assert got is None              # refused; rclpy reads some other ids as CDR_LE
        else:
            assert got == rclpy_read(kind, data), data.hex()
    for n in range(0, 120):                 # random bytes behind a valid encapsulation
        data = b'\x00\x01\x00\x00' + bytes(RNG.integers(256, size=n, dtype=np.uint8))
        assert ours(kind, data) == rclpy_read(kind, data)


# ------------------------------------------------------------------- writing
def assert_same_bytes(got, theirs, frame):
    """Our bytes equal rclpy's on every byte but the padding, and our padding is zero."""
    data = frame.encode().split(b'\x00', 1)[0] + b'\x00'
    start = 16 + len(data)
    first = start + (4 - start) % 8
    assert isinstance(got, bytes) and len(got) == len(theirs)
    assert got[:start] == theirs[:start] and got[first:] == theirs[first:]
    assert got[start:first] == b'\x00' * (first - start)


def writer_of(kind, frame):
    if kind == 'pose':
        return codec.PoseStampedWriter(frame)
    return codec.StampedWriter(KINDS[kind][0].__name__, 6, frame)


@pytest.mark.parametrize('kind', KINDS)
@pytest.mark.parametrize('frame', FRAMES + ['a\x00b'])
def test_stamped_writers_match_serialize_message(kind, frame):
    writer = writer_of(kind, frame)
    n = 7 if kind == 'pose' else 6
    for k in range(30):
        stamp = STAMPS[k % len(STAMPS)]
        values = random_values(n)
        msg = make(kind, values, frame, stamp)
        theirs = serialize_message(msg)
        argument = values if k % 3 else np.array(values)
        got = writer.write(stamp if k % 2 else msg.header.stamp, argument)
        assert len(got) == writer.size
        assert_same_bytes(got, theirs, frame)
        back = deserialize_message(got, KINDS[kind][0])
        assert back.header.frame_id == frame.split('\x00')[0]
        assert (back.header.stamp.sec, back.header.stamp.nanosec) == stamp
        assert bits(message_values(kind, back)) == bits(values)


def test_setpoint_writer_matches_fill_setpoint():
    for frame in ('', 'bas', 'base', 'base_link', '基座'):
        writer = codec.SetpointWriter(frame)
        messages = (PoseStamped(), TwistStamped(), AccelStamped())
        for msg in messages:
            msg.header.frame_id = frame
        for k in range(40):
            row = random_values(31 if k % 2 else 19)
            stamp = STAMPS[k % len(STAMPS)]
            adapt.fill_setpoint(np.array(row), *messages)
            for msg in messages:
                msg.header.stamp.sec, msg.header.stamp.nanosec = stamp
            argument = np.array(row) if k % 3 == 0 else row
            got = writer.write(stamp if k % 2 else messages[0].header.stamp, argument)
            assert len(got) == 3
            for ours_, msg in zip(got, messages):
                assert_same_bytes(ours_, serialize_message(msg), frame)
            assert bits(row[Column.POSE]) == bits(message_values(
                'pose', deserialize_message(got[0], PoseStamped)))


def test_platform_pose_matches_fill_pose():
    writer = codec.PoseStampedWriter('base')
    msg = PoseStamped()
    msg.header.frame_id = 'base'
    for k in range(50):
        z, *quat = random_values(5)
        stamp = STAMPS[k % len(STAMPS)]
        msg.header.stamp.sec, msg.header.stamp.nanosec = stamp
        fill_pose(msg, stamp, 'base', (0.0, 0.0, z), quat)
        assert_same_bytes(writer.write_platform(stamp, z, quat), serialize_message(msg), 'base')


def test_writers_refuse_what_does_not_fit():
    pose, twist = codec.PoseStampedWriter(), codec.StampedWriter('TwistStamped', 6)
    for writer, stamp, values in ((pose, (2 ** 31, 0), [0.0] * 7), (pose, (0, -1), [0.0] * 7),
                                  (pose, (0, 0), [0.0] * 6), (twist, (0, 0), [0.0] * 7),
                                  (twist, (0, 0), ['x'] * 6), (twist, (0.5, 0), [0.0] * 6)):
        with pytest.raises(ValueError, match=f'^{writer.kind}: '):
            writer.write(stamp, values)
    with pytest.raises(ValueError, match='^PoseStamped: '):
        codec.SetpointWriter().write((0, 0), [0.0] * 5)
    with pytest.raises(UnicodeEncodeError):     # rclpy cannot serialize it either
        codec.PoseStampedWriter('\ud800')
