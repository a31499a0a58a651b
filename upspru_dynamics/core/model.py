"""
RobotModel: immutable parameters plus everything precomputed from them.

``solve`` runs the core's formulas on Python floats (one state, no numpy-call
overhead); ``solve_batch`` runs the same formulas on contiguous (N,) arrays,
in cache-sized chunks. Both fill the flat result layout of ``solution``.
"""

from concurrent.futures import ThreadPoolExecutor
from dataclasses import replace
import math
import os

import numpy as np

from . import forward
from . import friction as actuator_friction
from . import regressor as linear
from . import solution as layout
from .allocator import keep_freed_heap
from .checks import BatchSingularCheck, MAX_MAGNITUDE, StateChecks
from .dynamics import motor_torques
from .kinematics import inverse_condition, LimbRates, Pose
from .parameters import load_parameters, packaged_robot_yaml
from .payload import combined, NAMES as PAYLOAD_NAMES, NONE as NO_PAYLOAD, Payload
from .solution import Solution
from .state import Column, PlatformState, TASK_COLUMNS, WIDTH

_WRENCH = Column.WRENCH
_PACK, _SIZE = layout.PACK, layout.SIZE
#: The state columns ``_evaluate`` reads, as module constants (read faster than Column's).
_Z, _QX, _QY, _QZ, _QW = Column.Z, Column.QX, Column.QY, Column.QZ, Column.QW
_VZ, _WX, _WY, _WZ = TASK_COLUMNS['velocity'].tolist()
_AZ, _DWX, _DWY, _DWZ = TASK_COLUMNS['acceleration'].tolist()
_JZ, _DDWX, _DDWY, _DDWZ = TASK_COLUMNS['jerk'].tolist()
_NO_FRICTION = (0.0, 0.0, 0.0, 0.0)
MAX_CHUNK = 16000  # batch rows per pass: (N,) temporaries stay below glibc's mmap threshold
_MAX_WORKERS = 4
_pools = {}


def _thread_pool(workers):
    """
    (pool, count): a shared pool of ``workers`` threads (None: default) and its size.

    The pool is None for one worker: the chunks run in the calling thread.
    """
    if workers is None:
        workers = min(_MAX_WORKERS, os.cpu_count() or 1)
    if not (isinstance(workers, int) and workers >= 1):
        raise ValueError(f'workers must be a positive integer, got {workers!r}')
    if workers == 1:
        return None, 1
    if workers not in _pools:
        _pools[workers] = ThreadPoolExecutor(workers, thread_name_prefix='upspru_batch')
    return _pools[workers], workers


def chunk_rows(n, workers):
    """Rows per chunk: at most ``MAX_CHUNK``, in a multiple of ``workers`` chunks (balanced)."""
    chunks = -(-n // MAX_CHUNK)
    if chunks > 1:
        chunks = -(-chunks // workers) * workers
    return -(-n // chunks)


os.register_at_fork(after_in_child=_pools.clear)     # a forked child has no pool threads


class RobotModel:
    """
    The 3UPS-PRU robot: parameters (read-only) and precomputed constants.

    Tolerances of the input checks (documented defaults, all configurable):
    ``planar_tolerance`` for x/y of position and its rates [m, m/s, ...],
    ``quaternion_tolerance`` on | |q| - 1 | (within it q is normalised),
    ``singular_tolerance`` on the inverse condition number (below it the pose
    is refused as singular), ``max_magnitude`` on any input value (SI units;
    beyond it results could overflow).
    """

    def __init__(self, parameters, planar_tolerance=1e-9, quaternion_tolerance=1e-6,
                 singular_tolerance=1e-9, max_magnitude=MAX_MAGNITUDE):
        #: What the platform carries (``core.payload.Payload``; false when nothing).
        self.payload = parameters.payload
        #: The robot's own parameters, without the payload.
        self.robot_parameters = replace(parameters, payload=NO_PAYLOAD) if self.payload \
            else parameters
        #: The parameters every result uses: the platform with the payload combined.
        self.parameters = combined(self.robot_parameters, self.payload)
        self.tolerances = {'planar_tolerance': planar_tolerance,
                           'quaternion_tolerance': quaternion_tolerance,
                           'singular_tolerance': singular_tolerance,
                           'max_magnitude': max_magnitude}
        self.checks = StateChecks(planar_tolerance, quaternion_tolerance, singular_tolerance,
                                  max_magnitude)
        self.planar_tolerance = self.checks.planar_tolerance
        self.quaternion_tolerance = self.checks.quaternion_tolerance
        self.singular_tolerance = self.checks.singular_tolerance
        self.max_magnitude = self.checks.max_magnitude
        #: Constants derived from the parameters alone (read-only; the formulas' input).
        self.geometry = _precompute(self.parameters)

    @classmethod
    def from_yaml(cls, path, **tolerances):
        """Model from a robot YAML file (see ``config/robot.yaml``)."""
        return cls(load_parameters(path), **tolerances)

    @classmethod
    def default(cls, **tolerances):
        """Model from the packaged ``config/robot.yaml``."""
        return cls.from_yaml(packaged_robot_yaml(), **tolerances)

    def with_payload(self, mass, com=(0.0, 0.0, 0.0), inertia=(0.0, 0.0, 0.0)):
        """
        Return this robot carrying a payload (instead of any its YAML declares).

        ``mass`` [kg] (0: none), ``com`` (3,) in {P} [m], ``inertia`` about the
        COM in {P} [kg m^2]: 3 principal moments, 9 row-major or 3 x 3; or a
        ``Payload`` as ``mass`` alone. ``ValueError`` naming what is wrong.
        """
        payload = mass if isinstance(mass, Payload) else Payload.of(mass, com, inertia)
        return RobotModel(replace(self.robot_parameters, payload=payload), **self.tolerances)

    def payload_regressor(self, state):
        """
        (Y_platform, names): a payload's torque is Y_platform @ ``Payload.standard()``.

        The platform's ten regressor columns (4, 10), or (N, 4, 10) for a
        batch; ``names`` ``core.payload.NAMES``. Raises as ``regressor``.
        """
        y, _ = linear.regressor(self, state)
        return np.ascontiguousarray(y[..., linear.PLATFORM]), PAYLOAD_NAMES

    @property
    def transmission(self):
        """G = 2 pi k / l [rad/m]."""
        return self.geometry.transmission

    @property
    def joint_limits(self):
        """(4, 2) [m]: min and max of q0..q3."""
        return self.parameters.joint_limits

    @property
    def characteristic_length(self):
        """L_c = |a_1| [m], the length that makes J dimensionless."""
        return self.geometry.length

    def solve(self, state, parts=True):
        """
        Kinematics and dynamics of one ``PlatformState``; see ``Solution``.

        ``parts=False`` skips the decompositions (the real-time path).
        Raises ``ValueError`` on infeasible or invalid input.
        """
        data = state.data
        if data.ndim != 1:
            raise ValueError('solve() takes one state; use solve_batch() for a batch of '
                             f'{data.shape[0]}')
        values = data.tolist()
        self.checks.one(values, data)
        flat = _evaluate(self.geometry, values, parts, self.checks.singular)
        if not math.isfinite(sum(flat[:layout.TOTALS])):
            raise ValueError('non-finite result (input values too large)')
        return Solution(np.fromiter(flat, float, len(flat)), self.geometry.transmission, parts,
                        self.joint_limits, self.geometry.friction is not None)

    def solve_batch(self, states, parts=True, workers=None, out=None, jerk=True):
        """
        Like ``solve`` for a batch: every result has a leading dimension N.

        Chunks of rows (at most 16,000, balanced over the workers) are solved on
        ``workers`` threads (default: up to 4, as many as the machine has cores;
        1: in the calling thread). numpy releases the GIL inside each array
        operation, so the chunks overlap. See ``allocator`` for the heap policy.

        ``out``: a ``Solution`` of an earlier ``solve_batch`` with the same N
        and ``parts``, overwritten and returned (its memory is reused: fresh
        memory costs a page fault per 4 KiB, ~1.5 kB per state). On an error
        its contents are undefined.

        ``jerk=False``: q-triple-dot and its split are not computed (zeros): the
        torque, kinematics to acceleration and power are the same, ~13 % sooner
        (what ``design`` evaluates needs no jerk).
        """
        data = states.data
        if data.ndim != 2:
            raise ValueError('solve_batch() takes a batch (fields with a leading dimension N)')
        if data.shape[0] == 0:
            raise ValueError('solve_batch() got an empty batch')
        n = data.shape[0]
        result = np.empty((_SIZE[parts], n)) if out is None else _reusable(out, n, parts)
        by_column = data.T if data.flags.f_contiguous else np.ascontiguousarray(data.T)
        pool, count = _thread_pool(workers)
        rows = chunk_rows(n, count)

        def solve_chunk(start):
            stop = min(start + rows, n)
            columns = by_column[:, start:stop]
            if not self.checks.columns_valid(columns):
                self.checks.rows(data[start:stop], offset=start)
            check = BatchSingularCheck(self.singular_tolerance, start)
            with np.errstate(all='ignore'):
                flat = _evaluate(self.geometry, columns, parts, check, jerk)
            block = result[:, start:stop]
            for k, value in enumerate(flat):
                block[k] = value
            totals = block[:layout.TOTALS]      # a non-finite part shows in a total
            if not np.isfinite(totals).all():
                row = start + int(np.argmax(~np.isfinite(totals).all(0)))
                raise ValueError(f'non-finite result (input values too large) (row {row})')

        starts = range(0, n, rows)
        if len(starts) > 1:
            keep_freed_heap()             # chunks reuse each other's freed memory
        if pool is None or len(starts) == 1:
            for start in starts:
                solve_chunk(start)
        else:
            for job in [pool.submit(solve_chunk, start) for start in starts]:
                job.result()              # in row order: the first bad row is the one named
        if out is None:
            return Solution(result, self.geometry.transmission, parts, self.joint_limits,
                            self.geometry.friction is not None)
        out.__init__(result, self.geometry.transmission, parts, self.joint_limits,   # no stale
                     self.geometry.friction is not None)
        return out

    def inertia_matrix(self, state):
        """
        M (4 x 4, or N x 4 x 4 for a batch) with tau_acc = M xdd [N m per task unit].

        Column k is the acceleration-cause torque for the unit task acceleration e_k.
        """
        data = state.data.reshape(-1, WIDTH)
        self.checks.rows(data)
        n = data.shape[0]
        unit = np.repeat(data, 4, axis=0)
        unit[:, Column.POSE.stop:] = 0.0                  # rates and wrench
        unit[:, TASK_COLUMNS['acceleration']] = np.tile(np.eye(4), (n, 1))
        sol = self.solve_batch(PlatformState.from_array(unit))
        m = sol.tau_by_cause[0].reshape(n, 4, 4).transpose(0, 2, 1)
        return m if state.data.ndim == 2 else m[0]

    def forward_kinematics(self, q, qd=None, guess=None):
        """
        Platform state from actuator positions q [m] (and rates qd [m/s]), doc/model.md §9.

        ``q`` (4,) or (N, 4) (each batch row continued from the previous
        result); ``guess`` the orientation (x, y, z, w) to start from (default:
        the reference example's start). Of the orientations that give q (yaw
        of either sign nearly does), the result is the one reached from
        ``guess``: pass the last pose when following a motion. Orientation
        with w >= 0; the twist solves J xd = qd; accelerations zero. Raises
        ``ValueError``: bad shape, non-finite, unreachable lengths, no
        convergence, singular solution.
        """
        return forward.forward_kinematics(self, q, qd, guess)

    def forward_dynamics(self, state, tau):
        """
        Copy of ``state`` with the task acceleration caused by motor torques tau [N m].

        xdd = M^-1 (tau - h), so ``solve(result).tau == tau``. ``state``'s
        accelerations and jerks are ignored, its external wrench acts; a batch
        state takes tau (N, 4). Raises ``ValueError`` as ``solve``.
        """
        return forward.forward_dynamics(self, state, tau)

    def regressor(self, state):
        """
        (Y, names): the torque as linear in the standard parameters, tau = Y @ pi.

        Y (4, p) for one state, (N, 4, p) for a batch; ``names`` the p
        parameter names (``core.regressor.PARAMETER_NAMES``). With
        ``parameter_vector()``, ``Y @ pi`` equals ``solve(state).tau`` to
        round-off. Raises ``ValueError`` as ``solve``, and for a non-zero
        external wrench (not linear in the parameters). See ``core.regressor``.
        """
        return linear.regressor(self, state)

    def parameter_vector(self):
        """Return pi (p,): this model's standard parameters, in ``regressor``'s order."""
        return linear.parameter_vector(self.parameters)

    def singularity(self, position, orientation):
        """
        (det J, inverse condition) at a pose; fine at a singular pose.

        ``position`` (3,) or (N, 3) [m] (only z is used), ``orientation``
        quaternion (x, y, z, w), normalised here.
        """
        return self._pose_measures(position, orientation, 'singularity()')[1:]

    def inverse_kinematics(self, position, orientation):
        """
        (q [m], det J, inverse condition) at poses, kinematics alone: q (4,) or (N, 4).

        Arguments as ``singularity``, fine at a singular pose. With
        ``joint_limits``: which poses are reachable, before solving any.
        """
        return self._pose_measures(position, orientation, 'inverse_kinematics()')

    # ------------------------------------------------------------------ internals
    def _pose_measures(self, position, orientation, caller):
        """(q, det J, inverse condition) of positions and quaternions, checked (``caller``)."""
        z = np.asarray(position, dtype=float).reshape(-1, 3)[:, 2]
        quat = np.asarray(orientation, dtype=float).reshape(-1, 4)
        if z.shape[0] != quat.shape[0]:
            raise ValueError(f'{caller}: {z.shape[0]} positions but {quat.shape[0]} '
                             'orientations')
        norm = np.sqrt((quat * quat).sum(-1, keepdims=True))
        if not (np.all(np.isfinite(z)) and np.all(np.isfinite(quat)) and np.all(norm > 0)):
            raise ValueError(f'{caller}: position and orientation must be finite, '
                             'with a non-zero quaternion')
        quat = quat / norm
        with np.errstate(all='ignore'):
            pose = Pose(self.geometry, z, tuple(quat.T))
            icond = inverse_condition(pose, self.geometry.length)
        q = np.column_stack([z] + [limb.q for limb in pose.limbs])
        if np.ndim(position) == 1:
            return q[0], float(pose.det[0]), float(icond[0])
        return q, pose.det, icond


def _reusable(out, n, parts):
    """Return the flat array of ``out`` if a batch of n states (with ``parts`` or not) fits it."""
    if not isinstance(out, Solution):
        raise ValueError(f'out must be a Solution from solve_batch(), got {type(out).__name__}')
    flat = out.flat
    if flat.ndim != 2:
        raise ValueError('out must be a batch Solution (from solve_batch), not one from solve')
    if not flat.flags.writeable:
        raise ValueError('out is read-only')
    if flat.shape != (_SIZE[parts], n):
        def what(count, with_parts):
            return f'{count} states {"with" if with_parts else "without"} parts'
        raise ValueError(f'out holds {what(flat.shape[1], out.parts)}; this batch needs '
                         f'{what(n, parts)}')
    return flat


def _evaluate(geo, c, parts, singular_check, jerk=True):
    """
    All results for the 31 state components ``c`` (floats or (N,) arrays), flat.

    Laid out by ``solution.LAYOUT`` (the values are passed by name to its
    ``PACK``). ``singular_check(det, icond)`` raises before the dynamics for a
    singular pose. ``jerk`` False: the qddd fields are zeros (not computed).
    """
    z, qx, qy, qz, qw = c[_Z], c[_QX], c[_QY], c[_QZ], c[_QW]
    k = 1.0 / (qx * qx + qy * qy + qz * qz + qw * qw) ** 0.5
    pose = Pose(geo, z, (qx * k, qy * k, qz * k, qw * k))
    icond = inverse_condition(pose, geo.length)
    singular_check(pose.det, icond)
    vz, wx, wy, wz = c[_VZ], c[_WX], c[_WY], c[_WZ]
    az, alpha = c[_AZ], (c[_DWX], c[_DWY], c[_DWZ])
    jz, eps = (c[_JZ], (c[_DDWX], c[_DDWY], c[_DDWZ])) if jerk else (0.0, None)
    omega, w2 = (wx, wy, wz), wx * wx + wy * wy + wz * wz
    l1, l2, l3 = pose.limbs
    rates = r1, r2, r3 = (LimbRates(l1, vz, omega, w2, az, alpha, jz, eps),
                          LimbRates(l2, vz, omega, w2, az, alpha, jz, eps),
                          LimbRates(l3, vz, omega, w2, az, alpha, jz, eps))
    q = (z, l1.q, l2.q, l3.q)
    qd = (vz, r1.qd, r2.qd, r3.qd)
    qdd_acc = (az, r1.qdd_acc, r2.qdd_acc, r3.qdd_acc)
    qdd_vel = (0.0, r1.qdd_vel, r2.qdd_vel, r3.qdd_vel)
    qddd_jerk = (jz, r1.qddd_jerk, r2.qddd_jerk, r3.qddd_jerk)
    qddd_acc = (0.0, r1.qddd_acc, r2.qddd_acc, r3.qddd_acc)
    qddd_vel = (0.0, r1.qddd_vel, r2.qddd_vel, r3.qddd_vel)
    batch = type(z) is not float
    applied = c[_WRENCH]
    loaded = any(x.any() for x in applied) if batch else any(applied)
    wrench = ((applied[0], applied[1], applied[2]), (applied[3], applied[4], applied[5])) \
        if loaded else None
    cells = motor_torques(geo, pose, rates, qdd_acc, qdd_vel, (vz, omega), (az, alpha),
                          wrench, parts)
    if parts and batch:                    # the structural zeros (floats) cost no pass
        tau = [sum([x for x in cells[a + 4::4] if type(x) is not float or x], cells[a])
               for a in range(4)]
    elif parts:
        tau = (sum(cells[0::4]), sum(cells[1::4]), sum(cells[2::4]), sum(cells[3::4]))
    else:
        tau, cells = cells, ()
    if geo.friction is None:
        friction = _NO_FRICTION
    else:
        friction = actuator_friction.torques(geo.friction, geo.transmission, qd)
        tau = (tau[0] + friction[0], tau[1] + friction[1], tau[2] + friction[2],
               tau[3] + friction[3])
    return _PACK[parts](
        q=q, qd=qd,
        qdd=(az, r1.qdd_acc + r1.qdd_vel, r2.qdd_acc + r2.qdd_vel, r3.qdd_acc + r3.qdd_vel),
        qddd=(jz, r1.qddd_jerk + r1.qddd_acc + r1.qddd_vel,
              r2.qddd_jerk + r2.qddd_acc + r2.qddd_vel, r3.qddd_jerk + r3.qddd_acc + r3.qddd_vel),
        tau=tau, tau_friction=friction, qdd_acceleration=qdd_acc, qdd_velocity=qdd_vel,
        qddd_jerk=qddd_jerk, qddd_acceleration=qddd_acc, qddd_velocity=qddd_vel,
        det_jacobian=(pose.det,), inverse_condition=(icond,),
        jacobian_rows=(l1.s[2], *l1.c, l2.s[2], *l2.c, l3.s[2], *l3.c), tau_cells=cells)


class Constants:
    """Everything derived from the parameters alone (floats and tuples; slots: fast access)."""

    __slots__ = ('outer_points', 'length', 'gravity', 'm_platform', 'platform_inertia',
                 'platform_tensor', 'platform_com', 'com_offset', 'm_plat_strut', 'mu_eu',
                 'k_plat', 'md_ed', 'k_base', 'transmission', 'rotor_inertia', 'friction')

    def __init__(self, **values):
        for name, value in values.items():
            setattr(self, name, value)


def _precompute(p):
    """Compute the constants of ``Constants`` from ``RobotParameters`` p."""
    it_u = float(p.platform_strut_inertia[0])
    it_d = float(p.base_strut_inertia[0])
    m_u, e_u = p.platform_strut_mass, p.platform_strut_com_offset
    m_d, e_d = p.base_strut_mass, p.base_strut_com_offset
    return Constants(
        outer_points=tuple((tuple(map(float, a)), tuple(map(float, b)))
                           for a, b in zip(p.platform_points[1:], p.base_points[1:])),
        length=float(np.linalg.norm(p.platform_points[1])),
        gravity=p.gravity,
        m_platform=p.platform_mass,
        platform_inertia=tuple(map(float, p.platform_inertia)),
        # the full tensor (9, row-major, {P}) only when it has products of inertia
        platform_tensor=(tuple(map(float, p.platform_inertia_tensor.ravel()))
                         if np.any(p.platform_products) else None),
        platform_com=tuple(map(float, p.platform_com)),
        com_offset=bool(np.any(p.platform_com != 0.0)),
        m_plat_strut=m_u,
        mu_eu=m_u * e_u,
        k_plat=m_u * e_u * e_u + it_u,      # platform strut about A_i, transverse
        md_ed=m_d * e_d,
        k_base=m_d * e_d * e_d + it_d,      # base strut about b_i, transverse
        transmission=p.transmission,
        rotor_inertia=p.rotor_inertia,
        # (F_c (4), F_v (4), 1 / w_s), or None: no friction and not a single extra operation
        friction=p.friction.constants(),
    )
