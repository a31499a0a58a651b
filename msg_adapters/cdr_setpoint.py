"""
The stamped setpoint messages as serialized CDR, read and written with struct.

That is PoseStamped, TwistStamped, AccelStamped and WrenchStamped. rclpy
builds six nested Python objects to take one, and converts one field by
field to publish it. dynamics_node takes the setpoint topics raw
(``raw=True`` subscriptions deliver bytes) and reads them here; demo_setpoints
publishes its setpoints as bytes (``Publisher.publish(bytes)``) written here
by one ``struct.pack`` each (``SetpointWriter``), plant_node its ground-truth
pose (``PoseStampedWriter``).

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

The writers' bytes equal ``serialize_message``'s on every byte but the
alignment padding, which Fast CDR leaves uninitialised and is zero here.
"""

import struct

from upspru_dynamics.core.state import Column
from upspru_dynamics.core.units import NS_PER_S

from .cdr import CdrError

#: Encapsulation id (2 bytes), options (2), header.stamp sec, nanosec, frame_id length.
_PREFIX = struct.Struct('<BBxxiII')
_PREFIX_SIZE = _PREFIX.size                 # 16: where frame_id's bytes start
_ENCAPSULATION = b'\x00\x01\x00\x00'        # CDR_LE, no options
_U32 = struct.Struct('<I')
_POSE7 = struct.Struct('<7d')
_PAIR6 = struct.Struct('<6d')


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


# ------------------------------------------------------------------ writers
class StampedWriter:
    """
    Serialized messages of a std_msgs/Header and ``count`` doubles, for a fixed frame_id.

    That is PoseStamped (7: position x y z, orientation x y z w),
    TwistStamped, AccelStamped, WrenchStamped (6: linear / force x y z,
    angular / torque x y z). Everything but the stamp and the doubles is
    built once; ``write`` packs a message with one ``struct.pack``.
    """

    __slots__ = ('kind', 'count', 'size', '_pack', '_middle')

    def __init__(self, kind, count, frame_id=''):
        """Build the constant part of a ``kind`` message (a name for errors) for ``frame_id``."""
        data = frame_id.encode().split(b'\x00', 1)[0] + b'\x00'     # rclpy keeps up to a NUL
        off = _PREFIX_SIZE + len(data)
        pad = (4 - off) % 8                     # doubles: aligned to 8 after the encapsulation
        self._middle = _U32.pack(len(data)) + data + b'\x00' * pad
        self.kind, self.count = kind, int(count)
        self._pack = struct.Struct(f'<4siI{len(self._middle)}s{self.count}d').pack
        #: Bytes of each message.
        self.size = off + pad + 8 * self.count

    def write(self, stamp, values):
        """
        Return the bytes of one message, for ``Publisher.publish``.

        ``stamp``: (sec, nanosec), or an object with ``sec`` and ``nanosec``
        (builtin_interfaces/Time); ``values``: ``count`` numbers. ValueError
        if a value does not fit its field (a stamp out of int32 / uint32, not
        ``count`` numbers).
        """
        sec, nanosec = stamp if type(stamp) is tuple else (stamp.sec, stamp.nanosec)
        try:
            return self._pack(_ENCAPSULATION, sec, nanosec, self._middle, *values)
        except struct.error as exc:
            raise ValueError(f'{self.kind}: {exc}') from None


class PoseStampedWriter(StampedWriter):
    """Serialized geometry_msgs/PoseStamped (values: position x y z, orientation x y z w)."""

    __slots__ = ()

    def __init__(self, frame_id=''):
        """Build the constant part for ``frame_id``."""
        super().__init__('PoseStamped', 7, frame_id)

    def write_platform(self, stamp, z, quat):
        """Return the bytes of the platform pose: position (0, 0, z) [m], orientation quat."""
        return self.write(stamp, (0.0, 0.0, z, *quat))


class SetpointWriter:
    """
    Serialized PoseStamped, TwistStamped and AccelStamped of one state row, one stamp.

    ``write(stamp, row)`` returns the three messages (bytes) that
    ``setpoint.fill_setpoint`` fills from ``row`` (its pose, twist and accel
    columns), with header.stamp ``stamp`` and header.frame_id ``frame_id``.
    """

    __slots__ = ('pose', 'twist', 'accel')

    def __init__(self, frame_id=''):
        """Build the three writers for ``frame_id``."""
        self.pose = PoseStampedWriter(frame_id)
        self.twist = StampedWriter('TwistStamped', 6, frame_id)
        self.accel = StampedWriter('AccelStamped', 6, frame_id)

    def write(self, stamp, row):
        """Return (pose, twist, accel) bytes of ``row`` (a state row, 19 columns at least)."""
        if type(stamp) is not tuple:
            stamp = (stamp.sec, stamp.nanosec)
        return (self.pose.write(stamp, row[Column.POSE]),
                self.twist.write(stamp, row[Column.TWIST]),
                self.accel.write(stamp, row[Column.ACCEL]))


__all__ = ['CdrError', 'PoseStampedWriter', 'read_accel_stamped', 'read_pose_stamped',
           'read_twist_stamped', 'read_wrench_stamped', 'SetpointWriter', 'StampedWriter']
