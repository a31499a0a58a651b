"""
Setpoint messages and the command as serialized CDR, read and written with struct.

rclpy builds six nested Python objects to take a PoseStamped, TwistStamped or
AccelStamped, and converts a JointState field by field to publish it. The
setpoint topics can be taken raw (``raw=True`` subscriptions deliver bytes)
and read here straight into the values of a state row; the command can be
published as bytes (``Publisher.publish(bytes)``) written here by one
``struct.pack``.

Layout (XCDR1, little endian, alignment counted from the end of the
4-byte encapsulation header): ``00 01`` + 2 option bytes; header.stamp
sec (int32) at 4, nanosec (uint32) at 8; header.frame_id as uint32 length
at 12 (with its NUL) and the bytes from 16; then the doubles of the payload
aligned to 8: 7 for a pose (position x y z, orientation x y z w), 6 for a
twist, accel or wrench (linear / force x y z, angular / torque x y z).

The readers accept exactly what rclpy's ``deserialize_message`` accepts
(with the encapsulation CDR_LE) and give the same values bit for bit: bytes
after the payload are ignored (DDS pads a payload to 4 bytes); a frame_id
ends at its first NUL (a length of 0 is ''); invalid UTF-8 is replaced
(U+FFFD). A buffer too short for its header, its frame_id or its payload
raises ``CdrError`` (a ValueError) saying which; nothing past the buffer is
read. Unlike rclpy they also refuse another encapsulation (rclpy reads
PL_CDR and XCDR2 ids as if they were CDR_LE; no ROS 2 publisher of these
types sends them).

The writer's bytes equal ``serialize_message``'s on every byte but the
alignment padding, which Fast CDR leaves uninitialised (it differs from one
call to the next) and is zero here.
"""

import struct

import numpy as np
from upspru_dynamics.core.state import Column
from upspru_dynamics.core.units import NS_PER_S

from .cdr import CdrError

#: Encapsulation id (2 bytes), options (2), header.stamp sec, nanosec, frame_id length.
_PREFIX = struct.Struct('<BBxxiII')
_PREFIX_SIZE = _PREFIX.size                 # 16: where frame_id's bytes start
_POSE7 = struct.Struct('<7d')
_PAIR6 = struct.Struct('<6d')
_SETPOINT = slice(Column.POSE.start, Column.ACCEL.stop)
_POSE, _TWIST, _ACCEL, _WRENCH = Column.POSE, Column.TWIST, Column.ACCEL, Column.WRENCH
if not (_POSE.stop == _TWIST.start and _TWIST.stop == _ACCEL.start):
    raise ImportError('setpoint_values_into needs pose, twist and accel in adjacent columns')


def _read(buffer, codec, kind):
    """(stamp_ns, (sec, nanosec), frame_id, values) of a serialized ``kind``; CdrError."""
    if type(buffer) is not bytes:
        buffer = bytes(buffer)
    size = len(buffer)
    if size < _PREFIX_SIZE:
        raise CdrError(f'{kind}: {size} bytes, too short for a header ({_PREFIX_SIZE} at least)')
    e0, e1, sec, nanosec, length = _PREFIX.unpack_from(buffer)
    if e0 or e1 != 1:
        raise CdrError(f'{kind}: not little-endian CDR (encapsulation {buffer[:4].hex()})')
    end = _PREFIX_SIZE + length
    if end > size:
        raise CdrError(f'{kind}: frame_id of {length} bytes runs past the end of the '
                       f'{size}-byte message')
    if length:
        nul = buffer.find(0, _PREFIX_SIZE, end)
        frame_id = buffer[_PREFIX_SIZE:end if nul < 0 else nul].decode('utf-8', 'replace')
    else:
        frame_id = ''
    off = end + (4 - end) % 8               # doubles: aligned to 8 after the encapsulation
    if off + codec.size > size:
        raise CdrError(f'{kind}: message truncated ({size} bytes, {off + codec.size} needed)')
    return sec * NS_PER_S + nanosec, (sec, nanosec), frame_id, codec.unpack_from(buffer, off)


def read_pose_stamped(buffer):
    """
    Read a serialized geometry_msgs/PoseStamped.

    Returns ``(stamp_ns, (sec, nanosec), frame_id, values)``: ``stamp_ns`` as
    ``setpoint.stamp_ns`` of its header.stamp, ``values`` 7 floats in the
    order of ``Column.POSE`` (position x y z, orientation x y z w). CdrError
    (a ValueError) if the bytes are no PoseStamped.
    """
    return _read(buffer, _POSE7, 'PoseStamped')


def read_twist_stamped(buffer):
    """Read a serialized TwistStamped: as ``read_pose_stamped``, values of Column.TWIST (6)."""
    return _read(buffer, _PAIR6, 'TwistStamped')


def read_accel_stamped(buffer):
    """Read a serialized AccelStamped: as ``read_pose_stamped``, values of Column.ACCEL (6)."""
    return _read(buffer, _PAIR6, 'AccelStamped')


def read_wrench_stamped(buffer):
    """Read a serialized WrenchStamped: as ``read_pose_stamped``, values of Column.WRENCH (6)."""
    return _read(buffer, _PAIR6, 'WrenchStamped')


def setpoint_values_into(pose, twist, accel, data):
    """
    Write the values of a pose, twist and accel (from the readers) into ``data``; None: 0.

    Writes what ``setpoint.setpoint_into`` writes from the deserialized messages.
    """
    if twist is None or accel is None:
        data[_POSE] = pose
        data[_TWIST] = 0.0 if twist is None else twist
        data[_ACCEL] = 0.0 if accel is None else accel
        return
    data[_SETPOINT] = pose + twist + accel


def read_wrench_into(buffer, data):
    """
    Read a serialized WrenchStamped into ``data`` (as ``setpoint.wrench_into``).

    Returns ``(stamp_ns, (sec, nanosec), frame_id)``; CdrError (``data``
    untouched) if the bytes are no WrenchStamped.
    """
    stamp_ns, stamp, frame_id, values = _read(buffer, _PAIR6, 'WrenchStamped')
    data[_WRENCH] = values
    return stamp_ns, stamp, frame_id


# ------------------------------------------------------------------ the command
_ENCAPSULATION = b'\x00\x01\x00\x00'
_ACTUATORS = 4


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
        if type(stamp) is tuple:
            sec, nanosec = stamp
        else:
            sec, nanosec = stamp.sec, stamp.nanosec
        try:
            return self._pack(_ENCAPSULATION, sec, nanosec, self._middle, *_four(position),
                              _ACTUATORS, *_four(velocity), _ACTUATORS, *_four(effort))
        except struct.error as exc:
            raise ValueError(f'JointState command: {exc}') from None


__all__ = ['CdrError', 'JointStateWriter', 'read_accel_stamped', 'read_pose_stamped',
           'read_twist_stamped', 'read_wrench_into', 'read_wrench_stamped',
           'setpoint_values_into']
