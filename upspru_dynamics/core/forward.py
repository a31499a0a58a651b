"""
Forward kinematics and forward dynamics (doc/model.md §9).

Forward kinematics: q0 gives z (A0 = q0 z); the outer lengths fix the
orientation, found by Newton steps on a rotation vector dphi in {B}
(R <- exp(dphi) R) with the rows c_i = r_i x s_i of J, since
dq_i = c_i . dphi at fixed z. Several orientations give the same lengths
(yaw of either sign nearly so): the result is the one Newton reaches from
the guess, so a caller following a motion passes its last pose. Near zero
yaw the two branches meet where det J = 0: a motion that crosses it cannot
be told from its mirror by the lengths alone (the result then stays on the
branch it followed).

Forward dynamics: tau = M(x) xdd + h(x, xd), with M the inertia matrix
(acceleration cause) and h the torque at xdd = 0 (velocity, gravity,
external wrench); xdd = M^-1 (tau - h). M = (1/G) J^-T M_gen + J_m G J with
M_gen the bodies' generalized inertia in closed form, so the solve is the
symmetric positive definite A xdd = G J^T (tau - h), A = G J^T M (see
``generalized_inertia``); h's generalized force comes from ``dynamics``.

Components are floats (one state) or (N,) arrays (a batch), as in ``vec3``.
"""

import math

import numpy as np

from . import friction
from .checks import BatchSingularCheck
from .dynamics import generalized_forces
from .kinematics import inverse_condition, LimbRates, Pose
from .solution import jacobian_from_rows
from .state import Column, PlatformState, TASK_COLUMNS, WIDTH
from .trajectory import euler_to_quaternion, REFERENCE_START

#: Newton's stopping rule on the largest length residual [m], and its iteration budget.
FK_TOLERANCE = 1e-13
FK_MAX_ITERATIONS = 40
#: Largest Newton rotation step [rad] (keeps a far guess from overshooting to another branch).
FK_MAX_STEP = 0.3
#: Default guess: the reference example's start, roll -5, pitch 5, yaw 10 deg (x, y, z, w).
DEFAULT_GUESS = tuple(euler_to_quaternion(*REFERENCE_START[1:]).tolist())
_ZERO3 = (0.0, 0.0, 0.0)
_ACC_COLUMNS = TASK_COLUMNS['acceleration']
_VEL_COLUMNS = TASK_COLUMNS['velocity']
_QUATERNION = [Column.QX, Column.QY, Column.QZ, Column.QW]


# ----------------------------------------------------------------------------- kinematics
def quaternion_step(quat, rx, ry, rz):
    """exp(r) * quat for a rotation vector r = (rx, ry, rz) [rad] in {B}, normalised."""
    x, y, z, w = quat
    angle = (rx * rx + ry * ry + rz * rz) ** 0.5
    half = 0.5 * angle
    k = math.sin(half) / angle if angle > 1e-8 else 0.5 - angle * angle / 48.0
    return _times_normalised(rx * k, ry * k, rz * k, math.cos(half), x, y, z, w)


def _times_normalised(ux, uy, uz, uw, x, y, z, w):
    """Return u * q, normalised, of quaternions u and q (x, y, z, w): floats or arrays alike."""
    nx = uw * x + w * ux + uy * z - uz * y
    ny = uw * y + w * uy + uz * x - ux * z
    nz = uw * z + w * uz + ux * y - uy * x
    nw = uw * w - ux * x - uy * y - uz * z
    n = 1.0 / (nx * nx + ny * ny + nz * nz + nw * nw) ** 0.5
    return (nx * n, ny * n, nz * n, nw * n)


def actuator_kinematics(model, states):
    """
    (q, J, qd, qdd) of a batch of states: (N, 4), (N, 4, 4), (N, 4), (N, 4); the kinematics alone.

    What ``model.solve_batch`` gives for them (``q``, ``jacobian``, ``qd``,
    ``qdd``), without the dynamics and without its checks: a caller that
    solves states it made itself (``moved_states``, the payload's rows).
    """
    c = states.data.T
    z, qx, qy, qz, qw = (c[k] for k in (Column.Z, *_QUATERNION))
    k = 1.0 / np.sqrt(qx * qx + qy * qy + qz * qz + qw * qw)
    pose = Pose(model.geometry, z, (qx * k, qy * k, qz * k, qw * k))
    vz, omega = c[Column.VZ], (c[Column.WX], c[Column.WY], c[Column.WZ])
    az, alpha = c[Column.AZ], (c[Column.DWX], c[Column.DWY], c[Column.DWZ])
    w2 = omega[0] * omega[0] + omega[1] * omega[1] + omega[2] * omega[2]
    limbs = pose.limbs
    rates = [LimbRates(limb, vz, omega, w2, az, alpha, 0.0, None) for limb in limbs]
    jacobian = jacobian_from_rows(np.column_stack([v for limb in limbs
                                                   for v in (limb.s[2], *limb.c)]))
    q = np.column_stack([z] + [limb.q for limb in limbs])
    qd = np.column_stack([vz] + [r.qd for r in rates])
    qdd = np.column_stack([az] + [r.qdd_acc + r.qdd_vel for r in rates])
    return q, jacobian, qd, qdd


def moved_states(model, states, jacobian, qd, qdd, error, error_rate, error_acceleration):
    """
    ``states`` (a batch) moved to where the actuators are: q + e, qd + e', qdd + e''.

    ``jacobian`` (N, 4, 4), ``qd`` and ``qdd`` (N, 4) of the states
    (``actuator_kinematics``); ``error``, ``error_rate``,
    ``error_acceleration`` (N, 4) [m, m/s, m/s^2]: how far, how much faster
    and how much more each actuator accelerates than at the state (the
    tracking error and its derivatives). The pose moves by one Newton step
    of the forward kinematics (J^-1 e: z, and a rotation vector in {B}; q
    right to first order in e), then the twist so that the moved state's qd
    is the state's plus ``error_rate`` and the acceleration so that its qdd
    is the state's plus ``error_acceleration``, exactly, velocity-product
    terms included (J at the moved pose: ``actuator_kinematics`` twice).
    Raises ``numpy.linalg.LinAlgError`` at a singular J.
    """
    data = states.data.copy()
    step = np.linalg.solve(jacobian, np.asarray(error, dtype=float)[..., None])[..., 0]
    data[:, Column.Z] += step[:, 0]
    data[:, _QUATERNION] = _quaternion_steps(data[:, _QUATERNION], step[:, 1:])
    for columns, wanted, which in ((_VEL_COLUMNS, qd + error_rate, 2),
                                   (_ACC_COLUMNS, qdd + error_acceleration, 3)):
        moved = actuator_kinematics(model, PlatformState.from_array(data))
        data[:, columns] += np.linalg.solve(moved[1], (wanted - moved[which])[..., None])[..., 0]
    return PlatformState.from_array(data)


def _quaternion_steps(quat, r):
    """exp(r) * quat for rows of quaternions (N, 4) (x, y, z, w) and rotation vectors (N, 3)."""
    angle = np.sqrt(np.einsum('ij,ij->i', r, r))
    half = 0.5 * angle
    small = angle <= 1e-8
    k = np.where(small, 0.5 - angle * angle / 48.0, np.sin(half) / np.where(small, 1.0, angle))
    return np.column_stack(_times_normalised(r[:, 0] * k, r[:, 1] * k, r[:, 2] * k,
                                             np.cos(half), *quat.T))


def _c_inverse_times(pose, b1, b2, b3):
    """C^-1 b for C the rows c_i = r_i x s_i (b a 3-vector); J must be regular."""
    _, _, d1, d2, d3 = pose.scaled_inverse_transpose(1.0)   # columns of C^-1
    return (b1 * d1[0] + b2 * d2[0] + b3 * d3[0], b1 * d1[1] + b2 * d2[1] + b3 * d3[1],
            b1 * d1[2] + b2 * d2[2] + b3 * d3[2])


def _reach_check(geo, z, q, where):
    """Refuse outer lengths no orientation gives at height z (|b_i - A0| -+ |a_i|)."""
    for i, ((a, b), qi) in enumerate(zip(geo.outer_points, q), start=1):
        d = math.hypot(b[0], b[1], z - b[2])        # no OverflowError for a huge z
        r = (a[0] * a[0] + a[1] * a[1] + a[2] * a[2]) ** 0.5
        if not abs(d - r) <= qi <= d + r:
            raise ValueError(f'unreachable lengths: q{i} = {qi!r} m is outside '
                             f'[{abs(d - r):.6g}, {d + r:.6g}] m, the lengths any orientation '
                             f'gives at z = q0 = {z!r} m{where}')


def first_unreachable(model, q):
    """
    Return (k, problem) for the first row of ``q`` (N, 4) [m] no orientation reaches, or None.

    The batch form of the check ``forward_kinematics`` makes on each row
    (an outer length outside |b_i - A0| -+ |a_i| at z = q0).
    """
    q = np.asarray(q, dtype=float)
    z = q[:, 0]
    bad = np.zeros(q.shape[0], dtype=bool)
    for i, (a, b) in enumerate(model.geometry.outer_points, start=1):
        d = np.hypot(np.hypot(b[0], b[1]), z - b[2])
        r = math.sqrt(a[0] * a[0] + a[1] * a[1] + a[2] * a[2])
        bad |= ~((np.abs(d - r) <= q[:, i]) & (q[:, i] <= d + r))
    if not bad.any():
        return None
    k = int(np.argmax(bad))
    try:
        _reach_check(model.geometry, float(z[k]), q[k, 1:].tolist(), '')
    except ValueError as exc:
        return k, str(exc)
    return k, 'unreachable lengths'                             # pragma: no cover


def fk_one(model, q, qd, guess, where=''):
    """
    Forward kinematics of one row: (quaternion w >= 0, (vz, w) or None) [-, m/s, rad/s].

    ``q`` (4 floats) [m], ``qd`` (4 floats or None) [m/s], ``guess`` a unit
    quaternion (4 floats). Raises ``ValueError`` (``where`` is appended).
    """
    geo = model.geometry
    z = q[0]
    _reach_check(geo, z, q[1:], where)
    quat = guess
    for _ in range(FK_MAX_ITERATIONS):
        pose = Pose(geo, z, quat)
        l1, l2, l3 = pose.limbs
        e1, e2, e3 = q[1] - l1.q, q[2] - l2.q, q[3] - l3.q
        if max(abs(e1), abs(e2), abs(e3)) <= FK_TOLERANCE:
            break
        if not abs(pose.det) > 1e-300:
            raise ValueError(f'forward kinematics: singular pose met (det J = {pose.det:.3g})'
                             f'{where}')
        rx, ry, rz = _c_inverse_times(pose, e1, e2, e3)
        step = (rx * rx + ry * ry + rz * rz) ** 0.5
        if not math.isfinite(step):
            raise ValueError(f'forward kinematics: non-finite Newton step{where}')
        if step > FK_MAX_STEP:
            k = FK_MAX_STEP / step
            rx, ry, rz = rx * k, ry * k, rz * k
        quat = quaternion_step(quat, rx, ry, rz)
    else:
        raise ValueError(f'forward kinematics did not converge in {FK_MAX_ITERATIONS} '
                         f'iterations (length residual {max(abs(e1), abs(e2), abs(e3)):.3g} m)'
                         f'{where}')
    icond = inverse_condition(pose, geo.length)
    if not icond >= model.singular_tolerance:
        raise ValueError(f'forward kinematics: singular solution, inverse condition '
                         f'{icond:.3g} below {model.singular_tolerance:g} (det J = '
                         f'{pose.det:.3g}){where}')
    if quat[3] < 0.0:
        quat = (-quat[0], -quat[1], -quat[2], -quat[3])
    if qd is None:
        return quat, None
    vz = qd[0]
    omega = _c_inverse_times(pose, qd[1] - l1.s[2] * vz, qd[2] - l2.s[2] * vz,
                             qd[3] - l3.s[2] * vz)
    return quat, (vz, omega)


def _actuator_array(value, name, batch_rows=None):
    """(4,) or (N, 4) finite float array, or ValueError naming ``name``."""
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise ValueError(f'{name} is not numeric: {value!r}') from None
    if arr.ndim not in (1, 2) or arr.shape[-1] != 4 or (arr.ndim == 2 and arr.shape[0] == 0):
        raise ValueError(f'{name} must have shape (4,) or (N, 4), got {arr.shape}')
    if batch_rows is not None and arr.shape != batch_rows:
        raise ValueError(f'{name} must have shape {batch_rows}, got {arr.shape}')
    if not np.all(np.isfinite(arr)):
        row, col = np.argwhere(~np.isfinite(arr))[0] if arr.ndim == 2 else \
            (None, int(np.argmax(~np.isfinite(arr))))
        where = f' (row {row})' if row is not None else ''
        value = arr[row, col] if row is not None else arr[col]
        raise ValueError(f'{name}[{col}] is non-finite: {value}{where}')
    return arr


def forward_kinematics(model, q, qd=None, guess=None):
    """
    Platform state of actuator positions ``q`` [m] (and rates ``qd`` [m/s]); see module doc.

    One row (4,) or a batch (N, 4), each row continued from the previous
    result. ``guess``: quaternion (x, y, z, w) to start from (default
    ``DEFAULT_GUESS``). Returns a ``PlatformState`` (accelerations zero).
    """
    q = _actuator_array(q, 'q')
    if qd is not None:
        qd = _actuator_array(qd, 'qd', q.shape)
    if guess is None:
        guess = DEFAULT_GUESS
    else:
        g = np.asarray(guess, dtype=float)
        norm = float(np.sqrt(g @ g)) if g.shape == (4,) else 0.0
        if not (math.isfinite(norm) and norm > 0.0):
            raise ValueError(f'guess must be a finite non-zero quaternion (x, y, z, w), '
                             f'got {g.tolist()!r}')
        guess = tuple((g / norm).tolist())
    batch = q.ndim == 2
    rows = q.tolist() if batch else [q.tolist()]
    rates = (qd.tolist() if batch else [qd.tolist()]) if qd is not None else None
    data = np.zeros((len(rows), WIDTH))
    for k, row in enumerate(rows):
        where = f' (row {k})' if batch else ''
        quat, twist = fk_one(model, row, rates[k] if rates else None, guess, where)
        data[k, Column.Z] = row[0]
        data[k, Column.ORIENTATION] = quat
        if twist is not None:
            data[k, Column.VZ] = twist[0]
            data[k, Column.ANGULAR_VELOCITY] = twist[1]
        guess = quat
    return PlatformState.from_array(data if batch else data[0])


# ----------------------------------------------------------------------------- dynamics
def generalized_inertia(geo, pose):
    """
    Return A = M_gen + J_m G^2 J^T J (4 x 4 symmetric: 10 entries a00, a01, ..., a33).

    M_gen is the generalized inertia of the bodies (kinetic energy
    xd^T M_gen xd / 2), so that M = (1/G) J^-T M_gen + J_m G J and
    A xdd = G J^T (tau - h). Closed form: the two struts of outer limb i
    reduce to the force f_i = -(mu_i a_i + nu_i (s_i . a_i) s_i) at A_i
    (``dynamics.strut_forces`` at xd = g = 0), a_i = J_Ai xdd with
    J_Ai = [z | -[r_i]x], so limb i adds mu_i J_Ai^T J_Ai + nu_i j_i j_i^T
    (j_i = (s_iz, c_i), row i of J); the platform m_p J_c^T J_c + R I R^T
    (c = R r_c) and the central strut m_u on a00.
    """
    rotor = geo.rotor_inertia * geo.transmission * geo.transmission
    k_base, k_plat, mu_eu, m_u = geo.k_base, geo.k_plat, geo.mu_eu, geo.m_plat_strut
    if geo.com_offset:
        c = _mat_vec(pose.rot, geo.platform_com)
    else:
        c = _ZERO3
    a = _point_inertia(geo.m_platform, c, 0.0)
    a[0] = a[0] + m_u + rotor
    m = pose.rot
    if geo.platform_tensor is None:
        i0, i1, i2 = geo.platform_inertia
        # R diag(I) R^T, upper triangle
        a[4] = a[4] + m[0] * m[0] * i0 + m[1] * m[1] * i1 + m[2] * m[2] * i2
        a[5] = a[5] + m[0] * m[3] * i0 + m[1] * m[4] * i1 + m[2] * m[5] * i2
        a[6] = a[6] + m[0] * m[6] * i0 + m[1] * m[7] * i1 + m[2] * m[8] * i2
        a[7] = a[7] + m[3] * m[3] * i0 + m[4] * m[4] * i1 + m[5] * m[5] * i2
        a[8] = a[8] + m[3] * m[6] * i0 + m[4] * m[7] * i1 + m[5] * m[8] * i2
        a[9] = a[9] + m[6] * m[6] * i0 + m[7] * m[7] * i1 + m[8] * m[8] * i2
    else:
        t = geo.platform_tensor
        # B = R I (rows), then R I R^T = B R^T, upper triangle
        b = [m[3 * r] * t[c] + m[3 * r + 1] * t[3 + c] + m[3 * r + 2] * t[6 + c]
             for r in range(3) for c in range(3)]
        n = 4
        for r in range(3):
            for c in range(r, 3):
                a[n] = a[n] + (b[3 * r] * m[3 * c] + b[3 * r + 1] * m[3 * c + 1]
                               + b[3 * r + 2] * m[3 * c + 2])
                n += 1
    for limb in pose.limbs:
        iq = limb.inv_q
        gamma = (mu_eu - (k_base + k_plat) * iq) * iq        # (kb + cd) / q of strut_forces
        mu = m_u - mu_eu * iq - gamma
        nu = gamma + mu_eu * iq + rotor
        p = _point_inertia(mu, limb.r, 0.0)
        # + nu j j^T, j = (s_z, c), upper triangle row by row (written out: the plant's
        # hot path, 4 times a step)
        sz, (cx, cy, cz) = limb.s[2], limb.c
        n0, n1, n2, n3 = nu * sz, nu * cx, nu * cy, nu * cz
        a = [a[0] + p[0] + n0 * sz, a[1] + p[1] + n0 * cx, a[2] + p[2] + n0 * cy,
             a[3] + p[3] + n0 * cz, a[4] + p[4] + n1 * cx, a[5] + p[5] + n1 * cy,
             a[6] + p[6] + n1 * cz, a[7] + p[7] + n2 * cy, a[8] + p[8] + n2 * cz,
             a[9] + p[9] + n3 * cz]
    return a


def _mat_vec(m, v):
    return (m[0] * v[0] + m[1] * v[1] + m[2] * v[2], m[3] * v[0] + m[4] * v[1] + m[5] * v[2],
            m[6] * v[0] + m[7] * v[1] + m[8] * v[2])


def _point_inertia(mass, r, zero):
    """Upper triangle of mass J_r^T J_r, J_r = [z | -[r]x] (a point at r from A0)."""
    rx, ry, rz = r
    return [mass + zero, mass * ry, -mass * rx, zero * rx,
            mass * (ry * ry + rz * rz), -mass * rx * ry, -mass * rx * rz,
            mass * (rx * rx + rz * rz), -mass * ry * rz, mass * (rx * rx + ry * ry)]


def solve_symmetric4(a, b):
    """
    Solve A x = b for A symmetric positive definite (upper triangle, 10) and b (4).

    Cholesky on components (floats or (N,) arrays): no pivoting needed.
    """
    a00, a01, a02, a03, a11, a12, a13, a22, a23, a33 = a
    l00 = a00 ** 0.5
    i00 = 1.0 / l00
    l10, l20, l30 = a01 * i00, a02 * i00, a03 * i00
    l11 = (a11 - l10 * l10) ** 0.5
    i11 = 1.0 / l11
    l21, l31 = (a12 - l20 * l10) * i11, (a13 - l30 * l10) * i11
    l22 = (a22 - l20 * l20 - l21 * l21) ** 0.5
    i22 = 1.0 / l22
    l32 = (a23 - l30 * l20 - l31 * l21) * i22
    i33 = 1.0 / (a33 - l30 * l30 - l31 * l31 - l32 * l32) ** 0.5
    y0 = b[0] * i00
    y1 = (b[1] - l10 * y0) * i11
    y2 = (b[2] - l20 * y0 - l21 * y1) * i22
    y3 = (b[3] - l30 * y0 - l31 * y1 - l32 * y2) * i33
    x3 = y3 * i33
    x2 = (y2 - l32 * x3) * i22
    x1 = (y1 - l21 * x2 - l31 * x3) * i11
    x0 = (y0 - l10 * x1 - l20 * x2 - l30 * x3) * i00
    return x0, x1, x2, x3


def task_acceleration(geo, pose, vz, omega, tau, wrench):
    """
    Task acceleration (a_z, dwx, dwy, dwz) [m/s^2, rad/s^2] under motor torques ``tau`` [N m].

    A xdd = G J^T (tau - tau_f) + Q_h - J_m G^2 J^T qdd_vel, with Q_h the
    generalized force at xdd = 0 (velocity, gravity, ``wrench``) of
    ``dynamics`` and tau_f the actuators' friction at the current rates: the
    same as xdd = M^-1 (tau - h - tau_f) without inverting J. Components are floats
    or (N,) arrays; no input checks (J must be regular).
    """
    w2 = omega[0] * omega[0] + omega[1] * omega[1] + omega[2] * omega[2]
    rates = [LimbRates(limb, vz, omega, w2, None, None, None, None) for limb in pose.limbs]
    q_h = generalized_forces(geo, pose, rates, omega, None, True, wrench, by_group=False)
    g = geo.transmission
    kr = geo.rotor_inertia * g * g
    if geo.friction is not None:                 # the drives' torque less the friction's
        tau_f = friction.torques(geo.friction, g, (vz,) + tuple(rt.qd for rt in rates))
        tau = [t - f for t, f in zip(tau, tau_f)]
    b0 = g * tau[0] + q_h[0]
    b1, b2, b3 = q_h[1], q_h[2], q_h[3]
    for limb, rt, t in zip(pose.limbs, rates, tau[1:]):
        u = g * t - kr * rt.qdd_vel              # row i of J^T times this
        cx, cy, cz = limb.c
        b0 = b0 + limb.s[2] * u
        b1, b2, b3 = b1 + cx * u, b2 + cy * u, b3 + cz * u
    return solve_symmetric4(generalized_inertia(geo, pose), (b0, b1, b2, b3))


def _wrench(c):
    """(f_ext, n_ext) of state components ``c``, or None when all zero."""
    applied = c[Column.FX:Column.MZ + 1]
    loaded = any(x.any() for x in applied) if type(c[Column.Z]) is not float else any(applied)
    return ((applied[0], applied[1], applied[2]), (applied[3], applied[4], applied[5])) \
        if loaded else None


def forward_dynamics(model, state, tau):
    """
    Copy of ``state`` with the task acceleration that motor torques ``tau`` [N m] cause.

    Its accelerations and jerks are ignored (set to zero in the copy but for
    the new acceleration); its external wrench acts. One state with ``tau``
    (4,), or a batch with ``tau`` (N, 4). Raises ``ValueError`` as ``solve``.
    """
    data = state.data
    n = None if data.ndim == 1 else data.shape[0]
    tau = _actuator_array(tau, 'tau', (4,) if n is None else (n, 4))
    out = state.copy()
    work = out.data
    work[..., Column.LINEAR_ACCELERATION.start:Column.ANGULAR_JERK.stop] = 0.0
    geo = model.geometry
    if n is None:
        values = work.tolist()
        model.checks.one(values, work)
        c = values
    else:
        if n == 0:
            raise ValueError('forward_dynamics() got an empty batch')
        model.checks.rows(work)
        c = list(np.ascontiguousarray(work.T))
    qx, qy, qz, qw = c[Column.QX], c[Column.QY], c[Column.QZ], c[Column.QW]
    k = 1.0 / (qx * qx + qy * qy + qz * qz + qw * qw) ** 0.5
    pose = Pose(geo, c[Column.Z], (qx * k, qy * k, qz * k, qw * k))
    with np.errstate(all='ignore'):
        icond = inverse_condition(pose, geo.length)
    if n is None:
        model.checks.singular(pose.det, icond)
    else:
        BatchSingularCheck(model.singular_tolerance, 0)(pose.det, icond)
    omega = (c[Column.WX], c[Column.WY], c[Column.WZ])
    torques = tau.tolist() if n is None else list(tau.T)
    with np.errstate(all='ignore'):
        xdd = task_acceleration(geo, pose, c[Column.VZ], omega, torques, _wrench(c))
    xdd = np.array(xdd) if n is None else np.stack(xdd, axis=-1)
    if not np.all(np.isfinite(xdd)):
        row = '' if n is None else f' (row {int(np.argmax(~np.isfinite(xdd).all(-1)))})'
        raise ValueError(f'non-finite result (input values too large){row}')
    work[..., _ACC_COLUMNS] = xdd
    return out
