"""RobotModel: immutable parameters plus everything precomputed from them.

``solve`` / ``solve_batch`` run the free algorithms of ``kinematics`` and
``dynamics`` over one state or a batch (one code path: a state is N = 1).
"""

import math
from types import SimpleNamespace

import numpy as np

from . import dynamics, kinematics
from .parameters import load_parameters, packaged_robot_yaml
from .solution import Solution
from .state import field_of_column, FIELDS, PLANAR_COLUMNS, PlatformState, TASK_COLUMNS, WIDTH

_QUAT = slice(*(lambda s, w: (s, s + w))(*FIELDS['orientation']))
_WRENCH = slice(FIELDS['external_force'][0], FIELDS['external_force'][0] + 6)
_RATE_COLUMNS = np.stack([TASK_COLUMNS['velocity'], TASK_COLUMNS['acceleration'],
                          TASK_COLUMNS['jerk']], axis=-1)   # (4, 3)


class RobotModel:
    """The 3UPS-PRU robot: parameters (read-only) and precomputed geometry.

    Tolerances of the input checks (documented defaults, all configurable):
    ``planar_tolerance`` [m, m/s, ...] for x/y of position and its rates,
    ``quaternion_tolerance`` on | |q| - 1 | (within it q is normalised),
    ``singular_tolerance`` on the inverse condition number (below it the pose
    is refused as singular), ``max_magnitude`` on any input value (SI units;
    beyond it results could overflow).
    """

    def __init__(self, parameters, planar_tolerance=1e-9, quaternion_tolerance=1e-6,
                 singular_tolerance=1e-9, max_magnitude=1e6):
        self.parameters = parameters
        self.planar_tolerance = float(planar_tolerance)
        self.quaternion_tolerance = float(quaternion_tolerance)
        self.singular_tolerance = float(singular_tolerance)
        self.max_magnitude = float(max_magnitude)
        self._geo = _precompute(parameters)

    @classmethod
    def from_yaml(cls, path, **tolerances):
        """Model from a robot YAML file (see ``config/robot.yaml``)."""
        return cls(load_parameters(path), **tolerances)

    @classmethod
    def default(cls, **tolerances):
        """Model from the packaged ``config/robot.yaml``."""
        return cls.from_yaml(packaged_robot_yaml(), **tolerances)

    @property
    def transmission(self):
        """G = 2 pi k / l [rad/m]."""
        return self._geo.transmission

    @property
    def joint_limits(self):
        """(4, 2) [m]: min and max of q0..q3."""
        return self.parameters.joint_limits

    @property
    def characteristic_length(self):
        """L_c = |a_1| [m], the length that makes J dimensionless."""
        return self._geo.characteristic_length

    def solve(self, state, parts=True):
        """Kinematics and dynamics of one ``PlatformState``; see ``Solution``.

        ``parts=False`` skips the decompositions (the real-time path).
        Raises ``ValueError`` on infeasible or invalid input.
        """
        if state.data.ndim != 1:
            raise ValueError('solve() takes one state; use solve_batch() for a batch of '
                             f'{state.data.shape[0]}')
        return self._solve(state.data[None, :], parts).squeezed()

    def solve_batch(self, states, parts=True):
        """Like ``solve`` for a batch: every result has a leading dimension N."""
        data = states.data
        if data.ndim != 2:
            raise ValueError('solve_batch() takes a batch (fields with a leading dimension N)')
        if data.shape[0] == 0:
            raise ValueError('solve_batch() got an empty batch')
        return self._solve(data, parts)

    def inertia_matrix(self, state):
        """M (4 x 4, or N x 4 x 4 for a batch) with tau_acc = M xdd [N m per task unit]."""
        data = state.data.reshape(-1, WIDTH)
        quat = self._check(data)
        pt = kinematics.pose_terms(self._geo, data[:, 2], quat)
        self._check_singular(pt.jacobian)
        jb = dynamics.body_jacobians(self._geo, pt)
        m = dynamics.inertia_matrix(self._geo, jb, dynamics.body_inertias(self._geo, pt),
                                    pt.jacobian, np.linalg.inv(pt.jacobian))
        return m if state.data.ndim == 2 else m[0]

    def singularity(self, position, orientation):
        """(det J, inverse condition) at a pose; fine at a singular pose.

        ``position`` (3,) or (N, 3) [m] (only z is used), ``orientation``
        quaternion (x, y, z, w), normalised here.
        """
        z = np.asarray(position, dtype=float).reshape(-1, 3)[:, 2]
        quat = np.asarray(orientation, dtype=float).reshape(-1, 4)
        norm = np.sqrt((quat * quat).sum(-1, keepdims=True))
        if not (np.all(np.isfinite(z)) and np.all(np.isfinite(quat)) and np.all(norm > 0)):
            raise ValueError('singularity(): position and orientation must be finite, '
                             'with a non-zero quaternion')
        pt = kinematics.pose_terms(self._geo, z, quat / norm, with_rates=False)
        det, icond = kinematics.singularity_measures(pt.jacobian, self._geo.column_scale)
        if np.ndim(position) == 1:
            return float(det[0]), float(icond[0])
        return det, icond

    def joints_out_of_range(self, q):
        """Boolean mask of joints outside ``joint_limits``, same shape as q."""
        lim = self.parameters.joint_limits
        return (q < lim[:, 0]) | (q > lim[:, 1])

    # ------------------------------------------------------------------ internals
    def _solve(self, data, parts):
        geo = self._geo
        quat = self._check(data)
        pt = kinematics.pose_terms(geo, data[:, 2], quat)
        det, icond = self._check_singular(pt.jacobian)
        rates = data[:, _RATE_COLUMNS]                     # (N, 4, 3): xd, xdd, xddd
        rt = kinematics.rate_terms(pt, rates)
        jb = dynamics.body_jacobians(geo, pt)
        inertia = dynamics.body_inertias(geo, pt)
        bias = dynamics.bias_accelerations(geo, pt, rt)
        w = dynamics.wrenches(geo, jb, inertia, bias, rates, data[:, _WRENCH], parts)
        if parts:
            rotor_qdd = np.zeros((4,) + rt.qd.shape)
            rotor_qdd[0] = rt.qdd_acc
            rotor_qdd[1] = rt.qdd_vel
        else:
            rotor_qdd = (rt.qdd_acc + rt.qdd_vel)[None]
        cells = dynamics.motor_torques(geo, jb, np.linalg.inv(pt.jacobian), w, rotor_qdd)
        q = np.empty_like(rt.qd)
        q[:, 0] = data[:, 2]
        q[:, 1:] = pt.q
        sol = Solution(geo.transmission, q, rt, pt.jacobian, det, icond,
                       cells.transpose(2, 0, 1, 3) if parts else cells[0].sum(1), parts)
        sol.joints_out_of_range = self.joints_out_of_range(q)
        if not np.all(np.isfinite(sol.tau)):
            raise ValueError('non-finite motor torque (input values too large)')
        return sol

    def _check(self, data):
        """Validate raw state rows; return the normalised quaternions."""
        mag = np.abs(data)
        if not np.all(mag <= self.max_magnitude):
            row, col = np.argwhere(~(mag <= self.max_magnitude))[0]
            value = data[row, col]
            what = 'non-finite' if not math.isfinite(value) else \
                f'too large (|value| > {self.max_magnitude:g})'
            raise ValueError(f'{field_of_column(col)} is {what}: {value}{_row(data, row)}')
        planar = mag[:, PLANAR_COLUMNS]
        if np.any(planar > self.planar_tolerance):
            row, k = np.argwhere(planar > self.planar_tolerance)[0]
            col = PLANAR_COLUMNS[k]
            raise ValueError(f'{field_of_column(col)} = {data[row, col]} is off zero: the '
                             f'platform cannot move in x or y (tolerance '
                             f'{self.planar_tolerance:g}){_row(data, row)}')
        quat = data[:, _QUAT]
        norm = np.sqrt((quat * quat).sum(-1, keepdims=True))
        bad = np.abs(norm[:, 0] - 1.0) > self.quaternion_tolerance
        if np.any(bad):
            row = int(np.argmax(bad))
            raise ValueError(f'orientation is not a unit quaternion: norm {norm[row, 0]:.9g} '
                             f'(tolerance {self.quaternion_tolerance:g}){_row(data, row)}')
        return quat / norm

    def _check_singular(self, jacobian):
        det, icond = kinematics.singularity_measures(jacobian, self._geo.column_scale)
        bad = ~(icond >= self.singular_tolerance)
        if np.any(bad):
            row = int(np.argmax(bad))
            where = f' (row {row})' if jacobian.shape[0] > 1 else ''
            raise ValueError(f'singular pose: inverse condition {icond[row]:.3g} below '
                             f'{self.singular_tolerance:g}, det J = {det[row]:.3g}{where}')
        return det, icond


def _row(data, row):
    return f' (row {row})' if data.shape[0] > 1 else ''


def _precompute(p):
    """Everything derived from the parameters alone, read-only."""
    a = p.platform_points
    quat_map = np.concatenate([
        kinematics.QUAT_TO_R,
        np.einsum('kmn,in->kim', kinematics.QUAT_TO_R.reshape(16, 3, 3), a[1:]).reshape(16, 9),
        kinematics.QUAT_TO_R.reshape(16, 3, 3) @ p.platform_com,
    ], axis=1)
    g_vec = np.array([0.0, 0.0, -p.gravity])
    masses = np.array([p.platform_mass] + [p.platform_strut_mass] * 4 + [p.base_strut_mass] * 3)
    gravity_wrench = np.zeros((dynamics.N_STACKED, 6))
    gravity_wrench[:, 0:3] = masses[:, None] * g_vec
    jb_const = np.zeros((dynamics.N_STACKED, 6, 4))
    jb_const[0, 0:3, 0] = (0.0, 0.0, 1.0)     # platform COM: v_z z + w x R r_c
    jb_const[0, 3:6, 1:4] = np.eye(3)         # platform angular velocity: w
    jb_const[4, 0:3, 0] = (0.0, 0.0, 1.0)     # central platform strut: v_z z
    lc = float(np.linalg.norm(a[1]))
    geo = SimpleNamespace(
        quat_map=quat_map,
        outer_base=p.base_points[1:],
        unit_z=np.array([0.0, 0.0, 1.0]),
        eye3=np.eye(3),
        skew_map=kinematics.SKEW,
        e_u=p.platform_strut_com_offset,
        e_d=p.base_strut_com_offset,
        masses=masses,
        gravity_wrench=gravity_wrench,
        body_jacobian_const=jb_const,
        platform_inertia=p.platform_inertia,
        strut_transverse=np.array([p.platform_strut_inertia[0], p.base_strut_inertia[0]]),
        strut_axial_minus_transverse=np.array([
            p.platform_strut_inertia[2] - p.platform_strut_inertia[0],
            p.base_strut_inertia[2] - p.base_strut_inertia[0]]),
        transmission=p.transmission,
        rotor_inertia=p.rotor_inertia,
        characteristic_length=lc,
        column_scale=np.array([1.0, 1.0 / lc, 1.0 / lc, 1.0 / lc]),
    )
    for value in vars(geo).values():
        if isinstance(value, np.ndarray):
            value.setflags(write=False)
    return geo


__all__ = ['RobotModel', 'PlatformState']
