"""
3-vectors as tuples of components; a component is a float or an (N,) array.

The core's formulas are written once on these: with Python floats they
serve one state without numpy-call overhead, with arrays a whole batch.
"""


def dot(a, b):
    """Return the dot product a . b."""
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]


def cross(a, b):
    """Return the cross product a x b."""
    return (a[1] * b[2] - a[2] * b[1],
            a[2] * b[0] - a[0] * b[2],
            a[0] * b[1] - a[1] * b[0])


def add(a, b):
    """Return a + b."""
    return (a[0] + b[0], a[1] + b[1], a[2] + b[2])


def sub(a, b):
    """Return a - b."""
    return (a[0] - b[0], a[1] - b[1], a[2] - b[2])


def scale(k, a):
    """Return k a."""
    return (k * a[0], k * a[1], k * a[2])


def axpy(k, a, b):
    """Return k a + b."""
    return (k * a[0] + b[0], k * a[1] + b[1], k * a[2] + b[2])


def reject(s, v):
    """Return (E - s s^T) v: v without its component along the unit vector s."""
    k = dot(s, v)
    return (v[0] - k * s[0], v[1] - k * s[1], v[2] - k * s[2])


def mat_vec(m, v):
    """Return M v for M given as 9 components, row-major."""
    return (m[0] * v[0] + m[1] * v[1] + m[2] * v[2],
            m[3] * v[0] + m[4] * v[1] + m[5] * v[2],
            m[6] * v[0] + m[7] * v[1] + m[8] * v[2])


def mat_t_vec(m, v):
    """Return M^T v for M given as 9 components, row-major."""
    return (m[0] * v[0] + m[3] * v[1] + m[6] * v[2],
            m[1] * v[0] + m[4] * v[1] + m[7] * v[2],
            m[2] * v[0] + m[5] * v[1] + m[8] * v[2])
