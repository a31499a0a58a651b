"""
The vectorised ``repr`` of float arrays (``analysis.float_text``) against ``repr`` itself.

Every value kind the fast path decides or hands to ``repr``: random bit
patterns over every exponent, powers of ten and two and their neighbours,
exact decimals, subnormals, zeros of both signs, non-finite values, float32,
integers (value by value), and the edges of the exponent notation.
"""

import numpy as np
from upspru_dynamics.analysis.float_text import format_lines, format_rows


def test_the_vectorised_repr_is_repr_on_hard_values():
    """``format_rows`` equals ``','.join(map(repr, row))`` line by line, bit for bit."""
    rng = np.random.default_rng(7)
    tens = 10.0 ** np.arange(-325, 309)
    twos = np.ldexp(1.0, np.arange(-1074, 1024))
    hard = np.concatenate([
        rng.integers(0, 2 ** 64, 40000, dtype=np.uint64).view(np.float64),   # every exponent
        rng.standard_normal(20000) * 10.0 ** rng.integers(-60, 60, 20000),
        np.round(rng.random(5000) * 1e6) / 10.0 ** rng.integers(0, 20, 5000),  # exact decimals
        tens, np.nextafter(tens, 0), np.nextafter(tens, np.inf), twos, np.nextafter(twos, 0),
        np.nextafter(twos, np.inf), 3 * twos[:-1],
        [0.0, -0.0, np.nan, -np.nan, np.inf, -np.inf, 5e-324, 1e-5, 1e-4, 9.999999999999999e-05,
         1e16, 9999999999999998.0, 2.0 ** 50 + 0.25, 1e23, 0.1 + 0.2, 123456789.0, -1.5e-7]])
    hard = hard[: hard.size // 7 * 7]
    for matrix in (hard.reshape(-1, 7), hard.reshape(1, -1), hard.reshape(-1, 1)[:3000],
                   hard[:7000].reshape(-1, 7).astype(np.float32), np.arange(12).reshape(3, 4)):
        expected = ''.join(','.join(map(repr, row)) + '\n' for row in matrix.tolist())
        assert format_rows(matrix) == expected


def test_a_float_array_gives_ascii_bytes_anything_else_text():
    assert format_lines(np.array([[1.5, -0.0]])) == b'1.5,-0.0\n'
    assert format_lines(np.array([[1, 2]])) == '1,2\n'
    assert format_rows(np.zeros((0, 3))) == ''
