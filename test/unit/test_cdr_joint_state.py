"""
The serialized JointState readers and writer (msg_adapters.cdr_joint_state), no DDS.

rclpy's own serializer and deserializer are the oracle both ways: values
compared bit for bit (NaN payloads, signalling NaNs, infinities, -0.0,
denormals), strings of every length mod 8 (empty, non-ASCII, without NUL,
with NULs inside, invalid UTF-8), empty arrays, every truncation of a valid
message and random corruptions, which the reader must refuse with
``CdrError`` naming the field exactly when rclpy refuses them (and
otherwise read the same thing). ``JointStateCommands.read`` must give what
``command_values`` gives for the message rclpy deserializes.
"""

from array import array
from functools import partial
import struct

from devkit import integration_topics
from devkit.hostile_floats import HOSTILE
import msg_adapters as adapt
from msg_adapters import cdr_joint_state as codec
from msg_adapters import fill_joint_state, new_joint_state
from msg_adapters.cdr import CdrError
import numpy as np
import pytest
from rclpy.serialization import deserialize_message, serialize_message
from sensor_msgs.msg import JointState

RNG = np.random.default_rng(41)
FRAMES = ['', 'b', 'ba', 'bas', 'base', 'base_', 'base_l', 'base_li', 'base_link', 'é', '基座',
          'frame/with/slashes/and_a_long_tail_of_text_0123456789']
STAMPS = [(0, 0), (17, 999_999_999), (-1, 5), (-2 ** 31, 0), (2 ** 31 - 1, 2 ** 32 - 1),
          (-3, 4_000_000_000)]
NAMES = ('act0', 'act1', 'act2', 'act3')
NAME_POOL = list(NAMES) + ['', 'a', 'joint_number_0', 'é', '基座', 'x' * 7, 'act4']
#: Raw string bytes rclpy's serializer never writes, with their CDR length.
STRANGE = {'length 0': b'', 'no NUL': b'abcd', 'NUL inside': b'a\x00c\x00',
           'NUL first': b'\x00bc\x00', 'bad UTF-8': b'\xff\xfe\x80\x00',
           'cut UTF-8': b'a\xe5\x9f\x00', 'surrogate': b'\xed\xa0\x80\x00',
           'overlong': b'\xc0\xaf\x00', 'only NUL': b'\x00', 'act0 no NUL': b'act0'}


def bits(values):
    """Return the uint64 bit patterns of floats (NaNs compared by payload)."""
    return np.asarray(values, dtype=np.float64).reshape(-1).view(np.uint64).tolist()


def random_values(n):
    """Return n floats: normal values mixed with hostile ones."""
    out = RNG.normal(scale=10.0, size=n).tolist()
    for k in RNG.choice(n, size=int(RNG.integers(0, n + 1)), replace=False) if n else ():
        out[k] = HOSTILE[int(RNG.integers(len(HOSTILE)))]
    return out


joint_state = partial(integration_topics.joint_state, stamp=(12, 345))


def random_joint_state():
    """Make a JointState of any shape: names from NAME_POOL, arrays of 0..6 values."""
    picks = RNG.integers(len(NAME_POOL), size=int(RNG.integers(0, 7)))
    names = [NAME_POOL[int(k)] for k in picks]
    arrays = [random_values(int(RNG.integers(0, 7))) for _ in range(3)]
    return joint_state(names, *arrays, frame=FRAMES[int(RNG.integers(len(FRAMES)))],
                       stamp=STAMPS[int(RNG.integers(len(STAMPS)))])


def rclpy_read(data):
    """Return the fields of a JointState by rclpy (floats as bits), None if rclpy refuses."""
    try:
        msg = deserialize_message(bytes(data), JointState)
    except Exception:               # rclpy raises RMWError (a fast-CDR exception)
        return None
    s = msg.header.stamp
    return (adapt.stamp_ns(s), (s.sec, s.nanosec), msg.header.frame_id, list(msg.name),
            bits(msg.position), bits(msg.velocity), bits(msg.effort))


def ours(data):
    """Return the same by our reader, or None if it raises CdrError (nothing else)."""
    try:
        got = codec.read_joint_state(data)
    except CdrError as exc:
        assert str(exc).startswith('JointState: '), exc
        return None
    ns, stamp, frame, names, position, velocity, effort = got
    assert all(isinstance(a, tuple) for a in (position, velocity, effort))
    return ns, stamp, frame, names, bits(position), bits(velocity), bits(effort)


def cdr_joint_state(frame, names, arrays=((), (), ()), stamp=(1, 2)):
    """Serialize a JointState by hand from raw string bytes (no NUL added), zero padding."""
    buf = bytearray(b'\x00\x01\x00\x00') + struct.pack('<iI', *stamp)

    def align(n):
        buf.extend(b'\x00' * (-(len(buf) - 4) % n))

    def string(raw):
        align(4)
        buf.extend(struct.pack('<I', len(raw)) + raw)

    string(frame)
    align(4)
    buf.extend(struct.pack('<I', len(names)))
    for raw in names:
        string(raw)
    for values in arrays:
        align(4)
        buf.extend(struct.pack('<I', len(values)))
        if values:
            align(8)
            buf.extend(struct.pack(f'<{len(values)}d', *values))
    return bytes(buf)


# ------------------------------------------------------------------- reading
@pytest.mark.parametrize('frame', FRAMES)
def test_read_matches_rclpy(frame):
    for k in range(60):
        msg = random_joint_state()
        msg.header.frame_id = frame
        data = serialize_message(msg)
        got = ours(data)
        assert got is not None and got == rclpy_read(data)
        assert got[2:4] == (frame, list(msg.name))
        assert got[4:] == (bits(msg.position), bits(msg.velocity), bits(msg.effort))
        # bytes-like buffers, and bytes after the message (DDS pads a payload to 4)
        for buffer in (bytearray(data), memoryview(data), data + b'\x00\x00\x00',
                       data + bytes(RNG.integers(256, size=9, dtype=np.uint8))):
            assert ours(buffer) == got


def test_empty_and_hostile_values_each_field():
    assert ours(serialize_message(JointState())) == (0, (0, 0), '', [], [], [], [])
    for field in ('position', 'velocity', 'effort'):
        for value in HOSTILE:
            arrays = {'position': [1.0] * 4, 'velocity': [], 'effort': [2.0]}
            arrays[field] = [0.5, value, -0.0, value]
            data = serialize_message(joint_state(NAMES, **arrays))
            got = ours(data)
            assert got == rclpy_read(data)
            assert got[('position', 'velocity', 'effort').index(field) + 4] == bits(
                arrays[field])


@pytest.mark.parametrize('frame', ['', 'b', 'base', 'base_li', '基座'])
def test_every_truncation_refused_as_rclpy(frame):
    for msg in (joint_state(NAMES, [1.0] * 4, [2.0] * 4, [3.0] * 4, frame),
                joint_state(['é', '', 'x' * 7], [1.0], [], [5.0, 6.0], frame)):
        data = serialize_message(msg)
        end = len(cdr_joint_state(frame.encode() + b'\x00',
                                  [n.encode() + b'\x00' for n in msg.name],
                                  (msg.position, msg.velocity, msg.effort)))
        for cut in range(end):
            with pytest.raises(CdrError, match='^JointState: ') as info:
                codec.read_joint_state(data[:cut])
            assert any(word in str(info.value) for word in (
                'truncated', 'too short', 'past the end', 'cannot fit')), info.value
            assert rclpy_read(data[:cut]) is None, cut       # rclpy refuses them too
        assert ours(data[:end]) == rclpy_read(data[:end]) is not None


def test_refusals_name_the_field():
    names = [b'act0\x00', b'act1\x00', b'act2\x00']
    good = cdr_joint_state(b'base\x00', names, ([1.0] * 3, [2.0] * 3, [3.0] * 3))
    assert ours(good) is not None
    three = cdr_joint_state(b'', [b'ab\x00', b'\x00', b'c\x00'])     # name[2]'s length at 36
    assert ours(three)[3] == ['ab', '', 'c']
    with pytest.raises(ValueError, match=r'JointState: header: 0 bytes, too short'):
        codec.read_joint_state(b'')
    with pytest.raises(CdrError, match=r'not little-endian CDR \(encapsulation 00000000'):
        codec.read_joint_state(b'\x00\x00\x00\x00' + good[4:])
    for enc in (b'\x00\x03', b'\x00\x07', b'\x01\x01', b'\xff\xff'):
        with pytest.raises(CdrError, match='not little-endian CDR'):
            codec.read_joint_state(enc + good[2:])
    # the options bytes are not read: rclpy ignores them too
    assert ours(good[:2] + b'\x00\x03' + good[4:]) == ours(good)
    cases = [
        (cdr_joint_state(b'x' * 50, [])[:40], 'header.frame_id: string of 50 bytes runs past'),
        (good[:12] + struct.pack('<I', 2 ** 32 - 1) + good[16:],
         'header.frame_id: string of 4294967295 bytes runs past the end'),
        (cdr_joint_state(b'', [])[:16], r'name: message truncated \(16 bytes, the count at 16'),
        (cdr_joint_state(b'', [b'a\x00'] * 3)[:16] + struct.pack('<I', 10 ** 6) + bytes(40),
         'name: 1000000 strings cannot fit'),
        (three[:36] + struct.pack('<I', 99) + three[40:], r'name\[2\]: string of 99 bytes'),
        (cdr_joint_state(b'', [b'ab\x00', b'cd'])[:33], r'name\[1\]: string of 2 bytes'),
        (cdr_joint_state(b'', [b'ab\x00'])[:30], 'position: message truncated'),
        (cdr_joint_state(b'', [], ([1.0, 2.0], (), ()))[:-12],
         'position: 2 values run past the end'),
        (cdr_joint_state(b'', [], ([1.0], [2.0], ()))[:-9], 'velocity: 1 values run past'),
        (cdr_joint_state(b'', [], ([1.0], [], [3.0]))[:-8], 'effort: 1 values run past'),
        (cdr_joint_state(b'', [], ([1.0], [], []))[:-4], 'effort: message truncated'),
    ]
    for data, text in cases:
        with pytest.raises(CdrError, match='JointState: ' + text):
            codec.read_joint_state(data)
        assert rclpy_read(data) is None, text


def test_strange_strings_as_rclpy():
    """String bytes rclpy's serializer never writes (frame_id and names): read as rclpy."""
    for name, raw in STRANGE.items():
        for data in (cdr_joint_state(raw, [b'act0\x00'], ([1.0], [], [])),
                     cdr_joint_state(b'base\x00', [b'a\x00', raw, raw + raw], ([1.0], [2.0], [])),
                     cdr_joint_state(raw, [raw] * 4, ([1.0] * 4, [2.0] * 4, [3.0] * 4))):
            got = ours(data)
            assert got is not None and got == rclpy_read(data), name
    data = cdr_joint_state(STRANGE['NUL inside'], [STRANGE['bad UTF-8'], STRANGE['no NUL']])
    assert ours(data)[2:4] == ('a', ['\ufffd' * 3, 'abcd'])


def test_corruptions_refused_exactly_when_rclpy_refuses():
    valid = [serialize_message(joint_state(NAMES, [1.0] * 4, [2.0] * 4, [3.0] * 4, frame))
             for frame in ('', 'bas', 'base_link')]
    valid += [serialize_message(joint_state(['é', ''], [1.0], [], [3.0, 4.0], '基座')),
              serialize_message(joint_state([], [], [], []))]
    for trial in range(3000):
        data = bytearray(valid[trial % len(valid)])
        for i in RNG.integers(4, 40 if trial % 2 else len(data), size=int(RNG.integers(1, 4))):
            data[i] = int(RNG.integers(256))
        if trial % 5 == 0:                  # a small count or length (the realistic ones)
            at = int(RNG.integers(3, (len(data) - 4) // 4)) * 4
            data[at:at + 4] = struct.pack('<I', int(RNG.integers(0, 12)))
        if trial % 7 == 0:
            del data[int(RNG.integers(len(data))):]
        data = bytes(data)
        assert ours(data) == rclpy_read(data), data.hex()
    for n in range(0, 160):                 # random bytes behind a valid encapsulation
        data = b'\x00\x01\x00\x00' + bytes(RNG.integers(256, size=n, dtype=np.uint8))
        assert ours(data) == rclpy_read(data), data.hex()
    for n in range(16, 80, 4):              # small counts everywhere: more of them parse
        data = b'\x00\x01\x00\x00' + bytes(RNG.integers(0, 3, size=n, dtype=np.uint8))
        assert ours(data) == rclpy_read(data), data.hex()


def stamp_or_none(read, data):
    try:
        return read(data)
    except CdrError:
        return None


def test_stamps_as_read_joint_state():
    """Known structures read at once, the rest by read_joint_state: the same stamps, refusals."""
    stamps = codec.JointStateStamps()
    valid = [adapt.JointStateWriter(NAMES).write((5, 6), 1.0, 2.0, 3.0),
             serialize_message(joint_state(NAMES, [1.0] * 4, [2.0] * 4, [3.0] * 4, 'base')),
             serialize_message(joint_state(['é', ''], [1.0], [], [3.0, 4.0], '基座')),
             serialize_message(joint_state([], [], [], []))]
    for data in valid:                      # learnt, and then read at once
        assert stamps.read(data) == stamps.read(bytearray(data)) == ours(data)[0]
    assert stamps.remembered == len(valid)

    def general(data, payloads=None):
        raise AssertionError('the general path')
    for trial in range(4000):
        data = bytearray(valid[trial % len(valid)])
        if trial % 3 == 0:                  # the stamp and the values: the same structure
            data[4:12] = bytes(RNG.integers(256, size=8, dtype=np.uint8))
            for lo in range(len(data) - 8):
                if RNG.random() < 0.1:
                    data[lo] = int(RNG.integers(256))
        else:
            for i in RNG.integers(0, len(data), size=int(RNG.integers(1, 4))):
                data[i] = int(RNG.integers(256))
        data = bytes(data)
        assert stamp_or_none(stamps.read, data) == (None if ours(data) is None
                                                    else ours(data)[0]), data.hex()
    for data in valid:
        stamps.read(data)                   # the structure of the latest read is remembered
        data = data[:4] + struct.pack('<iI', -7, 8) + data[12:]
        original, codec.parse = codec.parse, general
        try:
            assert stamps.read(data) == -7 * 10 ** 9 + 8
        finally:
            codec.parse = original
    for n in range(120):                    # more sizes than remembered: all still read
        data = serialize_message(joint_state(['x' * n], [1.0]))
        assert stamps.read(data) == ours(data)[0]
    assert stamps.remembered == codec.JointStateStamps.MAX_LAYOUTS
    with pytest.raises(CdrError, match='JointState: header'):
        stamps.read(b'\x00\x01')


# ------------------------------------------------------------------ commands
def command_bits(command):
    """(stamp_ns, q, qd, effort bits, stamp) of a Command."""
    return (command.stamp_ns, *(bits(v) for v in (command.q, command.qd, command.effort)),
            command.stamp)


def expected_command(data, joint_names):
    """Return what plant_node read before: command_values of rclpy's message, or its reason."""
    msg = deserialize_message(data, JointState)
    try:
        return command_bits(adapt.command_values(msg, joint_names))
    except ValueError as exc:
        return str(exc)


def read_command(reader, data):
    """Return ``reader.read(data)`` as ``expected_command`` does (a ValueError: its text)."""
    try:
        got = reader.read(data)
    except ValueError as exc:
        return str(exc)
    n = len(reader.joint_names)
    assert all(type(v) is list and len(v) == n for v in (got.q, got.qd, got.effort))
    return command_bits(got)


def test_commands_match_command_values():
    reader = codec.JointStateCommands(NAMES)
    writer = adapt.JointStateWriter(NAMES)
    shapes = 0
    for trial in range(1500):
        kind = trial % 6
        names = list(NAMES)
        if kind == 1:
            names = list(RNG.permutation(names))
        elif kind == 2:                     # renamed, missing, repeated, extra
            picks = RNG.integers(len(NAME_POOL), size=int(RNG.integers(0, 6)))
            names = [NAME_POOL[int(k)] for k in picks]
        lengths = [len(names)] * 3
        if kind == 3:
            lengths = [int(v) for v in RNG.integers(0, 6, size=3)]
        elif kind == 4:                     # the JointState convention: not given = 0
            lengths = [len(names), 0, int(RNG.choice([0, len(names)]))]
        arrays = [random_values(n) for n in lengths]
        frame = FRAMES[int(RNG.integers(len(FRAMES)))]
        stamp = STAMPS[int(RNG.integers(len(STAMPS)))]
        data = serialize_message(joint_state(names, *arrays, frame=frame, stamp=stamp))
        expected = expected_command(data, NAMES)
        assert read_command(reader, data) == expected
        if kind == 5:                       # dynamics_node's bytes: zero padding
            data = adapt.JointStateWriter(NAMES, frame).write(stamp, *arrays)
            assert read_command(reader, data) == expected_command(data, NAMES) == expected
        shapes += not isinstance(expected, str)
    assert 700 < shapes < 1300
    data = writer.write((3, 4), [1.0, 2.0, 3.0, 4.0], 0.5, [HOSTILE[0]] * 4)
    assert read_command(reader, data) == (3_000_000_004, bits([1.0, 2.0, 3.0, 4.0]),
                                          bits([0.5] * 4), bits([HOSTILE[0]] * 4), (3, 4))


def test_commands_in_order_are_read_in_one_unpack(monkeypatch):
    reader = codec.JointStateCommands(NAMES)
    cases = []
    for frame in FRAMES:
        arrays = [random_values(4) for _ in range(3)]
        msg = joint_state(NAMES, *arrays, frame=frame, stamp=(7, 8))
        cases += [serialize_message(msg), adapt.JointStateWriter(NAMES, frame).write(
            (7, 8), *arrays)]
    expected = [expected_command(data, NAMES) for data in cases]

    def general(data):
        raise AssertionError('the general path')
    monkeypatch.setattr(codec, 'read_joint_state', general)
    assert [read_command(reader, data) for data in cases] == expected


def test_commands_raise_nothing_but_value_errors():
    reader = codec.JointStateCommands(NAMES)
    data = adapt.JointStateWriter(NAMES, 'base').write((1, 2), 1.0, 2.0, 3.0)
    for cut in range(len(data)):
        got = read_command(reader, data[:cut])
        assert isinstance(got, str) and got.startswith('JointState: '), cut
    for trial in range(3000):
        buf = bytearray(data)
        for i in RNG.integers(0, len(buf), size=int(RNG.integers(1, 4))):
            buf[i] = int(RNG.integers(256))
        buf = bytes(buf)
        got = read_command(reader, buf)
        if rclpy_read(buf) is None:
            assert isinstance(got, str) and got.startswith('JointState: ')
        else:
            assert got == expected_command(buf, NAMES), buf.hex()
    assert (read_command(reader, bytearray(data)) == read_command(reader, memoryview(data))
            == read_command(reader, data))


@pytest.mark.parametrize('joint_names', [('a\x00b', 'c', 'd', 'e'), ('\ufffd', 'c', 'd', 'e'),
                                         ('\ud800', 'c', 'd', 'e'), ('a', 'b', 'c'),
                                         ('q0', 'q1', 'q2', 'q3', 'q4'), ('', 'é', '基座', 'x')])
def test_commands_for_any_joint_names(joint_names):
    reader = codec.JointStateCommands(joint_names)
    raws = [b'a\x00b\x00', b'a\x00', b'c\x00', b'd\x00', b'e\x00', b'\xff\x00',
            b'\xed\xa0\x80\x00', b'\x00', b'\xc3\xa9\x00', b'\xe5\x9f\xba\xe5\xba\xa7\x00', b'x',
            b'q0\x00', b'q1\x00', b'q2\x00', b'q3\x00', b'q4\x00', b'a\x00', b'b\x00']
    for name in joint_names:
        try:
            raws.append(name.encode() + b'\x00')
        except UnicodeEncodeError:
            pass
    n = len(joint_names)
    for trial in range(400):
        names = [raws[int(k)] for k in RNG.integers(len(raws), size=n)]
        if trial % 3 == 0:                  # the names, as rclpy would send them, shuffled
            names = [raws[-n + int(k)] if n <= len(raws) else b'' for k in RNG.permutation(n)]
        data = cdr_joint_state(b'', names, [random_values(n) for _ in range(3)])
        assert read_command(reader, data) == expected_command(data, joint_names)


# ------------------------------------------------------------------- writing
def joint_state_fields(names, frame):
    """(start, stop) of every byte of a serialized JointState that is not padding."""
    fields, off = [(0, 4)], 4

    def prim(size, count=1):
        nonlocal off
        off += (-(off - 4)) % size
        fields.append((off, off + size * count))
        off += size * count

    def string(text):
        nonlocal off
        prim(4)
        n = len(text.encode()) + 1
        fields.append((off, off + n))
        off += n

    prim(4)
    prim(4)
    string(frame)
    prim(4)
    for name in names:
        string(name)
    for _ in range(3):
        prim(4)
        prim(8, 4)
    return fields, off


NAME_SETS = [['act0', 'act1', 'act2', 'act3'], ['a', 'bb', 'ccc', 'dddd'], ['', '', '', ''],
             ['joint_number_0', 'é', '基座', 'x' * 7], ['q0', 'q1', 'q2', 'q3', 'q4'], []]


@pytest.mark.parametrize('names', NAME_SETS)
@pytest.mark.parametrize('frame', ['', 'b', 'ba', 'bas', 'base', 'base_li', 'bâse'])
def test_writer_matches_serialize_message(names, frame):
    writer = codec.JointStateWriter(names, frame)
    msg = new_joint_state(names)
    msg.header.frame_id = frame
    fields, size = joint_state_fields(names, frame)
    for k in range(40):
        sec, nanosec = STAMPS[k % len(STAMPS)]
        stamp = msg.header.stamp.__class__(sec=sec, nanosec=nanosec)
        if k % 4 == 3:                      # scalars, lists and arrays, as fill_joint_state
            args = (float(random_values(1)[0]), random_values(4), 0)
        else:
            args = tuple(np.array(random_values(4)) for _ in range(3))
        fill_joint_state(msg, stamp, *args)
        theirs = serialize_message(msg)
        got = writer.write((sec, nanosec) if k % 2 else stamp, *args)
        assert isinstance(got, bytes) and len(got) == len(theirs) == size == writer.size
        covered = np.zeros(size, dtype=bool)
        for lo, hi in fields:
            covered[lo:hi] = True
            assert got[lo:hi] == theirs[lo:hi], (lo, hi)
        assert not np.frombuffer(got, np.uint8)[~covered].any()    # our padding is zero
        back = deserialize_message(got, JointState)
        assert (back.header.stamp.sec, back.header.stamp.nanosec) == (sec, nanosec)
        assert back.header.frame_id == frame and list(back.name) == names
        for field in ('position', 'velocity', 'effort'):
            assert bytes(array('d', getattr(back, field))) == bytes(getattr(msg, field))


def test_writer_names_with_nul_as_rclpy():
    names = ['a\x00b', 'c', 'd', 'e']
    msg = new_joint_state(names)
    fill_joint_state(msg, msg.header.stamp, 1.0, 2.0, 3.0)
    got = codec.JointStateWriter(names).write((0, 0), 1.0, 2.0, 3.0)
    assert list(deserialize_message(got, JointState).name) == ['a', 'c', 'd', 'e']
    assert len(got) == len(serialize_message(msg))


def test_writer_refuses_what_does_not_fit():
    writer = codec.JointStateWriter(['a', 'b', 'c', 'd'])
    four = np.zeros(4)
    for stamp, values in (((2 ** 31, 0), (four, four, four)), ((0, -1), (four, four, four)),
                          ((0, 0), (np.zeros(3), four, four)),
                          ((0, 0), (four, [1.0] * 5, four)), ((0, 0), (four, four, ['x'] * 4))):
        with pytest.raises(ValueError, match='JointState command'):
            writer.write(stamp, *values)
