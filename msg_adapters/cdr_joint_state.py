"""
sensor_msgs/JointState as serialized CDR, read and written with struct.

rclpy builds a JointState of Python objects (a header, a list of names,
three arrays) to take one, and converts one field by field to publish it.
plant_node takes ``actuator/command`` raw (``raw=True``: bytes) and reads
it here (``JointStateCommands``; demo_setpoints only the stamps of its
answers: ``JointStateStamps``); dynamics_node's commands and plant_node's
joint states are published as bytes (``Publisher.publish(bytes)``) written
here by one ``struct.pack`` (``JointStateWriter``).

JointState (XCDR1, little endian; alignment counted from the end of the
4-byte encapsulation header ``00 01`` + 2 option bytes): header.stamp sec
(int32) at 4, nanosec (uint32) at 8; header.frame_id (a string: uint32
length with its NUL, then the bytes) at 12; ``name``: a uint32 count
aligned to 4, then the strings, each aligned to 4; ``position``,
``velocity``, ``effort``: each a uint32 count aligned to 4 and, when not
empty, the doubles aligned to 8.

``read_joint_state`` accepts exactly what rclpy's ``deserialize_message``
accepts (with the encapsulation CDR_LE) and gives the same values bit for
bit: bytes after the message are ignored; a string ends at its first NUL (a
length of 0 is ''); invalid UTF-8 is replaced (U+FFFD). Bytes that are no
JointState (too short for a field, a count or a string running past the
end) raise ``CdrError`` (a ValueError) naming the field; nothing past the
buffer is read, and a count is checked against the bytes left before
anything is built. Like ``cdr_setpoint``'s readers (unlike rclpy) it also
refuses another encapsulation than CDR_LE.

The writer's bytes equal ``serialize_message``'s on every byte but the
alignment padding, which Fast CDR leaves uninitialised (it differs from one
call to the next) and is zero here.
"""

import struct
from types import SimpleNamespace

import numpy as np
from upspru_dynamics.core.units import NS_PER_S

from upspru_dynamics.logic.plant_server import Command

from .cdr import CdrError
from .joint_state import command_values

_ENCAPSULATION = b'\x00\x01\x00\x00'            # CDR_LE, no options
_HEADER = struct.Struct('<iII')                 # stamp sec, nanosec, frame_id length (at 4)
_STAMP = struct.Struct('<iI')
_HEADER_END = 16                                # where frame_id's bytes start
_U32 = struct.Struct('<I')
_DOUBLES = {n: struct.Struct(f'<{n}d') for n in range(9)}
_ACTUATORS = 4
_FIELDS = ('position', 'velocity', 'effort')


def _text(raw):
    """Return a CDR string's text as rclpy gives it: up to the first NUL, bad UTF-8 replaced."""
    nul = raw.find(0)
    return (raw if nul < 0 else raw[:nul]).decode('utf-8', 'replace')


def _truncated(field, size, what, off):
    return CdrError(f'JointState: {field}: message truncated ({size} bytes, {what} at {off})')


def read_joint_state(buffer):
    """
    Read a serialized sensor_msgs/JointState.

    Returns ``(stamp_ns, (sec, nanosec), frame_id, names, position,
    velocity, effort)``: ``stamp_ns`` as ``setpoint.stamp_ns`` of
    header.stamp, ``names`` a list of str, the arrays tuples of floats (as
    rclpy's ``msg.name``, ``msg.position``, ...). CdrError (a ValueError)
    naming the field if the bytes are no JointState.
    """
    if type(buffer) is not bytes:
        buffer = bytes(buffer)
    return parse(buffer)


def parse(buffer, payloads=None):
    """Return read_joint_state's tuple of ``buffer`` (bytes); ``payloads``: see _skeleton."""
    size = len(buffer)
    if size < _HEADER_END:
        raise CdrError(f'JointState: header: {size} bytes, too short for a header '
                       f'({_HEADER_END} at least)')
    if buffer[0] or buffer[1] != 1:
        raise CdrError(f'JointState: not little-endian CDR (encapsulation {buffer[:4].hex()})')
    sec, nanosec, length = _HEADER.unpack_from(buffer, 4)
    off = _HEADER_END + length
    if off > size:
        raise CdrError(f'JointState: header.frame_id: string of {length} bytes runs past the '
                       f'end of the {size}-byte message')
    frame_id = _text(buffer[_HEADER_END:off]) if length else ''
    off += -off % 4
    if off + 4 > size:
        raise _truncated('name', size, 'the count', off)
    unpack = _U32.unpack_from
    count = unpack(buffer, off)[0]
    off += 4
    if count > (size - off) // 4:               # each string takes 4 bytes at least
        raise CdrError(f'JointState: name: {count} strings cannot fit in the {size - off} '
                       'bytes left')
    names = []
    for k in range(count):
        off += -off % 4
        if off + 4 > size:
            raise _truncated(f'name[{k}]', size, 'the length', off)
        length = unpack(buffer, off)[0]
        off += 4
        end = off + length
        if end > size:
            raise CdrError(f'JointState: name[{k}]: string of {length} bytes runs past the end '
                           f'of the {size}-byte message')
        names.append(_text(buffer[off:end]) if length else '')
        off = end
    arrays = []
    for field in _FIELDS:
        off += -off % 4
        if off + 4 > size:
            raise _truncated(field, size, 'the count', off)
        count = unpack(buffer, off)[0]
        off += 4
        if not count:
            arrays.append(())
            continue
        off += (4 - off) % 8                    # doubles: aligned to 8 after the encapsulation
        end = off + 8 * count
        if end > size:
            raise CdrError(f'JointState: {field}: {count} values run past the end of the '
                           f'{size}-byte message')
        codec = _DOUBLES.get(count) or struct.Struct(f'<{count}d')
        arrays.append(codec.unpack_from(buffer, off))
        if payloads is not None:
            payloads.append((off, end))
        off = end
    if payloads is not None:
        payloads.append((off, off))             # the end of the message
    return (sec * NS_PER_S + nanosec, (sec, nanosec), frame_id, names, *arrays)


def _skeleton(payloads):
    """(start, stop) of every byte the parse read but the stamp's and the doubles'."""
    ranges, start = [(0, 4)], 12
    for lo, hi in payloads:
        ranges.append((start, lo))
        start = hi
    return tuple(ranges)


class JointStateStamps:
    """
    The header stamps [ns] of serialized JointStates, refused as ``read_joint_state`` refuses.

    For demo_setpoints' answers (only their stamps count). A message of the
    size and the structure of one read before (the same bytes everywhere
    but in the stamp and the values: encapsulation, frame_id, counts,
    names, padding) parses as that one did: its stamp is read at once. Any
    other is read by ``read_joint_state`` (CdrError) and its structure
    remembered for its size (the latest one; ``MAX_LAYOUTS`` sizes at most).
    """

    MAX_LAYOUTS = 16
    __slots__ = ('_layouts',)

    def __init__(self):
        """Start with no structure known."""
        self._layouts = {}                      # size -> (byte ranges, their bytes)

    @property
    def remembered(self):
        """Count the message structures known now (``MAX_LAYOUTS`` at most)."""
        return len(self._layouts)

    def read(self, buffer):
        """Return the stamp [ns] of a serialized JointState; CdrError if it is none."""
        if type(buffer) is not bytes:
            buffer = bytes(buffer)
        layout = self._layouts.get(len(buffer))
        if layout is not None and b''.join([buffer[a:b] for a, b in layout[0]]) == layout[1]:
            sec, nanosec = _STAMP.unpack_from(buffer, 4)
            return sec * NS_PER_S + nanosec
        payloads = []
        stamp_ns = parse(buffer, payloads)[0]
        if len(buffer) in self._layouts or len(self._layouts) < self.MAX_LAYOUTS:
            ranges = _skeleton(payloads)
            self._layouts[len(buffer)] = (ranges, b''.join([buffer[a:b] for a, b in ranges]))
        return stamp_ns


class JointStateCommands:
    """
    Serialized JointState commands by name, into the order of fixed ``joint_names``.

    ``read(buffer)`` gives what ``joint_state.command_values`` gives for the
    message rclpy would deserialize (a ``Command``, or ValueError); a
    command naming ``joint_names`` in order with four values in every array
    (what dynamics_node sends) is read by one ``struct.unpack``, any other
    through ``read_joint_state`` and ``command_values`` itself.
    """

    __slots__ = ('joint_names', '_names', '_layouts')

    def __init__(self, joint_names):
        """Prepare for ``joint_names`` (a sequence of str)."""
        self.joint_names = tuple(joint_names)
        self._layouts = {}                      # frame_id length -> (Struct, constants)
        try:
            names = [name.encode() for name in self.joint_names]
        except UnicodeEncodeError:              # never in a message: the general path
            names = None
        if names is not None and any(b'\x00' in name for name in names):
            names = None                        # rclpy would cut it: the general path
        self._names = names

    def _layout(self, frame_length):
        """(Struct, constants) of the expected command after a frame_id of that length."""
        names = self._names
        fmt = ['<4xiII', f'{frame_length}x']
        off = _HEADER_END + frame_length
        constants = [frame_length]

        def skip_to(align):
            nonlocal off
            pad = -(off - 4) % align
            if pad:
                fmt.append(f'{pad}x')
            off += pad

        skip_to(4)
        fmt.append('I')
        off += 4
        constants.append(len(names))
        for name in names:
            skip_to(4)
            fmt.append(f'I{len(name) + 1}s')
            off += 4 + len(name) + 1
            constants += [len(name) + 1, name + b'\x00']
        for _ in _FIELDS:
            skip_to(4)
            fmt.append('I')
            off += 4
            skip_to(8)
            fmt.append(f'{_ACTUATORS}d')
            off += 8 * _ACTUATORS
        layout = (struct.Struct(''.join(fmt)), tuple(constants))
        if len(self._layouts) < 64:
            self._layouts[frame_length] = layout
        return layout

    def read(self, buffer):
        """
        Read one command: a ``logic.plant_server.Command``, or ValueError saying why not.

        Its ``q``, ``qd``, ``effort``: lists of floats in ``joint_names`` order
        (empty velocity or effort arrays: zeros). ValueError when the names or
        array lengths do not fit (``command_values``' words), CdrError (a
        ValueError) when the bytes are no JointState.
        """
        if type(buffer) is not bytes:
            buffer = bytes(buffer)
        if (self._names is not None and len(self._names) == _ACTUATORS
                and len(buffer) >= _HEADER_END and buffer[0] == 0 and buffer[1] == 1):
            frame_length = _U32.unpack_from(buffer, 12)[0]
            layout = self._layouts.get(frame_length)
            if layout is None and frame_length <= len(buffer):
                layout = self._layout(frame_length)
            if layout is not None and len(buffer) >= layout[0].size:
                v = layout[0].unpack_from(buffer)
                if v[2:12] == layout[1] and v[12] == v[17] == v[22] == _ACTUATORS:
                    sec, nanosec = v[0], v[1]
                    return Command(sec * NS_PER_S + nanosec, (sec, nanosec), list(v[13:17]),
                                   list(v[18:22]), list(v[23:27]))
        _, stamp, _, names, position, velocity, effort = read_joint_state(buffer)
        msg = SimpleNamespace(header=SimpleNamespace(stamp=SimpleNamespace(
            sec=stamp[0], nanosec=stamp[1])), name=names, position=position,
            velocity=velocity, effort=effort)
        return command_values(msg, self.joint_names)


# ------------------------------------------------------------------ writing
def _cdr_string(text, offset):
    """(bytes, new offset) of a CDR string at ``offset``: padding to 4, length, UTF-8, NUL."""
    data = text.encode().split(b'\x00', 1)[0] + b'\x00'     # rclpy keeps up to a NUL
    pad = (4 - offset) % 4
    return b'\x00' * pad + struct.pack('<I', len(data)) + data, offset + pad + 4 + len(data)


def _four(values):
    """Four floats of a (4,) array or sequence, or a scalar broadcast (as fill_joint_state)."""
    if type(values) is np.ndarray:
        return values.tolist()
    if isinstance(values, (int, float)):
        value = float(values)
        return value, value, value, value
    return values


class JointStateWriter:
    """
    Serialized sensor_msgs/JointState commands for fixed joint names and frame_id.

    Everything but the stamp and the 12 doubles is built once; ``write``
    packs the message with one ``struct.pack``. Its bytes deserialize to the
    JointState that ``command.fill_joint_state`` fills (from
    ``new_joint_state(names)``, header.frame_id ``frame_id``).
    """

    __slots__ = ('_pack', '_middle', 'size')

    def __init__(self, names, frame_id=''):
        """Build the constant part for ``names`` (any number) and ``frame_id``."""
        middle, off = _cdr_string(frame_id, 12)
        names = list(names)
        parts = [middle, b'\x00' * ((4 - off) % 4) + struct.pack('<I', len(names))]
        off += (4 - off) % 4 + 4
        for name in names:
            data, off = _cdr_string(name, off)
            parts.append(data)
        # position: count (aligned to 4), then its doubles aligned to 8.
        count_at = off + (4 - off) % 4
        first = count_at + 4 + (4 - (count_at + 4)) % 8
        parts.append(b'\x00' * (count_at - off) + struct.pack('<I', _ACTUATORS) +
                     b'\x00' * (first - count_at - 4))
        self._middle = b''.join(parts)
        # After the 4 positions (32 bytes) each next count is at an offset = 0 mod 8 and
        # its doubles 8 bytes later: the same 4-byte gap twice.
        self._pack = struct.Struct(f'<4siI{len(self._middle)}s4dI4x4dI4x4d').pack
        #: Bytes of each message.
        self.size = first + 3 * 8 * _ACTUATORS + 2 * 8

    def write(self, stamp, position, velocity, effort):
        """
        Return the bytes of one command, for ``Publisher.publish``.

        ``stamp``: (sec, nanosec), or an object with ``sec`` and ``nanosec``
        (builtin_interfaces/Time); ``position``, ``velocity``, ``effort``: (4,)
        arrays or sequences, or scalars to broadcast. ValueError if a value
        does not fit its field (a stamp out of int32 / uint32, not 4 values).
        """
        sec, nanosec = stamp if type(stamp) is tuple else (stamp.sec, stamp.nanosec)
        try:
            return self._pack(_ENCAPSULATION, sec, nanosec, self._middle, *_four(position),
                              _ACTUATORS, *_four(velocity), _ACTUATORS, *_four(effort))
        except struct.error as exc:
            raise ValueError(f'JointState command: {exc}') from None


__all__ = ['CdrError', 'JointStateCommands', 'JointStateStamps', 'JointStateWriter',
           'read_joint_state']
