"""
Inverse rigid-body dynamics by virtual work (doc/model.md §5).

    tau = J_m G qdd - (1/G) J^-T sum_b J_b^T (F_b, N_b)

Each body's J_b^T (F_b, N_b) is formed in closed form: the two struts of an
outer limb move with A_i (axis rate sdot = (E - s s^T) v_Ai / q, no spin about
s), so their virtual work equals that of one force f at A_i, whose generalized
force is (f_z, r_i x f). Components are floats or (N,) arrays (see ``vec3``).

The split by cause is the one function ``generalized_forces`` with the other
inputs zeroed (None): acceleration (xd = g = f_ext = 0), velocity (xdd = g =
f_ext = 0), gravity, external wrench.
"""

from .vec3 import add, axpy, cross, mat_vec, scale, sub

BODIES = ('platform', 'platform_strut', 'base_strut', 'rotor')
CAUSES = ('acceleration', 'velocity', 'gravity', 'external')


def strut_forces(geo, limb, a, sdd, ka, ks, gravity):
    """
    Reduce a limb's base and platform strut (inertia, weight) to forces at A_i.

    ``a`` acceleration of A_i and ``sdd`` of the axis s_i (both None: zero),
    with their axial components ``ka`` = s . a and ``ks`` = s . sdd (known from
    the kinematics; None: 0); ``gravity`` whether the weights act. Base strut:
    F = m_d (g - e_d sdd), N = -It_d s x sdd; platform strut: F = m_u (g - a +
    e_u sdd), N = -It_u s x sdd. With P = E - s s^T and K_d, K_u the struts'
    inertias about b_i and A_i:
    f_base = (m_d e_d P g - K_d P sdd) / q,
    f_plat = m_u (g - a + e_u sdd) - (m_u e_u (P g - P a) + K_u P sdd) / q.
    Returns (f_base, f_plat); call with something non-zero.
    """
    sx, sy, sz = limb.s
    iq = limb.inv_q
    g = geo.gravity
    if a is None:                                   # weights alone
        gs = g * sz
        pgx, pgy, pgz = gs * sx, gs * sy, gs * sz - g                     # P g_vec
        kb = geo.md_ed * iq
        ku = -geo.mu_eu * iq
        return ((kb * pgx, kb * pgy, kb * pgz),
                (ku * pgx, ku * pgy, ku * pgz - geo.m_plat_strut * g))
    ax, ay, az = a
    if gravity:                 # on the platform strut the weight acts as an upward g of A_i
        az = az + g
        ka = ka + sz * g
    dx, dy, dz = sdd                                 # P sdd = sdd - ks s, P a = a - ka s
    kb = -geo.k_base * iq
    if ks is None:                                   # sdd normal to s (acceleration cause)
        f_base = (kb * dx, kb * dy, kb * dz)
    else:
        kbs = kb * ks
        f_base = (kb * dx - kbs * sx, kb * dy - kbs * sy, kb * dz - kbs * sz)
    if gravity:
        gs = geo.md_ed * iq * g
        f_base = (f_base[0] + gs * sz * sx, f_base[1] + gs * sz * sy,
                  f_base[2] + gs * (sz * sz - 1.0))
    # f_plat = m_u e_u sdd - m_u a + (m_u e_u / q) P a - (K_u / q) P sdd, regrouped
    c2, c3 = geo.mu_eu * iq, geo.k_plat * iq
    cd, ca = geo.mu_eu - c3, c2 - geo.m_plat_strut
    cs = -c2 * ka if ks is None else c3 * ks - c2 * ka
    f_plat = (cd * dx + ca * ax + cs * sx, cd * dy + ca * ay + cs * sy,
              cd * dz + ca * az + cs * sz)
    return f_base, f_plat


def _at_point(forces, limbs):
    """Generalized force (F_z, M) of forces f_i applied at the platform points A_i."""
    total = None
    for (fx, fy, fz), limb in zip(forces, limbs):
        rx, ry, rz = limb.r
        gen = (fz, ry * fz - rz * fy, rz * fx - rx * fz, rx * fy - ry * fx)
        total = gen if total is None else (total[0] + gen[0], total[1] + gen[1],
                                           total[2] + gen[2], total[3] + gen[3])
    return total


def _tensor_times(rot, tensor, v):
    """R I R^T v for I a full tensor in {P} (9 components, row-major)."""
    m, t = rot, tensor
    x, y, z = v
    ux = m[0] * x + m[3] * y + m[6] * z
    uy = m[1] * x + m[4] * y + m[7] * z
    uz = m[2] * x + m[5] * y + m[8] * z
    tx = t[0] * ux + t[1] * uy + t[2] * uz
    ty = t[3] * ux + t[4] * uy + t[5] * uz
    tz = t[6] * ux + t[7] * uy + t[8] * uz
    return (m[0] * tx + m[1] * ty + m[2] * tz,
            m[3] * tx + m[4] * ty + m[5] * tz,
            m[6] * tx + m[7] * ty + m[8] * tz)


def _inertia_times(rot, inertia, v):
    """R diag(inertia) R^T v: the platform's inertia in {B} applied to v."""
    m = rot
    x, y, z = v
    tx = (m[0] * x + m[3] * y + m[6] * z) * inertia[0]
    ty = (m[1] * x + m[4] * y + m[7] * z) * inertia[1]
    tz = (m[2] * x + m[5] * y + m[8] * z) * inertia[2]
    return (m[0] * tx + m[1] * ty + m[2] * tz,
            m[3] * tx + m[4] * ty + m[5] * tz,
            m[6] * tx + m[7] * ty + m[8] * tz)


def platform_force(geo, pose, omega, xdd, gravity, wrench):
    """
    Generalized force of the platform: (F_z, c x F + N), c = R r_c the COM.

    F = m_p (g - a_c) + f_ext, N = -I dw - w x I w + n_ext, with
    a_c = a_z z + dw x c + w x (w x c); None inputs are zero.
    """
    com = mat_vec(pose.rot, geo.platform_com) if geo.com_offset else None
    force = (0.0, 0.0, 0.0)
    moment = (0.0, 0.0, 0.0)
    if geo.platform_tensor is None:
        times, inertia = _inertia_times, geo.platform_inertia
    else:
        times, inertia = _tensor_times, geo.platform_tensor
    if xdd is not None:
        az, alpha = xdd
        acc = (0.0, 0.0, az) if com is None else add((0.0, 0.0, az), cross(alpha, com))
        force = scale(-geo.m_platform, acc)
        moment = scale(-1.0, times(pose.rot, inertia, alpha))
    if omega is not None:
        moment = sub(moment, cross(omega, times(pose.rot, inertia, omega)))
        if com is not None:
            force = axpy(-geo.m_platform, cross(omega, cross(omega, com)), force)
    if gravity:
        force = (force[0], force[1], force[2] - geo.m_platform * geo.gravity)
    if wrench is not None:
        force = add(force, wrench[0])
        moment = add(moment, wrench[1])
    if com is not None:
        moment = add(moment, cross(com, force))
    return (force[2],) + moment


def generalized_forces(geo, pose, rates, omega, xdd, gravity, wrench, by_group=True):
    """
    J_b^T (F_b, N_b) summed per body group: (platform, platform_strut, base_strut).

    ``omega`` the angular velocity (None: xd = 0; the limb rates hold the
    velocity products), ``xdd`` = (a_z, dw) (None: 0), ``gravity`` bool,
    ``wrench`` = (f_ext, n_ext) at the platform COM (None: 0). Without
    ``by_group`` the one sum over all bodies.
    """
    base, plat = [], []
    for limb, rt in zip(pose.limbs, rates):
        if xdd is not None and omega is not None:
            (a0, a1, a2), (v0, v1, v2) = rt.a_acc, rt.a_vel
            (d0, d1, d2), (e0, e1, e2) = rt.sdd_acc, rt.sdd_vel
            a, sdd = (a0 + v0, a1 + v1, a2 + v2), (d0 + e0, d1 + e1, d2 + e2)
            ka, ks = rt.qdd_acc + rt.a_vel_axial, rt.sdd_vel_axial
        elif xdd is not None:                        # s . sdd|acc = 0, s . a|acc = qdd|acc
            a, sdd, ka, ks = rt.a_acc, rt.sdd_acc, rt.qdd_acc, None
        elif omega is not None:
            a, sdd, ka, ks = rt.a_vel, rt.sdd_vel, rt.a_vel_axial, rt.sdd_vel_axial
        elif gravity:
            a = sdd = ka = ks = None
        else:
            break
        f_base, f_plat = strut_forces(geo, limb, a, sdd, ka, ks, gravity)
        if by_group:
            base.append(f_base)
            plat.append(f_plat)
        else:
            plat.append((f_base[0] + f_plat[0], f_base[1] + f_plat[1], f_base[2] + f_plat[2]))
    # the central limb's platform strut translates with A0: F_z = m_u (-g - a_z)
    central = -geo.m_plat_strut * ((geo.gravity if gravity else 0.0)
                                   + (xdd[0] if xdd is not None else 0.0))
    zero = (0.0, 0.0, 0.0, 0.0)
    q_plat = _at_point(plat, pose.limbs) if plat else zero
    q_plat = (q_plat[0] + central,) + q_plat[1:]
    q_platform = platform_force(geo, pose, omega, xdd, gravity, wrench)
    if not by_group:
        return (q_platform[0] + q_plat[0], q_platform[1] + q_plat[1],
                q_platform[2] + q_plat[2], q_platform[3] + q_plat[3])
    return q_platform, q_plat, _at_point(base, pose.limbs) if base else zero


def group_torques(geo, pose, gen):
    """Motor torques -(1/G) J^-T gen [N m] for one generalized force gen = (F_z, M)."""
    k, w0, w1, w2, w3 = pose.scaled_inverse_transpose(-1.0 / geo.transmission)
    f, mx, my, mz = gen
    return (k * f + w0[0] * mx + w0[1] * my + w0[2] * mz,
            w1[0] * mx + w1[1] * my + w1[2] * mz,
            w2[0] * mx + w2[1] * my + w2[2] * mz,
            w3[0] * mx + w3[1] * my + w3[2] * mz)


def motor_torques(geo, pose, rates, qdd_acc, qdd_vel, xd, xdd, wrench, parts):
    """
    Motor torques [N m]: 64 cells (body, cause, actuator) or, without parts, 4 totals.

    ``qdd_acc``, ``qdd_vel``: the actuators' acceleration parts (4 each), for
    the rotors' J_m G qdd.
    """
    omega = xd[1]
    rotor = geo.rotor_inertia * geo.transmission
    if not parts:
        tau = group_torques(geo, pose, generalized_forces(geo, pose, rates, omega, xdd, True,
                                                          wrench, by_group=False))
        t0, t1, t2, t3 = tau
        return (t0 + rotor * (qdd_acc[0] + qdd_vel[0]), t1 + rotor * (qdd_acc[1] + qdd_vel[1]),
                t2 + rotor * (qdd_acc[2] + qdd_vel[2]), t3 + rotor * (qdd_acc[3] + qdd_vel[3]))
    zero = (0.0, 0.0, 0.0, 0.0)
    by_cause = [generalized_forces(geo, pose, rates, None, xdd, False, None),
                generalized_forces(geo, pose, rates, omega, None, False, None),
                generalized_forces(geo, pose, rates, None, None, True, None),
                (zero if wrench is None else
                 platform_force(geo, pose, None, None, False, wrench), zero, zero)]
    rotor_cells = [tuple(rotor * x for x in qdd_acc), tuple(rotor * x for x in qdd_vel),
                   zero, zero]
    cells = []
    for group in range(3):
        for cause in range(4):
            gen = by_cause[cause][group]
            cells.extend(zero if gen is zero else group_torques(geo, pose, gen))
    for cause in range(4):
        cells.extend(rotor_cells[cause])
    return cells
