"""
The dynamics as linear in its parameters: tau = Y(x, xd, xdd) pi (doc/model.md §11).

``PARAMETER_NAMES`` lists the p = 25 standard parameters, in this order:

- the platform: ``mass`` m_p, first moments ``mx, my, mz`` = m_p r_c in {P},
  and its inertia tensor about A0 in {P}, ``ixx, ixy, ixz, iyy, iyz, izz``
  (tensor entries: I_A0 = I_c + m_p (|r_c|^2 E - r_c r_c^T));
- per strut kind (``platform_strut``, then ``base_strut``; all limbs of a
  kind share them): ``mass``, ``first_moment`` (mass times the COM's
  distance from the strut's joint end along the strut: m_u e_u from A_i,
  m_d e_d from b_i) and ``inertia``, the transverse inertia about that
  joint end (I_t + m e^2);
- ``rotor_inertia`` J_m;
- ``friction.coulomb0..3`` F_c,i and ``friction.viscous0..3`` F_v,i.

Y is derived from the virtual-work equations (``dynamics``): every body's
generalized force is a sum of kinematic terms each times one parameter, and
tau = -(1/G) J^-T Q + J_m G qdd + tau_f. Each column of Y is the torque of
its parameter alone: the platform's through (F_z, moment about A0) with the
Newton-Euler equations about the moving point A0, a strut's reduced to a
force at A_i (its axis moves with A_i), the friction's tanh(G qd / w_s) and
G qd on its own actuator. The smoothing speed w_s is a fixed configuration
value (not a parameter). The external wrench's moment arm is the COM, not
linear in the parameters: ``regressor`` refuses a state that carries one.

Base parameters (``base_parameters``): the columns of Y are not independent
on this mechanism; see its docstring and doc/model.md.

Components are floats (one state) or (N,) arrays (a batch), as in ``vec3``.
"""

import numpy as np

from . import friction
from .checks import BatchSingularCheck
from .consistency import standard as rigid_body
from .kinematics import inverse_condition, LimbRates, Pose
from .state import Column

#: The standard parameters, the columns of Y, in order.
PARAMETER_NAMES = (
    'platform.mass', 'platform.mx', 'platform.my', 'platform.mz',
    'platform.ixx', 'platform.ixy', 'platform.ixz', 'platform.iyy', 'platform.iyz',
    'platform.izz',
    'platform_strut.mass', 'platform_strut.first_moment', 'platform_strut.inertia',
    'base_strut.mass', 'base_strut.first_moment', 'base_strut.inertia',
    'rotor_inertia',
) + friction.NAMES
#: Index of each standard parameter in ``PARAMETER_NAMES``.
INDEX = {name: k for k, name in enumerate(PARAMETER_NAMES)}
P = len(PARAMETER_NAMES)
#: The friction's columns of Y (``core.friction.regressor``'s block).
FRICTION = slice(INDEX[friction.NAMES[0]], INDEX[friction.NAMES[-1]] + 1)
#: Where each body's (or coefficient set's) standard parameters sit in pi.
PLATFORM = slice(INDEX['platform.mass'], INDEX['platform.izz'] + 1)
PLATFORM_STRUT = slice(INDEX['platform_strut.mass'], INDEX['platform_strut.inertia'] + 1)
BASE_STRUT = slice(INDEX['base_strut.mass'], INDEX['base_strut.inertia'] + 1)
ROTOR = slice(INDEX['rotor_inertia'], INDEX['rotor_inertia'] + 1)
_CHUNK = 8192  # batch rows per pass (the (N,) temporaries stay in cache)
_WRENCH = Column.WRENCH


def parameter_vector(parameters):
    """
    Return the standard parameters pi (25,) of ``RobotParameters`` (``PARAMETER_NAMES``).

    With them ``Y @ pi`` equals ``RobotModel.solve(state).tau`` to round-off.
    """
    p = parameters
    m_u, e_u = p.platform_strut_mass, p.platform_strut_com_offset
    m_d, e_d = p.base_strut_mass, p.base_strut_com_offset
    return np.concatenate([
        rigid_body(p.platform_mass, p.platform_com, p.platform_inertia_tensor),
        [m_u, m_u * e_u, p.platform_strut_inertia[0] + m_u * e_u * e_u],
        [m_d, m_d * e_d, p.base_strut_inertia[0] + m_d * e_d * e_d],
        [p.rotor_inertia], p.friction.values()])


def regressor(model, state):
    """
    (Y, names): tau = Y @ pi for a ``PlatformState`` (one, or a batch).

    Y is (4, 25) for one state, (N, 4, 25) for a batch; ``names`` is
    ``PARAMETER_NAMES``; ``model`` gives the geometry, G, g and the friction's
    smoothing speed (its masses and inertias do not enter Y). The state is
    checked as ``RobotModel.solve`` checks it (``ValueError`` naming the
    field, the row of a batch; singular poses refused); a non-zero external
    wrench is refused too. Jerks are not used.
    """
    data = state.data
    if data.ndim == 1:
        values = data.tolist()
        model.checks.one(values, data)
        _refuse_wrench(values[_WRENCH], '')
        return np.array(_columns(model, values, model.checks.singular)).reshape(4, P), \
            PARAMETER_NAMES
    if data.ndim != 2 or data.shape[0] == 0:
        raise ValueError('regressor() takes one state or a non-empty batch')
    n = data.shape[0]
    model.checks.rows(data)
    wrench = data[:, _WRENCH]
    if wrench.any():
        row = int(np.argmax(wrench.any(1)))
        _refuse_wrench(wrench[row].tolist(), f' (row {row})')
    out = np.empty((n, 4 * P))
    by_column = np.ascontiguousarray(data.T)
    for start in range(0, n, _CHUNK):
        stop = min(start + _CHUNK, n)
        with np.errstate(all='ignore'):
            flat = _columns(model, list(by_column[:, start:stop]),
                            BatchSingularCheck(model.singular_tolerance, start))
        block = out[start:stop]
        for k, value in enumerate(flat):
            block[:, k] = value
    if not np.isfinite(out).all():
        row = int(np.argmax(~np.isfinite(out).all(1)))
        raise ValueError(f'non-finite regressor (input values too large) (row {row})')
    return out.reshape(n, 4, P), PARAMETER_NAMES


def _refuse_wrench(wrench, where):
    if any(wrench):
        raise ValueError('regressor: external_force and external_moment must be zero (the '
                         "force's moment arm is the COM, not linear in the parameters), got "
                         f'{[float(v) for v in wrench]}{where}')


def _columns(model, c, singular_check):
    """Y row-major (100 components: actuator outer, parameter inner) of state components c."""
    geo = model.geometry
    qx, qy, qz, qw = c[Column.QX], c[Column.QY], c[Column.QZ], c[Column.QW]
    k = 1.0 / (qx * qx + qy * qy + qz * qz + qw * qw) ** 0.5
    pose = Pose(geo, c[Column.Z], (qx * k, qy * k, qz * k, qw * k))
    singular_check(pose.det, inverse_condition(pose, geo.length))
    vz, omega = c[Column.VZ], (c[Column.WX], c[Column.WY], c[Column.WZ])
    az, alpha = c[Column.AZ], (c[Column.DWX], c[Column.DWY], c[Column.DWZ])
    wx, wy, wz = omega
    w2 = wx * wx + wy * wy + wz * wz
    rates = [LimbRates(limb, vz, omega, w2, az, alpha, 0.0, None)
             for limb in pose.limbs]
    g, gear = geo.gravity, geo.transmission
    zero = 0.0 * az
    kk, w0, w1, w2_, w3 = pose.scaled_inverse_transpose(-1.0 / gear)

    def torque(fz, mx, my, mz):
        """-(1/G) J^-T (F_z, M)."""
        return (kk * fz + w0[0] * mx + w0[1] * my + w0[2] * mz,
                w1[0] * mx + w1[1] * my + w1[2] * mz,
                w2_[0] * mx + w2_[1] * my + w2_[2] * mz,
                w3[0] * mx + w3[1] * my + w3[2] * mz)

    cols = [None] * P
    gz = g + az                                   # A0's acceleration minus gravity, along z
    # platform mass: F = -m (g + a_z) z, no moment about A0
    cols[0] = (-kk * gz, zero, zero, zero)
    # first moments h = R e_j: F = -dw x h - w x (w x h), moment h x (g_vec - a_0)
    m = pose.rot
    ux, uy, uz = alpha
    for j in range(3):
        hx, hy, hz = m[j], m[3 + j], m[6 + j]
        wh = wx * hx + wy * hy + wz * hz
        fz = -(ux * hy - uy * hx) - (wz * wh - hz * w2)
        cols[1 + j] = torque(fz, -gz * hy, gz * hx, zero)
    # inertia about A0 in {P}: moment -R (I u + w x I w), u, w the rates in {P}
    u0, u1, u2 = (m[0] * ux + m[3] * uy + m[6] * uz, m[1] * ux + m[4] * uy + m[7] * uz,
                  m[2] * ux + m[5] * uy + m[8] * uz)
    b0, b1, b2 = (m[0] * wx + m[3] * wy + m[6] * wz, m[1] * wx + m[4] * wy + m[7] * wz,
                  m[2] * wx + m[5] * wy + m[8] * wz)
    b00, b11, b22, b01, b02, b12 = b0 * b0, b1 * b1, b2 * b2, b0 * b1, b0 * b2, b1 * b2
    body = ((u0, b02, -b01),                      # ixx
            (u1 - b02, u0 + b12, b00 - b11),      # ixy
            (u2 + b01, b22 - b00, u0 - b12),      # ixz
            (-b12, u1, b01),                      # iyy
            (b11 - b22, u2 - b01, u1 + b02),      # iyz
            (b12, -b02, u2))                      # izz
    for n, (vx, vy, vz_) in enumerate(body):
        cols[4 + n] = torque(zero, -(m[0] * vx + m[1] * vy + m[2] * vz_),
                             -(m[3] * vx + m[4] * vy + m[5] * vz_),
                             -(m[6] * vx + m[7] * vy + m[8] * vz_))
    # struts, reduced to forces at A_i: platform strut mass -(a + g z); its first moment
    # sdd + P (a + g z) / q; either strut's inertia -P sdd / q; base strut first moment
    # -g P z / q (P = E - s s^T). Generalized force of f at A_i: (f_z, r_i x f).
    qm = [zero - gz, zero, zero, zero]            # the central strut: F_z = -m_u (g + a_z)
    qc, qk, qd_ = [zero] * 4, [zero] * 4, [zero] * 4
    for limb, rt in zip(pose.limbs, rates):
        sx, sy, sz = limb.s
        rx, ry, rz = limb.r
        iq = limb.inv_q
        (a0, a1, a2), (v0, v1, v2) = rt.a_acc, rt.a_vel
        ax, ay, azg = a0 + v0, a1 + v1, a2 + v2 + g
        (d0, d1, d2), (e0, e1, e2) = rt.sdd_acc, rt.sdd_vel
        dx, dy, dz = d0 + e0, d1 + e1, d2 + e2
        ka = (rt.qdd_acc + rt.a_vel_axial + sz * g) * iq   # s . (a + g z) / q
        ks = rt.sdd_vel_axial * iq                          # s . sdd / q
        for acc, (fx, fy, fz) in (
                (qm, (-ax, -ay, -azg)),
                (qc, (dx + ax * iq - ka * sx, dy + ay * iq - ka * sy, dz + azg * iq - ka * sz)),
                (qk, (ks * sx - dx * iq, ks * sy - dy * iq, ks * sz - dz * iq)),
                (qd_, (g * iq * sz * sx, g * iq * sz * sy, g * iq * (sz * sz - 1.0)))):
            acc[0] = acc[0] + fz
            acc[1] = acc[1] + (ry * fz - rz * fy)
            acc[2] = acc[2] + (rz * fx - rx * fz)
            acc[3] = acc[3] + (rx * fy - ry * fx)
    cols[10], cols[11], cols[12] = torque(*qm), torque(*qc), torque(*qk)
    cols[13], cols[14], cols[15] = (zero, zero, zero, zero), torque(*qd_), cols[12]
    # rotors: J_m G qdd on each actuator; friction: tanh(G qd / w_s) and G qd on its own
    qdd = (az,) + tuple(rt.qdd_acc + rt.qdd_vel for rt in rates)
    speed = (gear * vz,) + tuple(gear * rt.qd for rt in rates)
    inv_smoothing = 1.0 / model.parameters.friction.smoothing
    rows = []
    for i in range(4):
        rows.extend([col[i] for col in cols[:16]])
        rows.append(gear * qdd[i])
        own = [zero] * len(friction.NAMES)
        own[i], own[friction.ACTUATORS + i] = friction.columns(speed[i], inv_smoothing)
        rows.extend(own)
    return rows


class BaseParameters:
    """
    The identifiable combinations of the standard parameters of one robot (its base set).

    Attributes (b base parameters, p = 25 standard ones):

    - ``columns`` (b,) int: the standard parameter that stands for each base
      parameter (its column of Y); ``standard_names`` their names.
    - ``combination`` (b, p): pi_base = combination @ pi; its ``columns``
      block is the identity.
    - ``names`` (b,): each base parameter as its combination written out,
      e.g. ``'platform.mass + 4*platform_strut.mass'``.
    - ``unidentifiable`` the standard parameters that are no base parameter
      (they act through the combinations only, or not at all).

    For every pi: ``Y @ pi == reduce(Y) @ values(pi)``.
    """

    def __init__(self, columns, combination):
        self.columns = np.asarray(columns, dtype=int)
        self.combination = combination
        self.combination.setflags(write=False)
        self.standard_names = tuple(PARAMETER_NAMES[k] for k in self.columns)
        self.names = tuple(_expression(row) for row in combination)
        self.unidentifiable = tuple(name for k, name in enumerate(PARAMETER_NAMES)
                                    if k not in set(self.columns.tolist()))

    def __len__(self):
        """Return b, the number of base parameters."""
        return len(self.columns)

    def reduce(self, y):
        """Y_base (..., 4, b) of a regressor Y (..., 4, p): its base columns."""
        return y[..., self.columns]

    def values(self, pi):
        """pi_base (b,) of standard parameters pi (p,)."""
        return self.combination @ np.asarray(pi, dtype=float)

    def standard(self, pi_base, nominal):
        """
        Return standard parameters (p,) giving ``pi_base``; the others stay ``nominal`` (p,).

        Each base parameter's own standard parameter takes what the
        combination leaves after the others' nominal contributions; so
        ``values(standard(pi_base, nominal)) == pi_base``.
        """
        pi = np.array(nominal, dtype=float)
        pi_base = np.asarray(pi_base, dtype=float)
        if pi.shape != (P,) or pi_base.shape != (len(self),):
            raise ValueError(f'standard(): pi_base must be ({len(self)},) and nominal ({P},), '
                             f'got {pi_base.shape} and {pi.shape}')
        pi[self.columns] = 0.0
        pi[self.columns] = pi_base - self.combination @ pi
        return pi


def base_parameters(model):
    """
    Return the base parameters of ``model``'s mechanism (``BaseParameters``), in closed form.

    On this mechanism three relations hold for any motion:

    - the base strut's mass does nothing (the strut only turns about b_i);
    - a platform strut acts as a point mass m_u at its platform joint A_i
      plus terms in its first moment and inertia; the central one is a
      point mass at A0. So m_u is not told apart from the platform: the
      platform's parameters take m_u as four point masses at a_0..a_3,
      mass + 4 m_u, first moments + m_u sum a_i, inertia about A0 + m_u sum
      (|a_i|^2 E - a_i a_i^T);
    - both struts of a limb turn with the same angular velocity: only the
      sum of their transverse inertias about their joint ends acts.

    Without gravity (``gravity: 0``) the base strut's first moment does
    nothing either. What remains (22 of 25 with gravity, 21 without) is
    independent for generic motions; a test checks the rank numerically.
    """
    params = model.parameters
    a = np.asarray(params.platform_points, dtype=float)[1:]      # a_1..a_3 in {P}; a_0 = 0
    combination = np.eye(P)
    mu = INDEX['platform_strut.mass']
    combination[INDEX['platform.mass'], mu] = 4.0
    for j, axis in enumerate('xyz'):
        combination[INDEX[f'platform.m{axis}'], mu] = a[:, j].sum()
    shift = sum((ai @ ai) * np.eye(3) - np.outer(ai, ai) for ai in a)
    for r, c, name in ((0, 0, 'ixx'), (0, 1, 'ixy'), (0, 2, 'ixz'), (1, 1, 'iyy'),
                       (1, 2, 'iyz'), (2, 2, 'izz')):
        combination[INDEX[f'platform.{name}'], mu] = shift[r, c]
    combination[INDEX['platform_strut.inertia'], INDEX['base_strut.inertia']] = 1.0
    dropped = {mu, INDEX['base_strut.mass'], INDEX['base_strut.inertia']}
    if params.gravity == 0.0:
        dropped.add(INDEX['base_strut.first_moment'])
    columns = [k for k in range(P) if k not in dropped]
    return BaseParameters(columns, combination[columns])


def identifiable(y, rtol=1e-9):
    """
    Tell which columns of a stacked regressor it determines: (bool (p,), its rank).

    ``y`` (..., p) is stacked to (rows, p) and its columns scaled to unit
    norm; a column is determined when no direction of the null space
    (singular values below ``rtol`` times the largest) moves it. Use it on
    ``BaseParameters.reduce(Y)`` of a measured motion: a base parameter the
    motion does not excite comes out False.
    """
    y = np.asarray(y, dtype=float).reshape(-1, np.shape(y)[-1])
    norms = np.linalg.norm(y, axis=0)
    scaled = y / np.where(norms > 0.0, norms, 1.0)
    _, sv, vt = np.linalg.svd(scaled, full_matrices=True)
    rank = int((sv > rtol * sv[0]).sum()) if sv.size and sv[0] > 0 else 0
    null = vt[rank:]
    moved = np.sqrt((null * null).sum(0)) if null.size else np.zeros(y.shape[1])
    return (moved <= 1e-6) & (norms > 0.0), rank


def _expression(row):
    """Write the combination ``row`` (p,) as text: 'a + 4*b + 0.175*c'."""
    terms = [PARAMETER_NAMES[k] if row[k] == 1.0 else f'{row[k]:.6g}*{PARAMETER_NAMES[k]}'
             for k in np.flatnonzero(row)]
    return ' + '.join(terms).replace('+ -', '- ')
