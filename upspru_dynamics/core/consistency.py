"""
Physical consistency of standard parameters, and the nearest consistent parameters to an estimate.

Standard parameters (doc/model.md §11) are a vector pi made of blocks, each a
body or a set of coefficients (``Form``):

- ``RigidBody``: m, the first moments m c (3) and the inertia about the
  body's reference point (6: xx, xy, xz, yy, yz, zz), all in one frame. It is
  consistent when the pseudo-inertia matrix [[Sigma, h], [h^T, m]] (Sigma =
  tr(I)/2 E - I, h = m c) is positive semi-definite: m >= 0, the inertia
  about the COM positive semi-definite and obeying the triangle
  inequalities. ``about_com`` and ``standard`` convert to and from (m, c, I_c).
- ``AxialBody``: a strut's m, first moment m e along its axis and transverse
  inertia about its joint end I_t + m e^2, its axial inertia fixed: m > 0,
  e >= 0, I_t > 0 and 2 I_t >= I_axial.
- ``NonNegative``: coefficients >= 0 (a rotor inertia, friction).

Each block maps unconstrained z to consistent parameters (``pi(z)``) and back
(``z(values)``: a z near them, projected onto the consistent set), and gives
its ``margins`` (all >= 0 means consistent, against small floors so that a
robot YAML's strict checks hold). ``nearest_consistent`` finds the consistent
pi nearest an estimate (scipy's ``least_squares`` over z, imported on use).
"""

import math

import numpy as np

#: Margins of the consistency checks, relative to the nominal body's scale: a principal
#: moment (and a strut's mass and transverse moment) must reach this fraction of it ...
MOMENT_FLOOR = 1e-6
#: ... and the triangle inequalities (and 2 I_t >= I_axial) must hold by this fraction.
TRIANGLE_FLOOR = 1e-9
#: The form keeps a strut's mass this far above zero [kg] and its transverse moment this
#: fraction above I_axial / 2.
STRUT_MASS_EPS = 1e-9
STRUT_INERTIA_MARGIN = 1e-6
#: The projection's floor of the pseudo-inertia's eigenvalues, relative to the largest.
EIGENVALUE_FLOOR = 1e-6

_TRI = np.tril_indices(4)
_TENSOR = ((0, 0), (0, 1), (0, 2), (1, 1), (1, 2), (2, 2))


def tensor(entries):
    """Return the 3 x 3 symmetric tensor of six entries (xx, xy, xz, yy, yz, zz)."""
    xx, xy, xz, yy, yz, zz = entries
    return np.array([[xx, xy, xz], [xy, yy, yz], [xz, yz, zz]])


def entries(matrix):
    """Return the six tensor entries xx, xy, xz, yy, yz, zz of a 3 x 3 matrix."""
    return np.array([matrix[r, c] for r, c in _TENSOR])


def about_com(values):
    """Return (m, c (3,), inertia about the COM (3, 3)) of a rigid body's ten parameters."""
    m = values[0]
    first = np.asarray(values[1:4], dtype=float)
    about_origin = tensor(values[4:10])
    com = first / m if m > 0 else np.zeros(3)
    return m, com, about_origin - m * ((com @ com) * np.eye(3) - np.outer(com, com))


def standard(mass, com, inertia):
    """
    Return a rigid body's ten standard parameters of (mass [kg], COM (3,) [m], inertia).

    ``inertia`` (3, 3) [kg m^2] about the COM; the result's inertia is about
    the frame's origin (parallel axes: I + m (|c|^2 E - c c^T)).
    """
    c = np.asarray(com, dtype=float)
    about_origin = np.asarray(inertia, dtype=float) + mass * ((c @ c) * np.eye(3)
                                                              - np.outer(c, c))
    return np.concatenate([[mass], mass * c, entries(about_origin)])


class RigidBody:
    """
    Ten standard parameters of a rigid body (see the module docstring).

    ``mass_floor`` [kg] and ``inertia_scale`` [kg m^2]: the margins ask
    m >= mass_floor, principal moments >= ``MOMENT_FLOOR`` inertia_scale and
    the triangle inequalities by ``TRIANGLE_FLOOR`` inertia_scale.
    ``positive``: a strict check also asks m and the moments > 0 (a robot's
    body; a payload may be nothing).
    """

    size = 10

    def __init__(self, mass_floor, inertia_scale, positive=True):
        self.mass_floor = mass_floor
        self.inertia_scale = inertia_scale
        self.positive = positive

    def pi(self, z):
        """Return consistent parameters of unconstrained z (10): the pseudo-inertia L L^T."""
        lower = np.zeros((4, 4))
        lower[_TRI] = z
        j = lower @ lower.T
        sigma, h, m = j[:3, :3], j[:3, 3], j[3, 3]
        inertia = np.trace(sigma) * np.eye(3) - sigma
        return np.concatenate([[m], h, entries(inertia)])

    def jacobian(self, z):
        """Return d pi / d z (10, 10) at z."""
        lower = np.zeros((4, 4))
        lower[_TRI] = z
        d = np.zeros((10, 4, 4))               # E_rc L^T: row r gets L's column c
        d[np.arange(10), _TRI[0], :] = lower[:, _TRI[1]].T
        dj = d + d.transpose(0, 2, 1)
        sigma = dj[:, :3, :3]
        inertia = np.trace(sigma, axis1=1, axis2=2)[:, None, None] * np.eye(3) - sigma
        rows, cols = zip(*_TENSOR)
        return np.concatenate([dj[:, 3, 3][:, None], dj[:, :3, 3], inertia[:, rows, cols]],
                              axis=1).T

    def z(self, values):
        """Return a z whose parameters are near ``values`` (the eigenvalues floored)."""
        about_origin = tensor(values[4:10])
        sigma = 0.5 * np.trace(about_origin) * np.eye(3) - about_origin
        h = np.asarray(values[1:4], dtype=float)
        j = np.zeros((4, 4))
        j[:3, :3], j[:3, 3], j[3, :3] = sigma, h, h
        j[3, 3] = max(values[0], EIGENVALUE_FLOOR)
        eig, vec = np.linalg.eigh(j)
        floor = EIGENVALUE_FLOOR * max(float(eig.max()), 1e-12)
        j = (vec * np.maximum(eig, floor)) @ vec.T
        return np.linalg.cholesky(j)[_TRI]

    def moments(self, values):
        """Return the principal moments about the COM (ascending) [kg m^2]."""
        _, _, inertia = about_com(values)
        return np.linalg.eigvalsh(0.5 * (inertia + inertia.T))

    def margins(self, values, floors=True):
        """Return margins: mass, moments, triangle inequalities (``floors`` False: vs 0)."""
        moments = self.moments(values)
        scale = max(self.inertia_scale, 1e-12) * (1.0 if floors else 0.0)
        out = [values[0] - self.mass_floor]
        out += list(moments - MOMENT_FLOOR * scale)
        a, b, c = moments
        tri = TRIANGLE_FLOOR * scale
        out += [a + b - c - tri, a + c - b - tri, b + c - a - tri]
        return out

    def positives(self, values):
        """Return what a strict check asks to be > 0: the mass and moments (if ``positive``)."""
        return [values[0], *self.moments(values)] if self.positive else []


class AxialBody:
    """
    A strut's three standard parameters: m, m e, I_t + m e^2 about its joint end.

    ``nominal_mass`` [kg] and ``nominal_inertia`` (transverse, transverse,
    axial) about its COM [kg m^2]: the axial moment is fixed, the floors of
    the margins follow the nominal values.
    """

    size = 3

    def __init__(self, nominal_mass, nominal_inertia):
        self.nominal_mass = nominal_mass
        self.nominal_inertia = nominal_inertia

    def pi(self, z):
        """Return parameters of z (3): m = u^2 + eps, e = v^2, I_t = I_axial / 2 + w^2."""
        u, v, w = z
        mass, offset = u * u + STRUT_MASS_EPS, v * v
        transverse = 0.5 * self.nominal_inertia[2] * (1.0 + STRUT_INERTIA_MARGIN) + w * w
        return np.array([mass, mass * offset, transverse + mass * offset * offset])

    def jacobian(self, z):
        """Return d pi / d z (3, 3) at z."""
        u, v, w = z
        mass, offset = u * u + STRUT_MASS_EPS, v * v
        return np.array([[2.0 * u, 0.0, 0.0],
                         [2.0 * u * offset, 2.0 * mass * v, 0.0],
                         [2.0 * u * offset * offset, 4.0 * mass * offset * v, 2.0 * w]])

    def z(self, values):
        """Return a z near ``values`` (mass, offset and the inertia margin floored)."""
        mass, offset, transverse = self.split(values)
        mass = max(mass, MOMENT_FLOOR * self.nominal_mass)
        least = 0.5 * self.nominal_inertia[2] * (1.0 + STRUT_INERTIA_MARGIN)
        return np.array([math.sqrt(mass), math.sqrt(max(offset, 0.0)),
                         math.sqrt(max(transverse - least, 0.0))])

    @staticmethod
    def split(values):
        """Return (mass, COM offset from the joint end, transverse inertia about the COM)."""
        m, first, inertia = values
        offset = first / m if m > 0 else 0.0
        return m, offset, inertia - m * offset * offset

    def margins(self, values, floors=True):
        """Return margins: mass, offset, transverse moment, 2 I_t - I_axial."""
        ms, offset, transverse = self.split(values)
        nominal_mass = self.nominal_mass * (1.0 if floors else 0.0)
        small = self.nominal_inertia[0] * (1.0 if floors else 0.0)
        return [ms - MOMENT_FLOOR * nominal_mass, offset, transverse - MOMENT_FLOOR * small,
                2.0 * transverse - self.nominal_inertia[2] - TRIANGLE_FLOOR * small]

    def positives(self, values):
        """Return the mass: it must be > 0."""
        return [values[0]]


class NonNegative:
    """``size`` coefficients >= 0 (z: their square roots)."""

    def __init__(self, size):
        self.size = size

    def pi(self, z):
        """Return z^2."""
        return np.asarray(z) ** 2

    def jacobian(self, z):
        """Return d pi / d z: diag(2 z)."""
        return np.diag(2.0 * np.asarray(z, dtype=float))

    def z(self, values):
        """Return sqrt(max(values, 0))."""
        return np.sqrt(np.maximum(values, 0.0))

    def margins(self, values, floors=True):
        """Return the coefficients themselves."""
        return list(np.asarray(values, dtype=float))

    def positives(self, values):
        """Return nothing: no coefficient must be strictly positive."""
        return []


class Form:
    """
    Standard parameters as consecutive blocks; ``pi(z)`` is consistent for every z.

    ``blocks`` in the order of the vector; ``slices`` where each sits.
    """

    def __init__(self, blocks):
        self.blocks = tuple(blocks)
        starts = np.cumsum([0] + [b.size for b in self.blocks])
        self.slices = tuple(slice(int(a), int(b)) for a, b in zip(starts[:-1], starts[1:]))
        self.size = int(starts[-1])

    def pi(self, z):
        """Return consistent standard parameters (size,) of unconstrained z (size,)."""
        return np.concatenate([b.pi(z[s]) for b, s in zip(self.blocks, self.slices)])

    def jacobian(self, z):
        """Return d pi / d z (size, size): the blocks' on the diagonal."""
        out = np.zeros((self.size, self.size))
        for b, s in zip(self.blocks, self.slices):
            out[s, s] = b.jacobian(z[s])
        return out

    def z(self, pi):
        """Return a z whose parameters are near ``pi`` (projected onto the consistent set)."""
        return np.concatenate([b.z(pi[s]) for b, s in zip(self.blocks, self.slices)])

    def margins(self, pi, floors=True):
        """Return every block's margins, in order: all >= 0 means consistent."""
        out = []
        for b, s in zip(self.blocks, self.slices):
            out += b.margins(pi[s], floors)
        return np.array(out, dtype=float)

    def strictly_consistent(self, pi):
        """Tell whether masses, moments > 0 and the rest >= 0 to round-off of the largest."""
        positives, largest = [], 1e-12
        for b, s in zip(self.blocks, self.slices):
            positives += b.positives(pi[s])
            if isinstance(b, RigidBody):
                largest = max(largest, float(b.moments(pi[s]).max()))
        return (not positives or min(positives) > 0.0) and \
            self.margins(pi, floors=False).min() >= -1e-12 * largest


def import_solver():
    """Import scipy's least squares now (a real-time caller's first projection stalls ~0.3 s)."""
    from scipy.optimize import least_squares
    return least_squares


def nearest_consistent(form, rows, target, std, start, scale, z0=None, max_nfev=200):
    """
    Return the consistent pi (``form.size``,) nearest both an estimate and a start.

    Minimises |(rows @ pi - target) / std|^2 + |(pi - start) / scale|^2 over
    z (pi = ``form.pi(z)``): ``rows`` (r, size) the combinations that were
    estimated, ``target`` (r,) their estimates, ``std`` (r,) their standard
    deviations, ``start`` (size,) the parameters to stay near where the
    estimate leaves them free, ``scale`` (size,) their magnitudes. scipy's
    trust-region least squares, with the form's analytic Jacobian, from
    ``form.z(start)`` or from ``z0`` when that is nearer (a caller solving a
    sequence of close problems passes the last ``z``). ``max_nfev`` bounds
    its evaluations: any z is consistent, so a bounded search returns a
    rigid body, only perhaps not the nearest (an optimum on the boundary,
    e.g. a mass of about zero, is approached slowly; from the last ``z`` a
    sequence keeps approaching it). Returns (pi, z).
    """
    least_squares = import_solver()
    weights = np.concatenate([rows / std[:, None], np.diag(1.0 / scale)])

    def residual(z):
        pi = form.pi(z)
        return np.concatenate([(rows @ pi - target) / std, (pi - start) / scale])

    def jacobian(z):
        return weights @ form.jacobian(z)

    first = form.z(start)
    if z0 is not None and np.all(np.isfinite(z0)) and \
            np.sum(residual(z0) ** 2) < np.sum(residual(first) ** 2):
        first = z0
    result = least_squares(residual, first, jac=jacobian, method='trf', x_scale='jac',
                           xtol=1e-10, ftol=1e-10, gtol=1e-10, max_nfev=max_nfev)
    return form.pi(result.x), result.x
