"""
Shared fixtures of the core's tests: models and an independent reference.

``ref`` is a small, separate implementation of doc/model.md's geometry (rotation
matrices, inverse kinematics, body positions, energies, Jacobian) written
from doc/model.md, not from the core: the tests compare the core against it and
against finite differences of it. No ROS imports here.
"""

import copy
import math
from pathlib import Path
import types

import numpy as np
import pytest
from upspru_dynamics import PlatformState, RobotModel
from upspru_dynamics.core.parameters import parameters_from_dict
import yaml

REPO = Path(__file__).resolve().parents[1]
ROBOT_YAML = REPO / 'config' / 'robot.yaml'


# ----------------------------------------------------------------------------- rotations
def skew(v):
    """Cross-product matrix of a 3-vector."""
    return np.array([[0.0, -v[2], v[1]], [v[2], 0.0, -v[0]], [-v[1], v[0], 0.0]])


def quat_to_rot(quat):
    """Rotation matrix of a unit quaternion (x, y, z, w)."""
    x, y, z, w = np.asarray(quat, dtype=float) / np.linalg.norm(quat)
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
        [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
        [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]])


def axis_angle_quat(axis, angle):
    """Quaternion (x, y, z, w) of a rotation by ``angle`` about unit ``axis``."""
    axis = np.asarray(axis, dtype=float) / np.linalg.norm(axis)
    return np.concatenate([math.sin(angle / 2.0) * axis, [math.cos(angle / 2.0)]])


def quat_mul(a, b):
    """Hamilton product a * b of quaternions (x, y, z, w): R(a b) = R(a) R(b)."""
    av, aw = np.asarray(a[:3]), a[3]
    bv, bw = np.asarray(b[:3]), b[3]
    return np.concatenate([aw * bv + bw * av + np.cross(av, bv), [aw * bw - av @ bv]])


def rot_vec_quat(rotvec):
    """Quaternion of the rotation vector ``rotvec`` (exp map)."""
    angle = float(np.linalg.norm(rotvec))
    if angle == 0.0:
        return np.array([0.0, 0.0, 0.0, 1.0])
    return axis_angle_quat(rotvec, angle)


def euler_quat(roll, pitch, yaw):
    """Quaternion of R = Rz(yaw) Ry(pitch) Rx(roll), built as a product."""
    return quat_mul(axis_angle_quat((0, 0, 1), yaw),
                    quat_mul(axis_angle_quat((0, 1, 0), pitch), axis_angle_quat((1, 0, 0), roll)))


# ----------------------------------------------------------------------------- geometry
class Reference:
    """Independent geometry and energy of the 3UPS-PRU robot from its parameters."""

    def __init__(self, params):
        self.p = params
        self.g = params.gravity
        self.b = np.array(params.base_points, dtype=float)
        self.a = np.array(params.platform_points, dtype=float)
        self.G = 2.0 * math.pi * params.reduction_ratio / params.screw_lead

    def legs(self, z, quat):
        """Vectors b_i -> A_i (3, 3) of the outer limbs and r_i = R a_i."""
        rot = quat_to_rot(quat)
        r = self.a[1:] @ rot.T
        return np.array([0.0, 0.0, z]) + r - self.b[1:], r

    def ik(self, z, quat):
        """Return q (4,) at A0 height z and orientation quat."""
        legs, _ = self.legs(z, quat)
        return np.concatenate([[z], np.linalg.norm(legs, axis=1)])

    def jacobian(self, z, quat):
        """J of doc/model.md §3: row 0 (1, 0, 0, 0), row i (s_iz, r_i x s_i)."""
        legs, r = self.legs(z, quat)
        s = legs / np.linalg.norm(legs, axis=1)[:, None]
        jac = np.zeros((4, 4))
        jac[0, 0] = 1.0
        jac[1:, 0] = s[:, 2]
        jac[1:, 1:] = np.cross(r, s)
        return jac

    def inverse_condition(self, z, quat):
        """Inverse condition number of J diag(1, 1/Lc, 1/Lc, 1/Lc), by SVD."""
        lc = np.linalg.norm(self.a[1])
        sv = np.linalg.svd(self.jacobian(z, quat) @ np.diag([1.0, 1 / lc, 1 / lc, 1 / lc]),
                           compute_uv=False)
        return sv[-1] / sv[0]

    def bodies(self, z, quat):
        """Positions of every body: dict with COMs, rotation, strut axes, q."""
        p = self.p
        rot = quat_to_rot(quat)
        legs, _ = self.legs(z, quat)
        q = np.linalg.norm(legs, axis=1)
        s = legs / q[:, None]
        return {
            'rot': rot,
            'platform_com': np.array([0.0, 0.0, z]) + rot @ p.platform_com,
            'q': np.concatenate([[z], q]),
            's': s,
            'platform_strut_com': self.b[1:] + (q - p.platform_strut_com_offset)[:, None] * s,
            'base_strut_com': self.b[1:] + p.base_strut_com_offset * s,
            'central_strut_com_z': z - p.platform_strut_com_offset,
        }

    def potential(self, z, quat, which='all'):
        """Potential energy [J] of all bodies (or one group: platform, platform_strut, ...)."""
        p, bd = self.p, self.bodies(z, quat)
        parts = {
            'platform': p.platform_mass * bd['platform_com'][2],
            'platform_strut': p.platform_strut_mass * (bd['platform_strut_com'][:, 2].sum()
                                                       + bd['central_strut_com_z']),
            'base_strut': p.base_strut_mass * bd['base_strut_com'][:, 2].sum(),
            'rotor': 0.0,
        }
        if which == 'all':
            return self.g * sum(parts.values())
        return self.g * parts[which]

    def energy(self, pose_of_t, t, h=1e-5):
        """
        T + V [J] at time t of a motion ``pose_of_t(t) -> (z, quat)``.

        Velocities come from 4th-order central differences of positions
        (step h): linear velocities of the COMs, the platform's angular
        velocity from dR/dt R^T, each strut's from s x ds/dt (no spin).
        """
        p = self.p
        stencil = [self.bodies(*pose_of_t(t + k * h)) for k in (-2, -1, 1, 2)]
        here = self.bodies(*pose_of_t(t))

        def rate(key):
            f = [np.asarray(bd[key], dtype=float) for bd in stencil]
            return (f[0] - 8.0 * f[1] + 8.0 * f[2] - f[3]) / (12.0 * h)

        v_c, w_hat = rate('platform_com'), rate('rot') @ here['rot'].T
        omega = 0.5 * np.array([w_hat[2, 1] - w_hat[1, 2], w_hat[0, 2] - w_hat[2, 0],
                                w_hat[1, 0] - w_hat[0, 1]])
        inertia_p = here['rot'] @ np.diag(p.platform_inertia) @ here['rot'].T
        kinetic = 0.5 * p.platform_mass * v_c @ v_c + 0.5 * omega @ inertia_p @ omega
        sdot = rate('s')
        w_strut2 = (np.cross(here['s'], sdot) ** 2).sum(-1)
        v_u, v_d = rate('platform_strut_com'), rate('base_strut_com')
        kinetic += 0.5 * p.platform_strut_mass * (v_u * v_u).sum()
        kinetic += 0.5 * p.platform_strut_inertia[0] * w_strut2.sum()
        kinetic += 0.5 * p.base_strut_mass * (v_d * v_d).sum()
        kinetic += 0.5 * p.base_strut_inertia[0] * w_strut2.sum()
        qd = rate('q')
        kinetic += 0.5 * p.platform_strut_mass * qd[0] ** 2       # central platform strut
        kinetic += 0.5 * p.rotor_inertia * ((self.G * qd) ** 2).sum()
        return kinetic + self.potential(*pose_of_t(t))

    def body_frames(self, z, quat):
        """Return each moving body's COM (8, 3) and axis data, rows as BODY_GROUPS."""
        bd = self.bodies(z, quat)
        com = np.vstack([bd['platform_com'], bd['platform_strut_com'],
                         [0.0, 0.0, bd['central_strut_com_z']], bd['base_strut_com']])
        return com, bd['rot'], bd['s']

    def actuator_forces(self, pose_of_t, t, force=np.zeros(3), moment=np.zeros(3), h=1e-3,
                        eps=1e-6):
        """
        Axial actuator forces by d'Alembert and virtual work, all by finite differences.

        Body accelerations come from differences of positions along the motion
        (platform w from dR/dt R^T, a strut's w = s x ds/dt, dw = s x d2s/dt2);
        the link Jacobians from differences of positions over pose
        perturbations (z, rotation vector in {B}). Returns a dict of (4,)
        forces by body group: platform, platform_strut (incl. the central
        one), base_strut, rotor (J_m G^2 qdd).
        """
        p = self.p
        g_vec = np.array([0.0, 0.0, -self.g])
        masses = np.array([p.platform_mass] + [p.platform_strut_mass] * 4
                          + [p.base_strut_mass] * 3)
        z0, quat0 = pose_of_t(t)
        samples = [self.body_frames(*pose_of_t(t + k * h)) for k in (-2, -1, 0, 1, 2)]
        com = np.array([s[0] for s in samples])
        rot = np.array([s[1] for s in samples])
        axes = np.array([s[2] for s in samples])
        w1 = np.array([-1.0, 8.0, 0.0, -8.0, 1.0])[::-1] / (12.0 * h)      # d/dt
        w2 = np.array([-1.0, 16.0, -30.0, 16.0, -1.0]) / (12.0 * h * h)    # d2/dt2
        acc = np.einsum('k,kbi->bi', w2, com)
        s, sdot, sdd = axes[2], np.einsum('k,kbi->bi', w1, axes), np.einsum('k,kbi->bi', w2, axes)
        w_hat = np.einsum('k,kij->ij', w1, rot) @ rot[2].T
        dw_hat = (np.einsum('k,kij->ij', w2, rot) - w_hat @ w_hat @ rot[2]) @ rot[2].T
        omega = np.array([w_hat[2, 1], w_hat[0, 2], w_hat[1, 0]])
        alpha = np.array([dw_hat[2, 1], dw_hat[0, 2], dw_hat[1, 0]])
        inertia_p = rot[2] @ np.diag(p.platform_inertia) @ rot[2].T
        # resultant inertia-and-applied wrench to balance, (8, 6): m a - m g - f, I dw + w x Iw - n
        wrench = np.zeros((8, 6))
        wrench[:, :3] = masses[:, None] * (acc - g_vec)
        wrench[0, :3] -= force
        wrench[0, 3:] = inertia_p @ alpha + np.cross(omega, inertia_p @ omega) - moment
        for rows, strut_inertia in ((slice(1, 4), p.platform_strut_inertia),
                                    (slice(5, 8), p.base_strut_inertia)):
            w_s, dw_s = np.cross(s, sdot), np.cross(s, sdd)
            ixx, izz = strut_inertia[0], strut_inertia[2]
            inertia_s = ixx * np.eye(3) + (izz - ixx) * s[:, :, None] * s[:, None, :]
            iw = np.einsum('bij,bj->bi', inertia_s, w_s)
            wrench[rows, 3:] = np.einsum('bij,bj->bi', inertia_s, dw_s) + np.cross(w_s, iw)
        # link Jacobians by pose perturbation
        jac_b = np.zeros((8, 6, 4))
        for k in range(4):
            def perturbed(e, k=k):
                if k == 0:
                    return self.body_frames(z0 + e, quat0)
                dphi = np.zeros(3)
                dphi[k - 1] = e
                return self.body_frames(z0, quat_mul(rot_vec_quat(dphi), quat0))
            plus, minus = perturbed(eps), perturbed(-eps)
            jac_b[:, :3, k] = (plus[0] - minus[0]) / (2 * eps)
            ds = (plus[2] - minus[2]) / (2 * eps)
            jac_b[0, 3:, k] = np.eye(4)[k, 1:]
            jac_b[1:4, 3:, k] = np.cross(s, ds)
            jac_b[5:8, 3:, k] = np.cross(s, ds)
        gen = np.einsum('bik,bi->bk', jac_b, wrench)             # (8, 4)
        jac_t = self.jacobian(z0, quat0).T
        qs = np.array([self.ik(*pose_of_t(t + k * h)) for k in (-2, -1, 0, 1, 2)])
        qdd = w2 @ qs
        return {'platform': np.linalg.solve(jac_t, gen[0]),
                'platform_strut': np.linalg.solve(jac_t, gen[1:5].sum(0)),
                'base_strut': np.linalg.solve(jac_t, gen[5:8].sum(0)),
                'rotor': p.rotor_inertia * self.G ** 2 * qdd}


# ----------------------------------------------------------------------------- motions
class AxisMotion:
    """
    z(t) and R(t) = Rot(n, theta(t)) R0 with polynomials z, theta; rates by hand.

    With a fixed axis n in {B}: w = theta' n, dw/dt = theta'' n, d2w/dt2 = theta''' n.
    """

    def __init__(self, z_coef, theta_coef, axis, quat0):
        self.z = np.polynomial.Polynomial(z_coef)
        self.theta = np.polynomial.Polynomial(theta_coef)
        self.axis = np.asarray(axis, dtype=float) / np.linalg.norm(axis)
        self.quat0 = np.asarray(quat0, dtype=float)

    def pose(self, t):
        """(z, quaternion) at time t."""
        return float(self.z(t)), quat_mul(axis_angle_quat(self.axis, self.theta(t)), self.quat0)

    def state(self, t, **extra):
        """Return the PlatformState at time t (one state)."""
        z, quat = self.pose(t)
        d = [self.z.deriv(k)(t) for k in (1, 2, 3)]
        th = [self.theta.deriv(k)(t) for k in (1, 2, 3)]
        return PlatformState(position=(0, 0, z), orientation=quat,
                             linear_velocity=(0, 0, d[0]), angular_velocity=th[0] * self.axis,
                             linear_acceleration=(0, 0, d[1]),
                             angular_acceleration=th[1] * self.axis,
                             linear_jerk=(0, 0, d[2]), angular_jerk=th[2] * self.axis, **extra)


def generic_motion():
    """Return a motion away from the singularity (yaw ~ 15 deg), tilted axis, t in [0, 1]."""
    return AxisMotion(z_coef=[0.43, 0.06, -0.05, 0.03], theta_coef=[-0.1, 0.35, -0.2, 0.12],
                      axis=(0.8, -0.5, 0.35), quat0=euler_quat(0.05, -0.04, math.radians(15)))


# ----------------------------------------------------------------------------- fixtures
def robot_dict():
    """Return the packaged config/robot.yaml as nested dicts (a fresh copy)."""
    return copy.deepcopy(yaml.safe_load(ROBOT_YAML.read_text()))


def offset_robot_dict():
    """Return a robot with every optional effect on: COM offset, odd inertias, gear, g."""
    data = robot_dict()
    data['gravity'] = 9.7
    data['platform']['com'] = [0.012, -0.008, 0.02]
    data['platform'].pop('solid')
    data['platform']['inertia'] = [0.021, 0.025, 0.04]
    data['platform_strut']['com_offset'] = 0.11
    data['base_strut']['com_offset'] = 0.13
    data['actuator']['screw_lead'] = 0.005
    data['actuator']['reduction_ratio'] = 2.5
    data['actuator']['rotor_inertia'] = 3.0e-6
    return data


def skew_robot_dict():
    """Return a robot off the packaged geometry: joint points out of plane, irregular, r_c != 0."""
    data = offset_robot_dict()
    data['geometry']['base_points'] = [[0.0, 0.0, 0.0], [0.21, 0.012, 0.025],
                                       [-0.112, 0.168, -0.018], [-0.094, -0.181, 0.011]]
    data['geometry']['platform_points'] = [[0.0, 0.0, 0.0], [0.168, -0.01, -0.014],
                                           [-0.081, 0.158, 0.021], [-0.097, -0.142, 0.006]]
    data['platform']['mass'] = 3.1
    data['platform']['com'] = [-0.009, 0.014, 0.031]
    data['platform_strut']['mass'] = 0.19
    data['platform_strut']['solid']['length'] = 0.34
    data['base_strut']['mass'] = 0.08
    data['base_strut']['solid']['length'] = 0.27
    return data


@pytest.fixture(scope='session')
def skew_model():
    """Build the robot of ``skew_robot_dict`` (non-planar, irregular joints; COM offset)."""
    return RobotModel(parameters_from_dict(skew_robot_dict(), source='skew'))


@pytest.fixture(scope='session')
def model():
    """Build the packaged default robot."""
    return RobotModel.default()


@pytest.fixture(scope='session')
def offset_model():
    """Build the robot of ``offset_robot_dict`` (r_c != 0, gear 2.5, lead 5 mm, g = 9.7)."""
    return RobotModel(parameters_from_dict(offset_robot_dict(), source='offset'))


@pytest.fixture(scope='session')
def ref(model):
    """Independent reference of the default robot."""
    return Reference(model.parameters)


@pytest.fixture(scope='session')
def helpers():
    """Give tests the module-level helpers of this file."""
    return types.SimpleNamespace(
        skew=skew, quat_to_rot=quat_to_rot, axis_angle_quat=axis_angle_quat,
        quat_mul=quat_mul, rot_vec_quat=rot_vec_quat, euler_quat=euler_quat,
        Reference=Reference, AxisMotion=AxisMotion, generic_motion=generic_motion,
        robot_dict=robot_dict, offset_robot_dict=offset_robot_dict,
        skew_robot_dict=skew_robot_dict, ROBOT_YAML=ROBOT_YAML)


@pytest.fixture
def rng():
    """Return a seeded random generator (deterministic tests)."""
    return np.random.default_rng(20240611)
