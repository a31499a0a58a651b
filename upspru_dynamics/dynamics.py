"""Inverse rigid-body dynamics by virtual work (MODEL.md section 5).

Bodies are stacked on one axis (see ``BODY_SLICES``). Each has a link Jacobian
J_b (6 x 4) mapping xd to its COM velocity and angular velocity, so its
generalized force is J_b^T (F, N) and the motor torques are

    tau = J_m G qdd - (1/G) J^-T sum_b J_b^T (F_b, N_b).

The split by cause is that one function with the other inputs zeroed: the
wrench (F, N) is formed once per cause (acceleration: xd = g = f_ext = 0;
velocity: xdd = g = f_ext = 0; gravity; external) on a leading cause axis.
"""

import numpy as np

from .kinematics import cross

BODIES = ('platform', 'platform_strut', 'base_strut', 'rotor')
CAUSES = ('acceleration', 'velocity', 'gravity', 'external')
#: Rows of the stacked body axis: 0 platform, 1-3 outer platform struts,
#: 4 the central limb's platform strut (translates along z), 5-7 base struts.
N_STACKED = 8
BODY_SLICES = {'platform': slice(0, 1), 'platform_strut': slice(1, 5),
               'base_strut': slice(5, 8)}
_GROUP_STARTS = np.array([0, 1, 5])


def body_jacobians(geo, pt):
    """Link Jacobians (N, 8, 6, 4) of every moving body, in {B}."""
    n = pt.q.shape[0]
    jb = np.empty((n, N_STACKED, 6, 4))
    jb[:] = geo.body_jacobian_const
    jb[:, 0, 0:3, 1:] = -(pt.r_com @ geo.skew_map).reshape(n, 3, 3)     # w x (R r_c)
    jb[:, 1:4, 0:3] = pt.limb_point_jacobian - geo.e_u * pt.axis_rate_jacobian
    jb[:, 1:4, 3:6] = pt.strut_rate_jacobian
    jb[:, 5:8, 0:3] = geo.e_d * pt.axis_rate_jacobian
    jb[:, 5:8, 3:6] = pt.strut_rate_jacobian
    return jb


def body_inertias(geo, pt):
    """Rotational inertia about each COM in {B}, (N, 8, 3, 3)."""
    n = pt.q.shape[0]
    inertia = np.zeros((n, N_STACKED, 3, 3))
    inertia[:, 0] = (pt.rotation * geo.platform_inertia) @ pt.rotation.transpose(0, 2, 1)
    strut = geo.strut_axial_minus_transverse[:, None, None, None] * pt.outer_ss[:, None]
    inertia[:, 1:4] = strut[:, 0] + geo.strut_transverse[0] * geo.eye3
    inertia[:, 5:8] = strut[:, 1] + geo.strut_transverse[1] * geo.eye3
    return inertia


def bias_accelerations(geo, pt, rt):
    """The velocity-product part of every body's (a_COM, alpha), (N, 8, 6)."""
    n = pt.q.shape[0]
    bias = np.zeros((n, N_STACKED, 6))
    w_rc = (rt.omega_skew @ pt.r_com[..., None])
    bias[:, 0, 0:3] = (rt.omega_skew @ w_rc)[..., 0]
    bias[:, 1:4, 0:3] = rt.a_limb_vel - geo.e_u * rt.sdd_vel
    bias[:, 1:4, 3:6] = rt.strut_alpha_vel
    bias[:, 5:8, 0:3] = geo.e_d * rt.sdd_vel
    bias[:, 5:8, 3:6] = rt.strut_alpha_vel
    return bias


def wrenches(geo, jb, inertia, bias, rates, wrench_ext, by_cause):
    """Resultant of applied and inertia forces on each body, (C, N, 8, 6).

    With ``by_cause`` C = 4 (acceleration, velocity, gravity, external),
    otherwise C = 1 (their sum).
    """
    twist_acc = jb @ rates[:, None, :, :2]               # (N, 8, 6, 2): twist, J_b xdd
    omega_b = twist_acc[..., 3:, 0]
    gyro = cross(omega_b, (inertia @ omega_b[..., None])[..., 0])
    n = jb.shape[0]
    if by_cause:
        acc = np.stack((twist_acc[..., 1], bias))        # (2, N, 8, 6)
        w = np.zeros((4, n, N_STACKED, 6))
        w[0:2, ..., 0:3] = acc[..., 0:3] * -geo.masses[:, None]
        w[0:2, ..., 3:6] = -(inertia @ acc[..., 3:6, None])[..., 0]
        w[1, ..., 3:6] -= gyro
        w[2] = geo.gravity_wrench
        w[3, :, 0] = wrench_ext
        return w
    acc = twist_acc[..., 1] + bias
    w = np.empty((1, n, N_STACKED, 6))
    w[0, ..., 0:3] = acc[..., 0:3] * -geo.masses[:, None] + geo.gravity_wrench[:, 0:3]
    w[0, ..., 3:6] = -(inertia @ acc[..., 3:6, None])[..., 0] - gyro
    w[0, :, 0] += wrench_ext
    return w


def motor_torques(geo, jb, jac_inv, w, rotor_qdd):
    """Motor torques per stacked-body group and cause, (C, N, 4 bodies, 4 actuators).

    ``rotor_qdd`` (C, N, 4) is the qdd each cause gives the rotors.
    """
    gen = (w[..., None, :] @ jb)[..., 0, :]             # J_b^T W_b, (C, N, 8, 4)
    grouped = np.add.reduceat(gen, _GROUP_STARTS, axis=2)
    out = np.empty(gen.shape[:2] + (4, 4))
    out[:, :, 0:3] = (grouped @ jac_inv) * (-1.0 / geo.transmission)
    out[:, :, 3] = geo.rotor_inertia * geo.transmission * rotor_qdd
    return out


def inertia_matrix(geo, jb, inertia, jac, jac_inv):
    """M with tau_acc = M xdd, (N, 4, 4)."""
    n = jb.shape[0]
    spatial = np.zeros((n, N_STACKED, 6, 6))
    spatial[..., 0:3, 0:3] = geo.masses[:, None, None] * geo.eye3
    spatial[..., 3:6, 3:6] = inertia
    gen = (jb.transpose(0, 1, 3, 2) @ spatial @ jb).sum(1)   # sum_b J_b^T M_b J_b
    return (geo.rotor_inertia * geo.transmission * jac
            + jac_inv.transpose(0, 2, 1) @ gen / geo.transmission)
