"""
Float bit patterns no arithmetic should touch, for codec tests that must pass them bit for bit.

``HOSTILE_BITS``: signalling and quiet NaNs with payloads, both infinities,
-0.0, denormals, the smallest normal and the largest finite double, as
uint64 patterns; ``HOSTILE``: the same as Python floats.
"""

import struct

HOSTILE_BITS = [
    0x7ff0000000000001,         # signalling NaN, payload 1
    0x7ff4000000000000,         # signalling NaN
    0x7ff8000000000000,         # quiet NaN
    0x7ff8dead0000beef,         # quiet NaN with a payload
    0xfff8000000000001,         # negative NaN with a payload
    0x7ff0000000000000,         # +inf
    0xfff0000000000000,         # -inf
    0x8000000000000000,         # -0.0
    0x0000000000000001,         # smallest denormal
    0x800fffffffffffff,         # largest negative denormal
    0x0010000000000000,         # smallest normal
    0x7fefffffffffffff,         # largest finite
]
HOSTILE = [struct.unpack('<d', struct.pack('<Q', b))[0] for b in HOSTILE_BITS]
