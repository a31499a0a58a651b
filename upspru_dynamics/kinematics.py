"""Inverse kinematics of the 3UPS-PRU robot (MODEL.md sections 3 and 4).

Free functions over arrays with a leading batch dimension N; one state is
N = 1. Task vectors are x = (z, rotation), rates (v_z, w), (a_z, dw),
(j_z, ddw). Limb axis: the three outer (UPS) limbs 1..3; actuator axis 0..3.
No Python loops over limbs or samples: every step is one numpy call.
"""

import numpy as np

#: v @ SKEW is skew(v) flattened row-major: skew(v) @ u == cross(v, u).
SKEW = np.zeros((3, 9))
for _i, _j, _k in ((0, 1, 2), (1, 2, 0), (2, 0, 1)):
    SKEW[_k, 3 * _i + _j] = -1.0
    SKEW[_k, 3 * _j + _i] = 1.0
SKEW.setflags(write=False)

#: Quaternion (x, y, z, w) outer product (16,) @ QUAT_TO_R (16, 9) = R flattened row-major.
QUAT_TO_R = np.zeros((4, 4, 9))
_x, _y, _z, _w = range(4)
for (_r, _c), _terms in {
    (0, 0): ((_x, _x, 1), (_y, _y, -1), (_z, _z, -1), (_w, _w, 1)),
    (1, 1): ((_x, _x, -1), (_y, _y, 1), (_z, _z, -1), (_w, _w, 1)),
    (2, 2): ((_x, _x, -1), (_y, _y, -1), (_z, _z, 1), (_w, _w, 1)),
    (0, 1): ((_x, _y, 2), (_z, _w, -2)), (1, 0): ((_x, _y, 2), (_z, _w, 2)),
    (0, 2): ((_x, _z, 2), (_y, _w, 2)), (2, 0): ((_x, _z, 2), (_y, _w, -2)),
    (1, 2): ((_y, _z, 2), (_x, _w, -2)), (2, 1): ((_y, _z, 2), (_x, _w, 2)),
}.items():
    for _a, _b, _coef in _terms:
        QUAT_TO_R[_a, _b, 3 * _r + _c] += _coef
QUAT_TO_R = QUAT_TO_R.reshape(16, 9)
QUAT_TO_R.setflags(write=False)


def cross(a, b):
    """Cross product over the last axis (faster than np.cross for small stacks)."""
    return (a[..., :, None] * b[..., None, :]).reshape(a.shape[:-1] + (9,)) @ _CROSS


_CROSS = np.zeros((3, 3, 3))
for _i, _j, _k in ((0, 1, 2), (1, 2, 0), (2, 0, 1)):
    _CROSS[_i, _j, _k] = 1.0
    _CROSS[_j, _i, _k] = -1.0
_CROSS = _CROSS.reshape(9, 3)
_CROSS.setflags(write=False)


def skew(v):
    """Skew matrices of a stack of 3-vectors: (..., 3) -> (..., 3, 3)."""
    return (v @ SKEW).reshape(v.shape[:-1] + (3, 3))


class PoseTerms:
    """Everything that depends on the pose only (the link Jacobians)."""

    __slots__ = ('rotation', 'r', 'r_com', 's', 'q', 'skew_s', 'jacobian',
                 'limb_point_jacobian', 'axis_rate_jacobian', 'strut_rate_jacobian', 'outer_ss')


def pose_terms(geo, z, quat, with_rates=True):
    """Position-level terms for A0 at height z [m] (N,), unit quaternion (N, 4).

    ``geo`` is the model's precomputed geometry (see ``RobotModel``).
    Without ``with_rates`` only q, s and the Jacobian are formed.
    """
    n = z.shape[0]
    pt = PoseTerms()
    mapped = (quat[:, :, None] * quat[:, None, :]).reshape(n, 16) @ geo.quat_map
    pt.rotation = mapped[:, :9].reshape(n, 3, 3)
    pt.r = mapped[:, 9:18].reshape(n, 3, 3)       # r_i = R a_i, limbs 1..3
    pt.r_com = mapped[:, 18:21]                    # R r_c
    leg = pt.r - geo.outer_base                    # L_i = p + r_i - b_i
    leg[:, :, 2] += z[:, None]
    pt.q = np.sqrt((leg * leg).sum(-1))            # (N, 3)
    pt.s = leg / pt.q[..., None]
    skew_r = skew(pt.r)                            # (N, 3, 3, 3)
    jac = np.zeros((n, 4, 4))
    jac[:, 0, 0] = 1.0
    jac[:, 1:, 0] = pt.s[..., 2]
    jac[:, 1:, 1:] = (skew_r @ pt.s[..., None])[..., 0]   # c_i = r_i x s_i
    pt.jacobian = jac
    if not with_rates:
        return pt
    # v_Ai = [z | -skew(r_i)] xd ; sdot_i = (E - s s^T) v_Ai / q_i ; w_i = s_i x sdot_i
    jac_a = np.empty((n, 3, 3, 4))
    jac_a[..., 0] = geo.unit_z
    jac_a[..., 1:] = -skew_r
    pt.outer_ss = pt.s[..., :, None] * pt.s[..., None, :]
    pt.limb_point_jacobian = jac_a
    pt.axis_rate_jacobian = ((geo.eye3 - pt.outer_ss) @ jac_a) / pt.q[..., None, None]
    pt.skew_s = skew(pt.s)
    pt.strut_rate_jacobian = pt.skew_s @ pt.axis_rate_jacobian
    return pt


class RateTerms:
    """Velocity, acceleration and jerk level terms, split by cause."""

    __slots__ = ('qd', 'qdd_acc', 'qdd_vel', 'qddd_jerk', 'qddd_acc', 'qddd_vel',
                 'sdot', 'sdd_vel', 'a_limb_vel', 'strut_alpha_vel', 'omega_skew')


def rate_terms(pt, rates):
    """Actuator rates for task rates ``rates`` (N, 4, 3): columns xd, xdd, xddd.

    qdd = qdd_acc + qdd_vel and qddd = qddd_jerk + qddd_acc + qddd_vel (MODEL.md 3).
    """
    rt = RateTerms()
    n = rates.shape[0]
    jx = pt.jacobian @ rates                       # (N, 4, 3): qd, J xdd, J xddd
    ax = pt.limb_point_jacobian @ rates[:, None]   # (N, 3, 3, 3): v_A, a_A|acc, j_A|jerk
    sx = pt.axis_rate_jacobian @ rates[:, None, :, :2]   # sdot, sdd|acc
    rt.qd = jx[..., 0]
    v_limb, a_limb_acc, j_limb_jerk = ax[..., 0], ax[..., 1], ax[..., 2]
    sdot, sdd_acc = sx[..., 0], sx[..., 1]
    omega_skew = skew(rates[:, 1:, 0])             # (N, 3, 3)
    alpha_skew = skew(rates[:, 1:, 1])
    w_r = v_limb.copy()                            # w x r_i
    w_r[..., 2] -= rates[:, None, 0, 0]
    a_r = a_limb_acc.copy()                        # dw x r_i
    a_r[..., 2] -= rates[:, None, 0, 1]
    omega_skew_t = omega_skew.transpose(0, 2, 1)
    a_limb_vel = w_r @ omega_skew_t                # w x (w x r_i)
    q, s = pt.q, pt.s
    qd_out = rt.qd[:, 1:, None]
    sdot2 = (sdot * sdot).sum(-1)
    qdd_vel = (s * a_limb_vel).sum(-1) + q * sdot2
    sdd_vel = (a_limb_vel - qdd_vel[..., None] * s - 2.0 * qd_out * sdot) / q[..., None]
    # jerk of A_i beyond J xddd: 2 dw x (w x r) + w x (dw x r) [acc] and w x (w x (w x r)) [vel]
    j_limb_acc = 2.0 * (w_r @ alpha_skew.transpose(0, 2, 1)) + a_r @ omega_skew_t
    j_limb_vel = a_limb_vel @ omega_skew_t
    rt.qdd_acc = jx[..., 1]
    rt.qdd_vel = np.zeros((n, 4))
    rt.qdd_vel[:, 1:] = qdd_vel
    rt.qddd_jerk = jx[..., 2]
    rt.qddd_acc = np.zeros((n, 4))
    rt.qddd_acc[:, 1:] = (s * j_limb_acc).sum(-1) + 3.0 * q * (sdot * sdd_acc).sum(-1)
    rt.qddd_vel = np.zeros((n, 4))
    rt.qddd_vel[:, 1:] = ((s * j_limb_vel).sum(-1) + 3.0 * qd_out[..., 0] * sdot2
                          + 3.0 * q * (sdot * sdd_vel).sum(-1))
    rt.sdot = sdot
    rt.sdd_vel = sdd_vel
    rt.a_limb_vel = a_limb_vel
    rt.strut_alpha_vel = (pt.skew_s @ sdd_vel[..., None])[..., 0]   # s x sdd|vel
    rt.omega_skew = omega_skew
    return rt


def singularity_measures(jacobian, column_scale):
    """det J and the inverse condition number of J diag(column_scale), in [0, 1]."""
    sv = np.linalg.svd(jacobian * column_scale, compute_uv=False)
    return np.linalg.det(jacobian), sv[:, -1] / sv[:, 0]
