"""
Robot parameters: the YAML file of doc/model.md §2, read and validated.

Every problem raises ``ValueError`` naming the file, the key and what is wrong.
Numbers follow YAML 1.2 (``1e-6`` is a float; see ``yaml12``).
Units are SI: m, kg, kg m^2, s.
"""

from dataclasses import dataclass, field
import difflib
import math
from pathlib import Path
import sys

import numpy as np

from .checks import MAX_MAGNITUDE
from .friction import DEFAULT_SMOOTHING, Friction
from .payload import NONE as NO_PAYLOAD, Payload
from .yaml12 import read_yaml_file

_LIMBS = 4
_MIN_POINT_DISTANCE = 1e-6  # [m] two joint centres closer than this are coincident
_DISC = {'shape': None, 'radius': None, 'thickness': None}
_TUBE = {'shape': None, 'outer_radius': None, 'inner_radius': None, 'length': None}
_STRUT = {'mass': None, 'com_offset': None, 'inertia': None, 'solid': _TUBE}
#: Every key a robot YAML may hold, nested as the file is (None: a leaf value).
SCHEMA = {
    'gravity': None,
    'geometry': {'base_points': None, 'platform_points': None},
    'platform': {'mass': None, 'com': None, 'inertia': None, 'solid': _DISC},
    'platform_strut': _STRUT,
    'base_strut': _STRUT,
    'actuator': {'screw_lead': None, 'reduction_ratio': None, 'rotor_inertia': None,
                 'joint_limits': None,
                 'friction': {'coulomb': None, 'viscous': None, 'smoothing': None}},
    'payload': {'mass': None, 'com': None, 'inertia': None},
}


def _is_matrix(value):
    """Whether ``value`` is a list of three lists of three (a 3 x 3 tensor as YAML gives it)."""
    return (isinstance(value, (list, tuple)) and len(value) == 3
            and all(isinstance(row, (list, tuple)) and len(row) == 3 for row in value))


def _zeros(n):
    arr = np.zeros(n)
    arr.setflags(write=False)
    return arr


@dataclass(frozen=True)
class RobotParameters:
    """
    Validated physical parameters; arrays are read-only.

    ``*_inertia`` are moments about the body's COM [kg m^2]: for the platform
    the diagonal (Ixx, Iyy, Izz) of its inertia tensor in {P}, whose
    off-diagonal entries are ``platform_products`` (Ixy, Ixz, Iyz) (tensor
    entries, e.g. Ixy = -integral of x y dm; zero for principal axes along
    {P}); ``platform_inertia_tensor`` is the full 3 x 3 tensor. For a strut
    (transverse, transverse, axial). ``friction``: the actuators' friction
    (``core.friction.Friction``; zero unless the YAML gives it). ``payload``:
    what the YAML's ``payload:`` declares the platform carries
    (``core.payload.Payload``, none by default); the platform's own values
    exclude it (``RobotModel`` combines them, ``payload.combined``).
    """

    gravity: float
    base_points: np.ndarray          # (4, 3) b_i in {B} [m]
    platform_points: np.ndarray      # (4, 3) a_i in {P} [m]
    platform_mass: float
    platform_com: np.ndarray         # (3,) r_c in {P} [m]
    platform_inertia: np.ndarray     # (3,)
    platform_strut_mass: float
    platform_strut_com_offset: float  # e_u [m]
    platform_strut_inertia: np.ndarray
    base_strut_mass: float
    base_strut_com_offset: float     # e_d [m]
    base_strut_inertia: np.ndarray
    screw_lead: float                # l [m/rev]
    reduction_ratio: float           # k
    rotor_inertia: float             # J_m [kg m^2]
    joint_limits: np.ndarray         # (4, 2) [m]
    source: str = '<defaults>'
    platform_products: np.ndarray = field(default_factory=lambda: _zeros(3))  # Ixy, Ixz, Iyz
    friction: Friction = field(default_factory=Friction)
    payload: Payload = field(default_factory=lambda: NO_PAYLOAD)

    @property
    def platform_inertia_tensor(self):
        """Return the platform's inertia tensor about its COM in {P} (3 x 3) [kg m^2]."""
        (ixx, iyy, izz), (ixy, ixz, iyz) = self.platform_inertia, self.platform_products
        return np.array([[ixx, ixy, ixz], [ixy, iyy, iyz], [ixz, iyz, izz]])

    @property
    def transmission(self):
        """G = 2 pi k / l [rad/m]: motor angle per metre of actuator travel."""
        return 2.0 * math.pi * self.reduction_ratio / self.screw_lead


def packaged_robot_yaml():
    """Path of the packaged ``config/robot.yaml`` (source tree or install prefix)."""
    package = Path(__file__).resolve().parents[1]      # .../upspru_dynamics
    # source tree: <repo>/config; install: <prefix>/lib/pythonX.Y/site-packages/<package>
    prefixes = [Path(sys.prefix)] + ([package.parents[3]] if len(package.parents) > 3 else [])
    candidates = [package.parent / 'config' / 'robot.yaml']
    candidates += [p / 'share' / 'upspru_dynamics' / 'config' / 'robot.yaml' for p in prefixes]
    for path in candidates:
        if path.is_file():
            return path
    raise ValueError('packaged robot.yaml not found; looked in: '
                     + ', '.join(str(p) for p in candidates))


class _Reader:
    """Walks the YAML mapping, raising errors that name file and key."""

    def __init__(self, data, source):
        self.data = data
        self.source = source

    def fail(self, key, problem):
        raise ValueError(f'{self.source}: {key}: {problem}')

    def get(self, key, default=None, required=True):
        node = self.data
        for part in key.split('.'):
            if not isinstance(node, dict):
                self.fail(key, f'expected a mapping at {part!r}, got {type(node).__name__}')
            if part not in node:
                if required:
                    self.fail(key, 'missing')
                return default
            node = node[part]
        return node

    def number(self, key, positive=True, allow_zero=False, default=None):
        value = self.get(key, default, required=default is None)
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            self.fail(key, f'expected a number, got {value!r}')
        value = float(value)
        if not math.isfinite(value):
            self.fail(key, f'must be finite, got {value}')
        if abs(value) > MAX_MAGNITUDE:
            self.fail(key, f'|value| must be at most {MAX_MAGNITUDE:g}, got {value:g}')
        if positive and (value < 0 or (value == 0 and not allow_zero)):
            self.fail(key, f'must be {"non-negative" if allow_zero else "positive"}, got {value}')
        return value

    def array(self, key, shape, default=None):
        value = self.get(key, default, required=default is None)
        try:
            arr = np.array(value, dtype=float)
        except (TypeError, ValueError):
            self.fail(key, f'expected numbers of shape {shape}, got {value!r}')
        if arr.shape != shape:
            self.fail(key, f'expected shape {shape}, got {arr.shape}')
        if not np.all(np.isfinite(arr)):
            self.fail(key, 'must be finite')
        if np.any(np.abs(arr) > MAX_MAGNITUDE):
            self.fail(key, f'|values| must be at most {MAX_MAGNITUDE:g}, got {arr.tolist()}')
        arr.setflags(write=False)
        return arr

    def inertia(self, body, strut):
        """
        (mass, moments, products) of a body: explicit ``inertia`` or derived from ``solid``.

        A strut takes three moments (axisymmetric, products zero). The platform
        takes three principal moments or a full symmetric, positive definite
        3 x 3 tensor about its COM in {P}; ``products`` are its (xy, xz, yz)
        entries.
        """
        mass = self.number(f'{body}.mass')
        key = f'{body}.inertia'
        products = _zeros(3)
        value = self.get(key, required=False)
        if value is None:
            inertia = self._solid_inertia(body, mass, strut)
        elif not strut and _is_matrix(value):
            inertia, products = self._tensor(key)
        else:
            inertia = self.array(key, (3,))
        if np.any(inertia <= 0):
            self.fail(key, f'moments must be positive, got {inertia.tolist()}')
        if strut and not math.isclose(inertia[0], inertia[1], rel_tol=1e-9):
            self.fail(key, 'a strut must be axisymmetric (Ixx == Iyy)')
        principal = inertia if not products.any() else np.linalg.eigvalsh(
            np.array([[inertia[0], products[0], products[1]],
                      [products[0], inertia[1], products[2]],
                      [products[1], products[2], inertia[2]]]))
        a, b, c = sorted(principal)
        if c > a + b + 1e-12 * c:
            self.fail(key, f'violates the triangle inequality: principal moments '
                      f'{principal.tolist()}')
        return mass, inertia, products

    def _tensor(self, key):
        """(diagonal, (xy, xz, yz)) of a full 3 x 3 tensor: symmetric, positive definite."""
        tensor = self.array(key, (3, 3))
        scale = float(np.abs(tensor).max())
        if not np.all(np.abs(tensor - tensor.T) <= 1e-12 * scale):
            self.fail(key, f'a 3 x 3 inertia tensor must be symmetric, got {tensor.tolist()}')
        tensor = 0.5 * (tensor + tensor.T)
        eig = np.linalg.eigvalsh(tensor)
        if not eig.min() > 0.0:
            self.fail(key, f'the inertia tensor must be positive definite (eigenvalues '
                      f'{eig.tolist()})')
        diagonal = np.diag(tensor).copy()
        products = np.array([tensor[0, 1], tensor[0, 2], tensor[1, 2]])
        diagonal.setflags(write=False)
        products.setflags(write=False)
        return diagonal, products

    def per_actuator(self, key):
        """(4,) non-negative finite values: a list of four or one number for all; absent: 0."""
        value = self.get(key, required=False)
        if value is None:
            return _zeros(_LIMBS)
        values = value if isinstance(value, (list, tuple)) else [value]
        if any(isinstance(v, bool) or not isinstance(v, (int, float)) for v in values) \
                or len(values) not in (1, _LIMBS):
            self.fail(key, f'expected a number or a list of {_LIMBS} numbers, got {value!r}')
        arr = np.array(values * (_LIMBS // len(values)), dtype=float)
        if not np.all(np.isfinite(arr)):
            self.fail(key, f'must be finite, got {value!r}')
        if np.any(arr > MAX_MAGNITUDE):
            self.fail(key, f'must be at most {MAX_MAGNITUDE:g}, got {value!r}')
        if np.any(arr < 0):
            self.fail(key, f'must be non-negative, got {value!r}')
        arr.setflags(write=False)
        return arr

    def friction(self):
        """Return the ``Friction`` of ``actuator.friction``; absent: none."""
        node = self.get('actuator.friction', required=False)
        if node is None:
            return Friction()
        if not isinstance(node, dict):
            self.fail('actuator.friction', 'expected a mapping with keys coulomb, viscous, '
                      f'smoothing, got {node!r}')
        coulomb = self.per_actuator('actuator.friction.coulomb')
        viscous = self.per_actuator('actuator.friction.viscous')
        smoothing = self.number('actuator.friction.smoothing', default=DEFAULT_SMOOTHING)
        return Friction(coulomb, viscous, smoothing)

    def payload(self):
        """Return the ``Payload`` of the ``payload:`` section; absent: none."""
        node = self.get('payload', required=False)
        if node is None:
            return NO_PAYLOAD
        if not isinstance(node, dict):
            self.fail('payload', f'expected a mapping with keys mass, com, inertia, got {node!r}')
        mass = self.number('payload.mass', allow_zero=True)
        com = self.get('payload.com', default=[0.0, 0.0, 0.0], required=False)
        inertia = self.get('payload.inertia', default=[0.0, 0.0, 0.0], required=False)
        try:
            return Payload.of(mass, com, inertia)
        except ValueError as exc:
            raise ValueError(f'{self.source}: {exc}') from None

    def known_keys(self, schema=SCHEMA, node=None, prefix=''):
        """Refuse a key ``schema`` does not know, naming it and the keys known at its level."""
        node = self.data if node is None else node
        for key in node:
            name = f'{prefix}{key}'
            if key not in schema:
                close = difflib.get_close_matches(str(key), list(schema), n=1)
                hint = f'; did you mean {close[0]!r}?' if close else ''
                self.fail(name, f'unknown key (known here: {", ".join(schema)}){hint}')
            if isinstance(schema[key], dict) and isinstance(node[key], dict):
                self.known_keys(schema[key], node[key], f'{name}.')

    def _solid_inertia(self, body, mass, strut):
        shape = self.get(f'{body}.solid.shape')
        if strut:
            if shape != 'tube':
                self.fail(f'{body}.solid.shape', f"expected 'tube', got {shape!r}")
            ro = self.number(f'{body}.solid.outer_radius')
            ri = self.number(f'{body}.solid.inner_radius', allow_zero=True)
            length = self.number(f'{body}.solid.length')
            if ri >= ro:
                self.fail(f'{body}.solid.inner_radius', f'must be below outer_radius {ro}')
            transverse = mass * (3.0 * (ro ** 2 + ri ** 2) + length ** 2) / 12.0
            inertia = np.array([transverse, transverse, mass * (ro ** 2 + ri ** 2) / 2.0])
        else:
            if shape != 'disc':
                self.fail(f'{body}.solid.shape', f"expected 'disc', got {shape!r}")
            r = self.number(f'{body}.solid.radius')
            t = self.number(f'{body}.solid.thickness')
            transverse = mass * (3.0 * r ** 2 + t ** 2) / 12.0
            inertia = np.array([transverse, transverse, mass * r ** 2 / 2.0])
        inertia.setflags(write=False)
        return inertia


def load_parameters(path):
    """Read and validate a robot YAML file; ``ValueError`` on any problem."""
    data = read_yaml_file(path, 'robot model file')
    return parameters_from_dict(data, source=str(path))


def parameters_from_dict(data, source='<dict>'):
    """Validate a robot description given as nested dicts (the YAML's structure)."""
    if not isinstance(data, dict):
        raise ValueError(f'{source}: expected a mapping at the top level')
    rd = _Reader(data, source)
    rd.known_keys()
    base = rd.array('geometry.base_points', (_LIMBS, 3))
    plat = rd.array('geometry.platform_points', (_LIMBS, 3))
    if np.any(plat[0] != 0.0):
        rd.fail('geometry.platform_points', 'a0 must be (0, 0, 0): {P} has its origin at A0')
    if np.any(base[0] != 0.0):
        rd.fail('geometry.base_points',
                'b0 must be (0, 0, 0): the central limb moves along z through the base '
                'origin O, and q0 is the height of A0 above O')
    for name, pts in (('geometry.base_points', base), ('geometry.platform_points', plat)):
        gaps = np.linalg.norm(pts[:, None, :] - pts[None, :, :], axis=-1)
        gaps[np.diag_indices(_LIMBS)] = np.inf
        i, j = np.unravel_index(np.argmin(gaps), gaps.shape)
        if gaps[i, j] < _MIN_POINT_DISTANCE:
            rd.fail(name, f'points {min(i, j)} and {max(i, j)} coincide')
    outer = plat[1:]
    if np.linalg.matrix_rank(outer - outer.mean(axis=0), tol=1e-6) < 2:
        rd.fail('geometry.platform_points', 'a1..a3 are collinear: the platform is not held')
    m_p, i_p, products = rd.inertia('platform', strut=False)
    m_u, i_u, _ = rd.inertia('platform_strut', strut=True)
    m_d, i_d, _ = rd.inertia('base_strut', strut=True)
    friction = rd.friction()
    payload = rd.payload()
    limits = rd.array('actuator.joint_limits', (_LIMBS, 2))
    for i, (lo, hi) in enumerate(limits):
        if not 0.0 < lo < hi:
            rd.fail('actuator.joint_limits', f'row {i}: need 0 < min < max, got [{lo}, {hi}]')
    return RobotParameters(
        gravity=rd.number('gravity', allow_zero=True),
        base_points=base,
        platform_points=plat,
        platform_mass=m_p,
        platform_com=rd.array('platform.com', (3,)),
        platform_inertia=i_p,
        platform_strut_mass=m_u,
        platform_strut_com_offset=rd.number('platform_strut.com_offset', allow_zero=True),
        platform_strut_inertia=i_u,
        base_strut_mass=m_d,
        base_strut_com_offset=rd.number('base_strut.com_offset', allow_zero=True),
        base_strut_inertia=i_d,
        screw_lead=rd.number('actuator.screw_lead'),
        reduction_ratio=rd.number('actuator.reduction_ratio'),
        rotor_inertia=rd.number('actuator.rotor_inertia', allow_zero=True),
        joint_limits=limits,
        source=source,
        platform_products=products,
        friction=friction,
        payload=payload,
    )
