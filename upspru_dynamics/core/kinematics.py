"""
Inverse kinematics of the 3UPS-PRU robot (doc/model.md §3 and §4).

Written out on components: each value is a float (one state) or an (N,)
array (a batch), see ``vec3``. The loop over the three outer limbs runs in Python:
with floats it costs less than one numpy call, with arrays each step
covers the whole batch.

Task rates: xd = (v_z, w), xdd = (a_z, dw), xddd = (j_z, ddw), base frame.
"""


def rotation(x, y, z, w):
    """Return R (9 components, row-major) of the unit quaternion (x, y, z, w)."""
    xx, yy, zz = x * x, y * y, z * z
    xy, xz, yz, wx, wy, wz = x * y, x * z, y * z, w * x, w * y, w * z
    return (1.0 - 2.0 * (yy + zz), 2.0 * (xy - wz), 2.0 * (xz + wy),
            2.0 * (xy + wz), 1.0 - 2.0 * (xx + zz), 2.0 * (yz - wx),
            2.0 * (xz - wy), 2.0 * (yz + wx), 1.0 - 2.0 * (xx + yy))


class LimbPose:
    """One outer limb at a pose: r = R a_i, axis s, length q, c = r x s."""

    __slots__ = ('r', 's', 'q', 'inv_q', 'c')

    def __init__(self, rot, a, b, z):
        m0, m1, m2, m3, m4, m5, m6, m7, m8 = rot
        ax, ay, az = a
        self.r = r = (m0 * ax + m1 * ay + m2 * az, m3 * ax + m4 * ay + m5 * az,
                      m6 * ax + m7 * ay + m8 * az)
        lx, ly, lz = r[0] - b[0], r[1] - b[1], r[2] + z - b[2]     # L_i = p + r_i - b_i
        self.q = q = (lx * lx + ly * ly + lz * lz) ** 0.5
        self.inv_q = iq = 1.0 / q
        self.s = sx, sy, sz = lx * iq, ly * iq, lz * iq
        self.c = (r[1] * sz - r[2] * sy, r[2] * sx - r[0] * sz, r[0] * sy - r[1] * sx)


class Pose:
    """Pose-level terms: rotation, limbs, det J and (on demand) the rows of J^-T."""

    __slots__ = ('rot', 'limbs', 'det', 'dual')

    def __init__(self, geo, z, quat):
        self.rot = rot = rotation(*quat)
        (a1, b1), (a2, b2), (a3, b3) = geo.outer_points
        self.limbs = l1, l2, l3 = (LimbPose(rot, a1, b1, z), LimbPose(rot, a2, b2, z),
                                   LimbPose(rot, a3, b3, z))
        (ax, ay, az), (bx, by, bz), (cx, cy, cz) = l1.c, l2.c, l3.c
        # det J = c1 . (c2 x c3)
        self.det = ax * (by * cz - bz * cy) + ay * (bz * cx - bx * cz) + az * (bx * cy - by * cx)
        self.dual = None

    def scaled_inverse_transpose(self, k):
        """
        Rows of k J^-T, as (k, w0, w1, w2, w3): k J^-T (f, m) = (k f + w0.m, w1.m, ...).

        J^-T (f, m) = (f - sum_i s_iz l_i, l) with l_i = d_i . m, d_i the rows of
        C^-T = (c2 x c3, c3 x c1, c1 x c2) / det. J must be regular. Cached.
        """
        if self.dual is None or self.dual[0] != k:
            l1, l2, l3 = self.limbs
            (ax, ay, az), (bx, by, bz), (cx, cy, cz) = l1.c, l2.c, l3.c
            kd = k / self.det
            w1 = (kd * (by * cz - bz * cy), kd * (bz * cx - bx * cz), kd * (bx * cy - by * cx))
            w2 = (kd * (cy * az - cz * ay), kd * (cz * ax - cx * az), kd * (cx * ay - cy * ax))
            w3 = (kd * (ay * bz - az * by), kd * (az * bx - ax * bz), kd * (ax * by - ay * bx))
            u1, u2, u3 = l1.s[2], l2.s[2], l3.s[2]
            w0 = (-(u1 * w1[0] + u2 * w2[0] + u3 * w3[0]), -(u1 * w1[1] + u2 * w2[1] + u3 * w3[1]),
                  -(u1 * w1[2] + u2 * w2[2] + u3 * w3[2]))
            self.dual = (k, w0, w1, w2, w3)
        return self.dual


def inverse_condition(pose, length):
    """
    Inverse condition number of J_n = J diag(1, 1/L, 1/L, 1/L), in [0, 1].

    sigma^2 are the roots of the characteristic quartic of B = J_n J_n^T,
    whose coefficients are sums of principal minors (with G the Gram matrix of
    the rows c_i / L; the constant term det(J_n)^2 exactly). Laguerre's method,
    monotone and cubically convergent for real-rooted polynomials, finds the
    smallest root from 0 and the largest from |B|_F, 2 steps each: measured
    against LAPACK's SVD, 1e-13 absolute, 3e-11 relative down to 1e-6.
    """
    k = 1.0 / length
    kk = k * k
    l1, l2, l3 = pose.limbs
    u1, u2, u3 = l1.s[2], l2.s[2], l3.s[2]
    (ax, ay, az), (bx, by, bz), (cx, cy, cz) = l1.c, l2.c, l3.c
    g11, g22, g33 = ((ax * ax + ay * ay + az * az) * kk, (bx * bx + by * by + bz * bz) * kk,
                     (cx * cx + cy * cy + cz * cz) * kk)
    g12, g13, g23 = ((ax * bx + ay * by + az * bz) * kk, (ax * cx + ay * cy + az * cz) * kk,
                     (bx * cx + by * cy + bz * cz) * kk)
    # B = [[1, u^T], [u, u u^T + G]]
    b11, b22, b33 = u1 * u1 + g11, u2 * u2 + g22, u3 * u3 + g33
    b12, b13, b23 = u1 * u2 + g12, u1 * u3 + g13, u2 * u3 + g23
    m23 = b22 * b33 - b23 * b23
    c1 = 1.0 + b11 + b22 + b33
    c2 = g11 + g22 + g33 + (b11 * b22 - b12 * b12) + (b11 * b33 - b13 * b13) + m23
    c3 = ((g11 * g22 - g12 * g12) + (g11 * g33 - g13 * g13) + (g22 * g33 - g23 * g23)
          + b11 * m23 - b12 * (b12 * b33 - b23 * b13) + b13 * (b12 * b23 - b22 * b13))
    det_n = pose.det * k * kk
    c4 = det_n * det_n

    def laguerre(x, from_above, iterations):
        for _ in range(iterations):
            p = (((x - c1) * x + c2) * x - c3) * x + c4
            p1 = ((4.0 * x - 3.0 * c1) * x + 2.0 * c2) * x - c3
            p2 = (12.0 * x - 6.0 * c1) * x + 2.0 * c2
            root = abs(9.0 * p1 * p1 - 12.0 * p * p2) ** 0.5
            denom = p1 + root if from_above else p1 - root
            x = x - 4.0 * p / (denom + (denom == 0.0))
        return x

    lam_min = laguerre(0.0 * c1, False, 2)
    lam_max = laguerre((c1 * c1 - 2.0 * c2) ** 0.5, True, 2)   # from |B|_F >= sigma_max^2
    return (abs(lam_min) / lam_max) ** 0.5


class LimbRates:
    """
    Rates of one outer limb, accelerations and jerks split by cause (doc/model.md §3).

    Written out in components: this is the innermost hot path.
    """

    __slots__ = ('qd', 'a_acc', 'a_vel', 'sdd_acc', 'sdd_vel', 'a_vel_axial', 'sdd_vel_axial',
                 'qdd_acc', 'qdd_vel', 'qddd_jerk', 'qddd_acc', 'qddd_vel')

    def __init__(self, limb, vz, omega, omega_sq, az, alpha, jz, eps):
        """
        Rates for xd = (vz, omega), |omega|^2, xdd = (az, alpha), xddd = (jz, eps).

        ``alpha`` None: the velocity terms alone (``qd``, ``*_vel``; xdd and
        xddd unused), as the forward dynamics needs them. ``eps`` None: no
        jerk terms (the ``qddd_*`` are 0.0; ``jz`` unused), for the torque alone.
        """
        rx, ry, rz = limb.r
        sx, sy, sz = limb.s
        q, iq = limb.q, limb.inv_q
        wx, wy, wz = omega
        # w x r, and v_Ai = v_z z + w x r
        wrx, wry, wrz = wy * rz - wz * ry, wz * rx - wx * rz, wx * ry - wy * rx
        vaz = wrz + vz
        self.qd = qd = sx * wrx + sy * wry + sz * vaz
        sdx, sdy, sdz = (wrx - qd * sx) * iq, (wry - qd * sy) * iq, (vaz - qd * sz) * iq
        sd2 = sdx * sdx + sdy * sdy + sdz * sdz
        # a_Ai|vel = w x (w x r)
        avx, avy, avz = wy * wrz - wz * wry, wz * wrx - wx * wrz, wx * wry - wy * wrx
        self.a_vel = (avx, avy, avz)
        self.a_vel_axial = ka_v = sx * avx + sy * avy + sz * avz       # s . a|vel
        self.qdd_vel = qdd_v = ka_v + q * sd2
        # sdd|vel = (a|vel - qdd|vel s - 2 qd sdot) / q, with s . sdd|vel = -|sdot|^2
        t = 2.0 * qd
        self.sdd_vel = sv = ((avx - qdd_v * sx - t * sdx) * iq, (avy - qdd_v * sy - t * sdy) * iq,
                             (avz - qdd_v * sz - t * sdz) * iq)
        self.sdd_vel_axial = -sd2
        if alpha is None:
            return
        # a_Ai|acc = a_z z + dw x r; sdd|acc = (a|acc - qdd|acc s) / q, normal to s
        ux, uy, uz = alpha
        arx, ary, arz = uy * rz - uz * ry, uz * rx - ux * rz, ux * ry - uy * rx
        aaz = arz + az
        self.a_acc = (arx, ary, aaz)
        self.qdd_acc = qdd_a = sx * arx + sy * ary + sz * aaz          # also s . a|acc
        self.sdd_acc = sa = ((arx - qdd_a * sx) * iq, (ary - qdd_a * sy) * iq,
                             (aaz - qdd_a * sz) * iq)
        if eps is None:
            self.qddd_jerk = self.qddd_acc = self.qddd_vel = 0.0
            return
        # jerk of A_i: j_z z + ddw x r [jerk], 2 dw x (w x r) + w x (dw x r) [acc],
        # w x (w x (w x r)) = -|w|^2 w x r [vel]; s . (ddw x r) = ddw . c
        ex, ey, ez = eps
        cx, cy, cz = limb.c
        self.qddd_jerk = ex * cx + ey * cy + ez * cz + sz * jz
        jax = 2.0 * (uy * wrz - uz * wry) + wy * arz - wz * ary
        jay = 2.0 * (uz * wrx - ux * wrz) + wz * arx - wx * arz
        jaz = 2.0 * (ux * wry - uy * wrx) + wx * ary - wy * arx
        self.qddd_acc = (sx * jax + sy * jay + sz * jaz
                         + 3.0 * q * (sdx * sa[0] + sdy * sa[1] + sdz * sa[2]))
        self.qddd_vel = (3.0 * qd * sd2 - omega_sq * (qd - sz * vz)
                         + 3.0 * q * (sdx * sv[0] + sdy * sv[1] + sdz * sv[2]))
