"""
What the platform carries (doc/model.md §12): a rigid body fixed to it.

A payload is mass m_L [kg], centre of mass c_L in {P} [m] and inertia I_L
about its own COM in {P} [kg m^2]. It adds to the platform's ten standard
parameters and nothing else: mass m_p + m_L, first moment m_p r_c + m_L c_L,
inertia about A0 I_A0 + I_L + m_L (|c_L|^2 E - c_L c_L^T). So its torque is
the platform's regressor columns times its own ten standard parameters
(``Payload.standard``; names ``NAMES``), and a robot carrying it is exactly
the robot whose platform has the combined parameters (``combined``).

Consistent (``is_consistent``: the pseudo-inertia positive semi-definite):
m_L >= 0; I_L positive semi-definite and obeying the triangle inequalities;
zero mass means no payload at all (its inertia must then be zero; its COM
does not matter).
"""

from dataclasses import dataclass, replace

import numpy as np

from .checks import MAX_MAGNITUDE
from .consistency import about_com, entries, RigidBody, standard, tensor

#: The payload's standard parameters (doc/interface.md "Payload"): mass, first moments and
#: inertia about A0 in {P}, as the platform's.
NAMES = ('payload.mass', 'payload.mx', 'payload.my', 'payload.mz', 'payload.ixx',
         'payload.ixy', 'payload.ixz', 'payload.iyy', 'payload.iyz', 'payload.izz')
#: Slack of the triangle inequalities and of positive semi-definiteness, relative to the
#: largest moment (a point mass has I_L = 0; a thin rod or disc sits on the boundary).
TOLERANCE = 1e-9


def inertia_tensor(value, name='inertia'):
    """
    Return the 3 x 3 inertia tensor of ``value``: three principal moments, 9 row-major or 3 x 3.

    ``ValueError`` naming ``name`` for another shape, a non-finite or an
    asymmetric value.
    """
    try:
        arr = np.array(value, dtype=float)
    except (TypeError, ValueError):
        raise ValueError(f'{name}: expected 3 principal moments or a 3 x 3 tensor, got '
                         f'{value!r}') from None
    if arr.shape == (3,):
        arr = np.diag(arr)
    elif arr.shape == (9,):
        arr = arr.reshape(3, 3)
    elif arr.shape != (3, 3):
        raise ValueError(f'{name}: expected 3 principal moments, 9 values (row-major) or a '
                         f'3 x 3 tensor, got shape {arr.shape}')
    if not np.all(np.abs(arr) <= MAX_MAGNITUDE):
        raise ValueError(f'{name}: must be finite, at most {MAX_MAGNITUDE:g} in magnitude, got '
                         f'{arr.tolist()}')
    scale = float(np.abs(arr).max())
    if not np.all(np.abs(arr - arr.T) <= TOLERANCE * scale):
        raise ValueError(f'{name}: an inertia tensor must be symmetric, got {arr.tolist()}')
    return 0.5 * (arr + arr.T)


@dataclass(frozen=True, eq=False)
class Payload:
    """
    A rigid payload: ``mass`` [kg], ``com`` (3,) in {P} [m], ``inertia`` (3, 3) about its COM.

    Built by ``Payload.of`` (which checks it) or ``Payload.from_standard``.
    """

    mass: float
    com: np.ndarray
    inertia: np.ndarray

    @classmethod
    def of(cls, mass, com=(0.0, 0.0, 0.0), inertia=(0.0, 0.0, 0.0), name='payload'):
        """
        Return the checked payload: ``ValueError`` naming ``name.mass`` (or com, inertia).

        ``inertia``: three principal moments, 9 values row-major or 3 x 3,
        about the COM in {P} [kg m^2]. Refused: a negative or non-finite
        mass, a COM that is not 3 finite values, an inertia that is not
        physically consistent (positive semi-definite, triangle
        inequalities), an inertia without mass.
        """
        if isinstance(mass, bool) or not isinstance(mass, (int, float)) or \
                not 0.0 <= mass <= MAX_MAGNITUDE:
            shown = float(mass) if isinstance(mass, (int, float)) else mass
            raise ValueError(f'{name}.mass: must be a number in [0, {MAX_MAGNITUDE:g}] [kg], '
                             f'got {shown!r}')
        try:
            c = np.array(com, dtype=float)
        except (TypeError, ValueError):
            c = None
        if c is None or c.shape != (3,) or not np.all(np.abs(c) <= MAX_MAGNITUDE):
            shown = com if c is None else c.tolist()
            raise ValueError(f'{name}.com: expected 3 finite values [m], |each| <= '
                             f'{MAX_MAGNITUDE:g}, got {shown!r}')
        tensor = inertia_tensor(inertia, f'{name}.inertia')
        moments = np.linalg.eigvalsh(tensor)
        slack = TOLERANCE * max(float(np.abs(moments).max()), 0.0)
        a, b, top = moments
        if moments.min() < -slack or top > a + b + slack:
            raise ValueError(f'{name}.inertia: not physically consistent (principal moments '
                             f'{moments.tolist()} must be >= 0 and obey the triangle '
                             'inequality)')
        if mass == 0.0 and np.any(tensor):
            raise ValueError(f'{name}.inertia: a payload of zero mass has no inertia, got '
                             f'{tensor.tolist()}')
        c.setflags(write=False)
        tensor.setflags(write=False)
        return cls(float(mass), c, tensor)

    @classmethod
    def from_standard(cls, pi):
        """Return the payload of ten standard parameters ``pi`` (``NAMES``); none if m <= 0."""
        m, com, inertia = about_com(np.asarray(pi, dtype=float))
        if m <= 0.0:
            return NONE
        com.setflags(write=False)
        inertia = 0.5 * (inertia + inertia.T)
        inertia.setflags(write=False)
        return cls(float(m), com, inertia)

    def __bool__(self):
        """Whether there is a payload (a non-zero mass)."""
        return self.mass > 0.0

    def __eq__(self, other):
        """Equal mass, COM and inertia."""
        if not isinstance(other, Payload):
            return NotImplemented
        return self.mass == other.mass and np.array_equal(self.com, other.com) and \
            np.array_equal(self.inertia, other.inertia)

    __hash__ = None

    def standard(self):
        """Return its ten standard parameters (``NAMES``): m, m c, inertia about A0."""
        return standard(self.mass, self.com, self.inertia)

    def __add__(self, other):
        """Return the one rigid body of both payloads (their standard parameters add)."""
        if not other:
            return self
        if not self:
            return other
        return Payload.from_standard(self.standard() + other.standard())

    def yaml_node(self):
        """Return the robot YAML's ``payload`` mapping (the inertia as a full 3 x 3)."""
        return {'mass': float(self.mass), 'com': [float(v) for v in self.com],
                'inertia': [[float(v) for v in row] for row in self.inertia]}


#: No payload.
NONE = Payload(0.0, np.zeros(3), np.zeros((3, 3)))
NONE.com.setflags(write=False)
NONE.inertia.setflags(write=False)


def consistency_block():
    """Return the payload's block for ``consistency`` (zero mass allowed)."""
    return RigidBody(0.0, 0.0, positive=False)


def pseudo_inertia(pi):
    """Return the 4 x 4 pseudo-inertia [[tr(I)/2 E - I, m c], [m c^T, m]] of standard ``pi``."""
    about_origin = tensor(pi[4:10])
    j = np.zeros((4, 4))
    j[:3, :3] = 0.5 * np.trace(about_origin) * np.eye(3) - about_origin
    j[:3, 3] = j[3, :3] = pi[1:4]
    j[3, 3] = pi[0]
    return j


def is_consistent(pi):
    """Whether ten standard parameters are a rigid body: pseudo-inertia >= 0 (to round-off)."""
    eig = np.linalg.eigvalsh(pseudo_inertia(np.asarray(pi, dtype=float)))
    return bool(eig.min() >= -TOLERANCE * max(float(np.abs(eig).max()), 1e-300))


def combined(parameters, payload):
    """
    Return ``RobotParameters`` whose platform carries ``payload`` (the same object if none).

    Mass m_p + m_L, COM (m_p r_c + m_L c_L) / (m_p + m_L) and the inertia
    about that COM (the parallel-axis sum of both bodies' about A0), its
    products of inertia set where non-zero; the result declares no payload
    of its own (it is in the platform).
    """
    if not payload:
        return parameters
    p = parameters
    platform = standard(p.platform_mass, p.platform_com, p.platform_inertia_tensor)
    m, com, inertia = about_com(platform + payload.standard())
    inertia = 0.5 * (inertia + inertia.T)
    moments, products = np.diag(inertia).copy(), entries(inertia)[[1, 2, 4]]
    for arr in (com, moments, products):
        arr.setflags(write=False)
    return replace(p, platform_mass=float(m), platform_com=com, platform_inertia=moments,
                   platform_products=products, payload=NONE)
