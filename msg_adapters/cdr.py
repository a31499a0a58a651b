"""
Whole trajectories as serialized CDR (the bytes DDS carries), read and written with numpy.

rclpy turns a received message into Python objects one field at a time: a
10,000-point MultiDOFJointTrajectory takes most of a second, a JointTrajectory
of that size over 0.2 s to build and serialize. The trajectory topics are
therefore taken and published raw (``raw=True`` subscriptions, ``publish(bytes)``)
and converted here, between the bytes and (N, k) arrays, without a Python object
per point.

Format: an encapsulation header (``00 01 00 00``: CDR, little endian), then the
fields in declaration order; primitives aligned to their size counted from the
end of the encapsulation header; a string as uint32 length (with its NUL) and
the bytes; a sequence as uint32 count and the elements. A run of points with
the same shape has a constant stride, so after the first point (or two) the
rest are strided views; points of mixed shapes are read one by one.
"""

import struct

import numpy as np

_ENCAPSULATION = b'\x00\x01\x00\x00'       # CDR_LE, no options
_BASE = 4                                  # alignment origin: after the encapsulation
_U32 = struct.Struct('<I')
_TIME = struct.Struct('<iI')
#: Point of a MultiDOFJointTrajectory: transforms (7 doubles each: translation xyz,
#: rotation xyzw), velocities and accelerations (6 each: linear xyz, angular xyz).
_MULTI_DOF_WIDTHS = (7, 6, 6)
#: Point of a JointTrajectory: positions, velocities, accelerations, effort (4 each).
_JOINT_FIELDS = 4


class CdrError(ValueError):
    """A serialized message that does not hold what its type says (truncated, bad counts)."""


def _align(offset, size):
    return offset + (-(offset - _BASE)) % size


class _Reader:
    """Sequential reads from one serialized message."""

    def __init__(self, buffer):
        self.buf = memoryview(buffer)
        if bytes(self.buf[:2]) != _ENCAPSULATION[:2]:
            raise CdrError(f'not little-endian CDR (encapsulation {bytes(self.buf[:4]).hex()})')
        self.off = _BASE

    def u32(self):
        off = _align(self.off, 4)
        if off + 4 > len(self.buf):
            raise CdrError('message truncated')
        self.off = off + 4
        return _U32.unpack_from(self.buf, off)[0]

    def time(self):
        off = _align(self.off, 4)
        if off + 8 > len(self.buf):
            raise CdrError('message truncated')
        self.off = off + 8
        return _TIME.unpack_from(self.buf, off)

    def string(self):
        size = self.u32()
        if self.off + size > len(self.buf):
            raise CdrError('bad string in message')
        text = _text(self.buf, self.off, size)
        self.off += size
        return text

    def doubles(self, count):
        off = _align(self.off, 8)
        if off + 8 * count > len(self.buf):
            raise CdrError('message truncated')
        self.off = off + 8 * count
        return off


def _text(buf, start, size):
    """Read a CDR string's ``size`` bytes from ``start`` as rclpy does: up to the first NUL."""
    data = bytes(buf[start:start + size])
    nul = data.find(0)
    return (data if nul < 0 else data[:nul]).decode('utf-8', 'replace')


def _header(reader):
    sec, nanosec = reader.time()
    return sec, nanosec, reader.string()


def _read_point(reader, widths):
    """Offsets of one point's sequences: a list of (count, offset of its first double)."""
    seqs = []
    for width in widths:
        count = reader.u32()
        if count > len(reader.buf):
            raise CdrError('bad sequence count in message')
        seqs.append((count, reader.doubles(width * count) if count else None))
    return seqs


class MultiDOFPoints:
    """
    The points of a serialized MultiDOFJointTrajectory, as arrays.

    ``stamp`` (sec, nanosec) and ``frame_id`` of the header, ``joint_names``;
    ``counts`` (N, 3): how many transforms, velocities, accelerations each point
    has; ``values`` (N, 19): the first transform (x y z, qx qy qz qw), velocity
    and acceleration (each linear xyz, angular xyz) of each point, 0 where its
    list is empty; ``time_from_start`` (N, 2) int64: sec, nanosec.
    """

    __slots__ = ('stamp', 'frame_id', 'joint_names', 'counts', 'values', 'time_from_start')

    def __len__(self):
        return self.counts.shape[0]


def read_multi_dof_trajectory(buffer):
    """Read a serialized trajectory_msgs/MultiDOFJointTrajectory; CdrError if malformed."""
    reader = _Reader(buffer)
    out = MultiDOFPoints()
    sec, nanosec, out.frame_id = _header(reader)
    out.stamp = (sec, nanosec)
    out.joint_names = [reader.string() for _ in range(_bounded(reader.u32(), reader, 5))]
    n = _bounded(reader.u32(), reader, _MIN_POINT)
    out.counts = np.zeros((n, 3), dtype=np.int64)
    out.values = np.zeros((n, 19))
    out.time_from_start = np.zeros((n, 2), dtype=np.int64)
    start = 0
    while start < n:
        start = _read_run(reader, out, start)
    return out


#: Fewest bytes a MultiDOFJointTrajectoryPoint takes: three empty lists and the time.
_MIN_POINT = 3 * 4 + 8


def _bounded(count, reader, element_size):
    """Return a sequence's count if that many elements of ``element_size`` bytes or more fit."""
    if count * element_size > len(reader.buf) - reader.off:
        raise CdrError('bad sequence count in message (more elements than bytes)')
    return count


_COLUMNS = ((0, 7), (7, 13), (13, 19))      # values columns of the three lists


def _read_run(reader, out, k):
    """Read point k; then, if the next points repeat its shape at a fixed stride, all of them."""
    buf, n = reader.buf, len(out)
    begin = _align(reader.off, 4)
    seqs = _read_point(reader, _MULTI_DOF_WIDTHS)
    tfs = reader.time()
    _store_point(out, k, seqs, tfs, buf)
    k += 1
    if k == n:
        return k
    # With a stride that is a multiple of 8, a next point of the same shape has the same
    # padding, so the run that repeats this shape is strided.
    begin2 = _align(reader.off, 4)
    stride = begin2 - begin
    if stride % 8:
        return k                                # another phase mod 8: the next point alone
    rest = min(n - k, (len(buf) - begin2) // stride)
    if rest <= 0:
        return k
    # Offsets of each field inside the point, relative to its start.
    probe = _Reader.__new__(_Reader)
    probe.buf, probe.off = buf, begin2
    try:
        seqs2 = _read_point(probe, _MULTI_DOF_WIDTHS)
        tfs_off = _align(probe.off, 4)
    except CdrError:
        return k
    if [c for c, _ in seqs2] != [c for c, _ in seqs]:
        return k
    # Verify every count of the run at its predicted place, vectorised.
    count_offsets, run = [], rest
    probe.off = begin2
    for (count, _), width in zip(seqs2, _MULTI_DOF_WIDTHS):
        count_offsets.append(_align(probe.off, 4))
        probe.off = _align(probe.off, 4) + 4
        if count:
            probe.off = _align(probe.off, 8) + 8 * width * count
    counts = np.stack([np.ndarray((rest,), '<u4', buf, off, (stride,)) for off in count_offsets],
                      axis=1)
    same = (counts == np.array([c for c, _ in seqs2])).all(axis=1)
    if not same.all():
        run = int(np.argmin(same))              # the run stops before the first other shape
        if run == 0:
            return k
    for j, ((count, first), (lo, hi)) in enumerate(zip(seqs2, _COLUMNS)):
        out.counts[k:k + run, j] = count
        if count:
            out.values[k:k + run, lo:hi] = np.ndarray((run, hi - lo), '<f8', buf, first,
                                                      (stride, 8))
    times = np.ndarray((run, 2), '<i4', buf, tfs_off, (stride, 4))
    out.time_from_start[k:k + run, 0] = times[:, 0]
    out.time_from_start[k:k + run, 1] = times[:, 1].view('<u4')
    reader.off = begin2 + stride * run
    return k + run


def _store_point(out, k, seqs, tfs, buf):
    for j, ((count, first), (lo, hi)) in enumerate(zip(seqs, _COLUMNS)):
        out.counts[k, j] = count
        if count:
            out.values[k, lo:hi] = np.frombuffer(buf, '<f8', hi - lo, first)
    out.time_from_start[k] = tfs


_D7 = struct.Struct('<7d')
_D6 = struct.Struct('<6d')


def read_single_point(buffer):
    """
    Read a serialized MultiDOFJointTrajectory expected to hold one point, without numpy.

    Returns ``(stamp, frame_id, points, counts, values, time_from_start)``:
    ``points`` the number of points, and for the first point (if any) ``counts``
    (transforms, velocities, accelerations) and ``values``: 19 floats as in
    ``MultiDOFPoints.values`` (its first transform, velocity, acceleration; 0
    for an empty list); ``time_from_start`` (sec, nanosec). CdrError if malformed.
    """
    buf = buffer
    size = len(buf)
    try:
        if buf[0] != 0 or buf[1] != 1:
            raise CdrError(f'not little-endian CDR (encapsulation {bytes(buf[:4]).hex()})')
        sec, nanosec = _TIME.unpack_from(buf, 4)
        length = _U32.unpack_from(buf, 12)[0]
        if 16 + length > size:
            raise CdrError('bad string in message')
        frame_id = _text(buf, 16, length)
        off = 16 + length
        off += (-(off - _BASE)) % 4
        names = _U32.unpack_from(buf, off)[0]
        off += 4
        for _ in range(min(names, size)):
            off += (-(off - _BASE)) % 4
            off += 4 + _U32.unpack_from(buf, off)[0]
        off += (-(off - _BASE)) % 4
        points = _U32.unpack_from(buf, off)[0]
        off += 4
        if not points:
            return (sec, nanosec), frame_id, 0, (0, 0, 0), None, (0, 0)
        values = [0.0] * 19
        counts = []
        for lo, codec in ((0, _D7), (7, _D6), (13, _D6)):
            off += (-(off - _BASE)) % 4
            count = _U32.unpack_from(buf, off)[0]
            off += 4
            counts.append(count)
            if count:
                off += (-(off - _BASE)) % 8
                if count == 1:
                    values[lo:lo + codec.size // 8] = codec.unpack_from(buf, off)
                off += codec.size * count
        off += (-(off - _BASE)) % 4
        tfs = _TIME.unpack_from(buf, off)
        if off + 8 > size:
            raise CdrError('message truncated')
    except (struct.error, IndexError):
        raise CdrError('message truncated') from None
    return (sec, nanosec), frame_id, points, tuple(counts), values, tfs


# ------------------------------------------------------------------- writing
def _write_string(parts, offset, text):
    data = text.encode() + b'\x00'
    pad = _align(offset, 4) - offset
    parts.append(b'\x00' * pad + _U32.pack(len(data)) + data)
    return offset + pad + 4 + len(data)


def _point_layout(start):
    """(field offsets, size) of a JointTrajectory point of 4 joints starting at ``start``."""
    off, fields = start, []
    for _ in range(_JOINT_FIELDS):
        count = _align(off, 4)
        first = _align(count + 4, 8)
        fields.append((count - start, first - start))
        off = first + 8 * _JOINT_FIELDS
    tfs = _align(off, 4)
    return fields, tfs - start, tfs + 8 - start


def write_joint_trajectory(stamp, frame_id, joint_names, columns, time_from_start):
    """
    Serialize a trajectory_msgs/JointTrajectory of N points with 4 joints each.

    ``columns``: four (N, 4) arrays (positions, velocities, accelerations,
    effort); ``time_from_start`` (N, 2): sec, nanosec. Returns bytes for
    ``Publisher.publish``.
    """
    n = time_from_start.shape[0]
    parts = [_ENCAPSULATION, _TIME.pack(*stamp)]
    offset = _write_string(parts, _BASE + 8, frame_id)
    pad = _align(offset, 4) - offset
    parts.append(b'\x00' * pad + _U32.pack(len(joint_names)))
    offset += pad + 4
    for name in joint_names:
        offset = _write_string(parts, offset, name)
    pad = _align(offset, 4) - offset
    parts.append(b'\x00' * pad + _U32.pack(n))
    offset += pad + 4
    head = b''.join(parts)
    if n == 0:
        return head
    first_fields, first_tfs, first_size = _point_layout(offset)
    fields, tfs, size = _point_layout(offset + first_size)
    # The steady layout repeats (its size is a multiple of 8: the phase is kept).
    assert size % 8 == 0
    total = offset + first_size + size * (n - 1)
    out = np.zeros(total, dtype=np.uint8)
    out[:len(head)] = np.frombuffer(head, np.uint8)
    buf = out.data
    for begin, layout, tfs_at, rows in ((offset, first_fields, first_tfs, slice(0, 1)),
                                        (offset + first_size, fields, tfs, slice(1, n))):
        count = len(range(n)[rows])
        if count == 0:
            continue
        for (count_at, first), values in zip(layout, columns):
            np.ndarray((count,), '<u4', buf, begin + count_at, (size,))[:] = _JOINT_FIELDS
            np.ndarray((count, _JOINT_FIELDS), '<f8', buf, begin + first,
                       (size, 8))[:] = values[rows]
        times = np.ndarray((count, 2), '<i4', buf, begin + tfs_at, (size, 4))
        times[:, 0] = time_from_start[rows, 0]
        times[:, 1] = time_from_start[rows, 1].astype(np.uint32).view(np.int32)
    return out.tobytes()


class SinglePointWriter:
    """
    Serialized trajectory_msgs/MultiDOFJointTrajectory of one point, for a fixed frame and joint.

    The message ``setpoint/point`` takes: ``transforms[0]`` the pose,
    ``velocities[0]`` the twist, ``accelerations[0]`` the acceleration (one
    each), ``time_from_start`` 0, ``joint_names`` [``joint_name``]. Everything
    but the stamp and the 19 doubles is built once; ``write`` packs a message
    with one ``struct.pack`` (the inverse of ``read_single_point``).
    """

    __slots__ = ('size', '_pack', '_middle')

    def __init__(self, frame_id='', joint_name='platform'):
        """Build the constant part for ``frame_id`` and ``joint_name``."""
        parts = []
        offset = _write_string(parts, _BASE + 8, frame_id.split('\x00', 1)[0])
        pad = _align(offset, 4) - offset
        parts.append(b'\x00' * pad + _U32.pack(1))                    # joint_names: one
        offset = _write_string(parts, offset + pad + 4, joint_name.split('\x00', 1)[0])
        pad = _align(offset, 4) - offset
        parts.append(b'\x00' * pad + _U32.pack(1) + _U32.pack(1))     # one point, one transform
        offset += pad + 8
        pad = _align(offset, 8) - offset
        parts.append(b'\x00' * pad)
        self._middle = b''.join(parts)
        # after 7 doubles (aligned to 8): a count, 4 bytes to the next 8, 6 doubles, twice;
        # then time_from_start (0, 0)
        self._pack = struct.Struct(f'<4siI{len(self._middle)}s7dI4x6dI4x6d8x').pack
        #: Bytes of each message.
        self.size = _BASE + 8 + len(self._middle) + 8 * 19 + 2 * 8 + 8

    def write(self, stamp, pose, twist, accel):
        """
        Return the bytes of one message, for ``Publisher.publish``.

        ``stamp``: (sec, nanosec); ``pose``: 7 numbers (position xyz [m],
        orientation xyzw); ``twist``, ``accel``: 6 each (linear, angular).
        ValueError if a value does not fit its field.
        """
        try:
            return self._pack(_ENCAPSULATION, stamp[0], stamp[1], self._middle, *pose, 1, *twist,
                              1, *accel)
        except struct.error as exc:
            raise ValueError(f'MultiDOFJointTrajectory: {exc}') from None


__all__ = ['CdrError', 'MultiDOFPoints', 'read_multi_dof_trajectory', 'read_single_point',
           'SinglePointWriter', 'write_joint_trajectory']
