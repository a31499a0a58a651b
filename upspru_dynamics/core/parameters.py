"""
Robot parameters: the YAML file of doc/model.md §2, read and validated.

Every problem raises ``ValueError`` naming the file, the key and what is wrong.
Numbers follow YAML 1.2 (``1e-6`` is a float; see ``yaml12``).
Units are SI: m, kg, kg m^2, s.
"""

from dataclasses import dataclass
import math
from pathlib import Path
import sys

import numpy as np

from .yaml12 import read_yaml_file

_LIMBS = 4
_MIN_POINT_DISTANCE = 1e-6  # [m] two joint centres closer than this are coincident


@dataclass(frozen=True)
class RobotParameters:
    """
    Validated physical parameters; arrays are read-only.

    ``*_inertia`` are principal moments about the body's COM [kg m^2]: for the
    platform (Ixx, Iyy, Izz) in {P}; for a strut (transverse, transverse, axial).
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
        arr.setflags(write=False)
        return arr

    def inertia(self, body, strut):
        """Principal inertia of a body: explicit ``inertia`` or derived from ``solid``."""
        mass = self.number(f'{body}.mass')
        if self.get(f'{body}.inertia', required=False) is not None:
            inertia = self.array(f'{body}.inertia', (3,))
        else:
            inertia = self._solid_inertia(body, mass, strut)
        if np.any(inertia <= 0):
            self.fail(f'{body}.inertia', f'moments must be positive, got {inertia.tolist()}')
        if strut and not math.isclose(inertia[0], inertia[1], rel_tol=1e-9):
            self.fail(f'{body}.inertia', 'a strut must be axisymmetric (Ixx == Iyy)')
        a, b, c = sorted(inertia)
        if c > a + b + 1e-12 * c:
            self.fail(f'{body}.inertia', f'violates the triangle inequality: {inertia.tolist()}')
        return mass, inertia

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
    m_p, i_p = rd.inertia('platform', strut=False)
    m_u, i_u = rd.inertia('platform_strut', strut=True)
    m_d, i_d = rd.inertia('base_strut', strut=True)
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
    )
