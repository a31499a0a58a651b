"""
3-vectors as tuples of components; a component is a float or an (N,) array.

The core's formulas are written once on components: with Python floats they
serve one state without numpy-call overhead, with arrays a whole batch. The
innermost loops (kinematics, strut forces) write the components out; these
helpers serve the rest.
"""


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


def mat_vec(m, v):
    """Return M v for M given as 9 components, row-major."""
    return (m[0] * v[0] + m[1] * v[1] + m[2] * v[2],
            m[3] * v[0] + m[4] * v[1] + m[5] * v[2],
            m[6] * v[0] + m[7] * v[1] + m[8] * v[2])
