"""
The ``repr`` text of float arrays, made with numpy (CSV lines at full precision).

``format_rows(matrix)`` is exactly the lines ``','.join(map(repr, row))`` of
``matrix.tolist()``, each ended by a newline, at some 200 ns a value instead of the 1-2.5 us
of ``repr``: the result CSV of a 60 s x 1 kHz motion holds ~10 M values.
Values the fast path cannot decide with certainty go to ``repr`` itself
(see below); ``test/unit/test_float_text.py`` compares the two on ~100,000
hard values.
"""

from fractions import Fraction
import functools
import math

import numpy as np


def format_rows(matrix):
    """
    CSV text of a 2-D array, one line per row, values as ``repr``.

    Exactly the lines ``','.join(map(repr, row))`` of ``matrix.tolist()``,
    each ended by a newline; a float array (16 to 64 bits) is formatted with
    numpy (``shortest_text``), anything else value by value.
    """
    text = format_lines(matrix)
    return text if isinstance(text, str) else text.decode('ascii')


def format_lines(matrix):
    """Return the text of ``format_rows``: bytes (ASCII) for a float array, else a str."""
    matrix = np.asarray(matrix)
    if matrix.ndim != 2 or matrix.shape[1] == 0 or matrix.dtype.kind != 'f' \
            or matrix.dtype.itemsize > 8:
        return ''.join(','.join(map(repr, row)) + '\n' for row in matrix.tolist())
    rows = max(1, _CHUNK // matrix.shape[1])
    return b''.join(shortest_text(matrix[i:i + rows]) for i in range(0, matrix.shape[0], rows))


# repr(x) is the shortest decimal that reads back as x (of those the nearest to x, the
# even one on a tie), as 'd.ddde-XX' below 1e-4 and from 1e16 on. The decimal is found as
# in Schubfach (R. Giulietti, "The Schubfach way to render doubles", 2020): x = c 2^q with
# c of 53 bits, k = floor(log10(2^q)) (of 3/4 2^q where x is a power of 2, its spacing
# below halved), so that x 10^-k = s + f (s whole, 0 <= f < 1) has 16 or 17 digits and
# R, the reals that round to x (half a spacing either side), spans 1 to 10 units of
# 10^k. The decimal is 10 floor(s / 10) or the next multiple of 10 when exactly one of
# them lies in R (one digit shorter), else s or s + 1, whichever lies in R, the nearer
# if both. x 10^-k is computed in double-double arithmetic (Dekker's exact product, 10^-k
# as a sum of two doubles), f with an absolute error below 2^-46; a value whose decision
# is closer than _MARGIN to its threshold (an exact decimal such as 1.5 or 100.0, where
# f or a bound of R is exactly 0) is left to repr, as are non-finite, subnormal and
# extreme (|k| > 270) values; zeros are written directly.
#
# Each value's text is laid out in a 32-byte slot (four uint64 words, little-endian) as
# one run of bytes between NULs, which are dropped at the end: the 17 digits from byte 7
# with the point inserted, cut after the last significant one; before them the '0.'
# and zeros of a value below 1, and the sign; after them 'e+XX' and the separator.

_CHUNK = 16384              # values formatted at once (their arrays stay in the cache)
_MARGIN = 2.0 ** -30
_SPLIT = 134217729.0        # 2^27 + 1: Dekker's split of a double into two 26-bit halves
_KMAX = 270
_POINTS = 600               # rows of the layout table: the point after -300 .. 299 digits
_U8 = np.uint64(8)
_U32 = np.uint64(32)
_U56 = np.uint64(56)
_U64 = np.uint64(64)


def _floor_log10(a, b):
    """floor(log10(a / b)) of positive integers, exactly."""
    k = len(str(a)) - len(str(b))
    return k if (a * 10 ** -k >= b if k < 0 else a >= b * 10 ** k) else k - 1


@functools.lru_cache(maxsize=1)
def _scale_table():
    """
    Per biased exponent E (entry E; E + 2048 for a power of 2): k, and the doubles used.

    Returns k, then 10^-k = yh + yl, and the half-width of R above x and below it in
    units of 10^k: NaN where the value is left to repr.
    """
    k_t = np.zeros(4096, dtype=np.int64)
    table = np.array([[1.0], [0.0], [np.nan], [np.nan]]).repeat(4096, axis=1)
    powers = {}
    for e in range(1, 2047):
        q = e - 1075
        for power_of_2 in (0, 1):
            irregular = power_of_2 and e > 1
            num, den = (3 if irregular else 1) << max(q, 0), (4 if irregular else 1) << max(-q, 0)
            k = _floor_log10(num, den)
            if abs(k) > _KMAX:
                continue
            if k not in powers:
                y = Fraction(10) ** -k
                yh = float(y)
                powers[k] = (yh, float(y - Fraction(yh)))
            half = math.ldexp(powers[k][0], q - 1)          # 2^(q-1) 10^-k, rounded once
            entry = e + 2048 * power_of_2
            k_t[entry] = k
            table[:, entry] = powers[k] + (half, half / 2 if irregular else half)
    return (k_t,) + tuple(table)


def _shortest(x, bits):
    """
    Return (s int64, k int64, ok bool): repr(x) is s 10^k (s may end in zeros) where ok.

    ``x``: finite positive normal doubles, ``bits`` their uint64 view.
    """
    k_t, yh_t, yl_t, above_t, below_t = _scale_table()
    entry = (bits >> np.uint64(52)).astype(np.intp)
    entry += ((bits & np.uint64((1 << 52) - 1)) == 0) * 2048
    k = k_t[entry]
    yh = yh_t[entry]
    t = _SPLIT * yh
    yhh = t - (t - yh)
    yhl = yh - yhh
    t = _SPLIT * x
    xh = t - (t - x)
    xl = x - xh
    ph = x * yh                                         # x 10^-k = ph + r
    r = ((xh * yhh - ph) + xh * yhl + xl * yhh) + xl * yhl + x * yl_t[entry]
    whole = np.floor(r)
    f = r - whole
    s = ph.astype(np.int64) + whole.astype(np.int64)
    s10 = s // 10 * 10
    r10 = (s - s10).astype(np.float64)
    above = above_t[entry]
    in_s = below_t[entry] - f                           # > 0: s in R
    in_t = above - (1.0 - f)                            # s + 1 in R
    in_s10 = in_s - r10                                 # 10 floor(s / 10) in R
    in_t10 = above - ((10.0 - r10) - f)                 # 10 floor(s / 10) + 10 in R
    nearer = 0.5 - f                                    # > 0: s nearer to x than s + 1
    near = np.minimum(np.minimum(np.abs(in_s), np.abs(in_t)),
                      np.minimum(np.abs(in_s10), np.abs(in_t10)))
    ok = np.minimum(near, np.minimum(np.abs(nearer), np.minimum(f, 1.0 - f))) > _MARGIN
    a, b = in_s > 0, in_t > 0
    s += ~((a & ~b) | (~(a ^ b) & (nearer > 0)))        # s, or s + 1
    a, b = in_s10 > 0, in_t10 > 0
    s += (a ^ b) * (s10 + 10 * b - s)                   # or the multiple of 10 in R
    s[~ok] = 10 ** 16
    return s, k, ok


@functools.lru_cache(maxsize=1)
def _text_table():
    """
    Return the lookup tables of the layout.

    ``digits4``: the 4 characters of 0000..9999 (bytes 0..3) and their trailing zeros
    (byte 4; 4 for 0000); ``ends``: per number of body bytes (digits and point: 0..18),
    the masks of those bytes in words 1, 2 and 3; then per point (entry point + 300:
    the point after that many digits) the masks of the digits before and after the
    point in words 1, 2 (and 3), the constant bytes ('0.000', the point) of words 0..2,
    the sign's byte, the exponent's text ('e+XX', from byte 0), the bits of the latter,
    whether a point follows the first digit when more digits do, and the least number
    of body bytes.
    """
    text4 = [f'{i:04d}' for i in range(10000)]
    digits4 = np.array([int.from_bytes(t.encode(), 'little') | (4 - len(t.rstrip('0'))) << 32
                        for t in text4], dtype=np.uint64)
    ends = np.array([[(1 << 8 * min(max(end - start, 0), 8)) - 1 for end in range(19)]
                     for start in (1, 9, 17)], dtype=np.uint64)
    slot = np.zeros((5, _POINTS, 32), dtype=np.uint8)
    ints = np.zeros((3, _POINTS), dtype=np.int64)
    j = np.arange(18)
    for i in range(_POINTS):
        point = i - 300
        fixed = -4 < point <= 16
        dot = point if fixed and point >= 1 else (17 if fixed else 1)
        slot[0, i, 7:25] = (j < dot) * 0xFF
        slot[1, i, 7:25] = (j > dot) * 0xFF
        if dot < 17:
            slot[2, i, 7 + dot] = ord('.')
        prefix = b'0.' + b'0' * -point if fixed and point <= 0 else b''
        slot[2, i, 7 - len(prefix):7] = np.frombuffer(prefix, dtype=np.uint8)
        slot[3, i, 6 - len(prefix)] = ord('-')
        tail = b'' if fixed else f'e{point - 1:+03d}'.encode()
        slot[4, i, :len(tail)] = np.frombuffer(tail, dtype=np.uint8)
        ints[:, i] = 8 * len(tail), dot < 17, point + 2 if fixed and point >= 1 else 1
    w = slot.view('<u8')
    words = (w[0, :, 1], w[0, :, 2], w[1, :, 1], w[1, :, 2], w[1, :, 3], w[2, :, 0],
             w[2, :, 1], w[2, :, 2], w[3, :, 0], w[4, :, 0], ints[0].astype(np.uint64))
    return (digits4, tuple(ends)) + tuple(np.ascontiguousarray(a) for a in words) \
        + (ints[1], ints[2])


def _words(s, k, negative, sep):
    """Return the slot words 0..3 of the decimals s 10^k (signs, separator characters)."""
    digits4, (end1, end2, end3), *per_point = _text_table()
    big = s >= 10 ** 16
    nd = 16 + big + (s >= 10 ** 17)                     # digits of s: 16 to 18
    s = s * (10 - 9 * big)                              # 17 digits, or 10^17 (= 10 ...)
    first = s // 10 ** 16
    s -= first * 10 ** 16
    first -= 9 * (first == 10)
    hi = s // 100000000
    lo = (s - hi * 100000000).astype(np.uint32)
    hi = hi.astype(np.uint32)
    q0 = hi // np.uint32(10000)
    q2 = lo // np.uint32(10000)
    e0 = digits4[q0.astype(np.intp)]
    e1 = digits4[(hi - q0 * np.uint32(10000)).astype(np.intp)]
    e2 = digits4[q2.astype(np.intp)]
    e3 = digits4[(lo - q2 * np.uint32(10000)).astype(np.intp)]
    z0, z1, z2, z3 = ((e >> _U32).astype(np.intp) for e in (e0, e1, e2, e3))
    n = 17 - (z3 + (z3 == 4) * (z2 + (z2 == 4) * (z1 + (z1 == 4) * z0)))   # significant
    point = k + nd + 300
    m1a, m1b, m2a, m2b, m2c, c0, c1, c2, minus, tail, tail_bits, dotted, least = (
        a[point] for a in per_point)
    end = np.maximum(n + dotted * (n > 1), least)      # bytes of the digits and point
    lead = (first + ord('0')).astype(np.uint64)         # digit 0, byte 7
    b1 = (e0 & np.uint64(0xFFFFFFFF)) | (e1 << _U32)    # digits 1..8, bytes 8..15
    b2 = (e2 & np.uint64(0xFFFFFFFF)) | (e3 << _U32)    # digits 9..16, bytes 16..23
    w0 = (lead << _U56) | c0 | (minus & (np.uint64(0) - negative))
    w1 = ((b1 & m1a) | (((b1 << _U8) | lead) & m2a) | c1) & end1[end]
    w2 = ((b2 & m1b) | (((b2 << _U8) | (b1 >> _U56)) & m2b) | c2) & end2[end]
    w3 = (b2 >> _U56) & m2c & end3[end]
    # the exponent and the separator right after the last digit: byte 7 + end
    tail |= sep << tail_bits
    at = end + 7
    shift = ((at & 7) * 8).astype(np.uint64)
    low, high = tail << shift, tail >> (_U64 - shift)
    word = at >> 3
    w1 |= low * (word == 1)
    w2 |= low * (word == 2) | high * (word == 1)
    w3 |= low * (word == 3) | high * (word == 2)
    return w0, w1, w2, w3


def shortest_text(matrix):
    """
    Return the CSV lines of a 2-D float array (values as ``repr``, ``','``-separated) as bytes.

    As ``format_rows``; best called with blocks of some ten thousand values.
    """
    v = np.ascontiguousarray(matrix, dtype=np.float64).ravel()
    cols = matrix.shape[1]
    bits = v.view(np.uint64)
    negative = bits >> np.uint64(63)
    bits = bits & np.uint64((1 << 63) - 1)
    sep = np.full(v.size, ord(','), dtype=np.uint64)
    sep[cols - 1::cols] = ord('\n')
    slots = np.zeros((v.size, 4), dtype=np.uint64)      # word i of value j: slots[j, i]
    regular = (bits >= np.uint64(1 << 52)) & (bits < np.uint64(0x7FF << 52))
    idx = np.flatnonzero(regular)
    with np.errstate(all='ignore'):     # extreme values overflow: they fail the check
        s, k, ok = _shortest(np.abs(v[idx]), bits[idx])
    for i, word in enumerate(_words(s, k, negative[idx], sep[idx])):
        slots[:, i][idx] = word
    zero = np.flatnonzero(bits == 0)                    # '0.0' at bytes 7..9, '-' at 6
    slots[:, 0][zero] = np.uint64(ord('0') << 56) | (negative[zero] * np.uint64(ord('-') << 48))
    slots[:, 1][zero] = np.uint64(ord('.') | ord('0') << 8) | (sep[zero] << np.uint64(16))
    regular[idx[~ok]] = False
    regular[zero] = True
    if not regular.all():
        left = np.flatnonzero(~regular)
        text = [repr(x) + (',' if i % cols < cols - 1 else '\n')
                for x, i in zip(v[left].tolist(), left.tolist())]
        slots[left] = np.array(text, dtype='S32').view('<u8').reshape(left.size, 4)
    flat = slots.view(np.uint8).ravel()
    return flat[flat != 0].tobytes()


__all__ = ['format_lines', 'format_rows', 'shortest_text']
