"""
Solution: the results of ``RobotModel.solve`` / ``solve_batch``.

Arrays are indexed by actuator 0..3 on the last axis (with a leading N for a
batch). Units: q [m], qd [m/s], qdd [m/s^2], qddd [m/s^3], tau [N m] (motor
torque, friction included), tau_friction [N m] (the friction part of tau),
force [N] (axial, rigid bodies only: G (tau - tau_friction)), power [W]
(= tau * motor_speed, the friction's dissipation included),
motor_angle [rad] (= G q), motor_speed [rad/s].

Every field is a view into one flat result array, laid out by ``LAYOUT``.
"""

import numpy as np

from .dynamics import BODIES, CAUSES

#: The flat result array, in order: (name, width). Every offset below, and the
#: order in which ``PACK`` joins the values ``model._evaluate`` names, derive from it.
LAYOUT = (
    ('q', 4), ('qd', 4), ('qdd', 4), ('qddd', 4), ('tau', 4),       # the totals
    ('tau_friction', 4),            # the actuators' friction, included in tau
    ('qdd_acceleration', 4), ('qdd_velocity', 4),
    ('qddd_jerk', 4), ('qddd_acceleration', 4), ('qddd_velocity', 4),
    ('det_jacobian', 1), ('inverse_condition', 1),
    ('jacobian_rows', 12),          # rows 1..3 of J: (s_iz, c_i) of the outer limbs
    ('tau_cells', 64),              # (body, cause, actuator); with parts only, so last
)


def _slices():
    start, out = 0, {}
    for name, width in LAYOUT:
        out[name] = slice(start, start + width)
        start += width
    return out


#: Name -> its slice of the flat array.
SLICE = _slices()
#: Length of the flat result with parts (True) and without (False: no ``tau_cells``).
SIZE = {True: SLICE['tau_cells'].stop, False: SLICE['tau_cells'].start}
#: Fields of four (one per actuator), the ``Solution`` attributes of the same name.
FLAT = tuple(name for name, width in LAYOUT if width == 4)
#: End of the totals (q .. tau); any non-finite part shows in them.
TOTALS = SLICE['tau'].stop
_DET, _ICOND = SLICE['det_jacobian'].start, SLICE['inverse_condition'].start


def _packer(parts):
    """
    Build ``pack(*, q, qd, ...) -> list``: the values of every ``LAYOUT`` name, flat.

    Each keyword takes a sequence of its width; they are joined in layout
    order (``tau_cells`` only with parts; without, it is ignored). A missing
    or unknown name is a TypeError. The function is generated from ``LAYOUT``
    once, as ``collections.namedtuple`` builds its ``__new__``: at run time
    one keyword call and one list display (measured: ~4,000 instructions,
    1 % of a solve; a list filled by slices, or a dict by name, cost 3 and 5 %).
    """
    names = [name for name, _ in LAYOUT]
    joined = ', '.join(f'*{name}' for name in (names if parts else names[:-1]))
    namespace = {}
    exec(f'def pack(*, {", ".join(names)}):\n    return [{joined}]\n', namespace)
    return namespace['pack']


#: ``PACK[parts](**values)``: the flat result of ``model._evaluate``'s values.
PACK = {parts: _packer(parts) for parts in (True, False)}


class Solution:
    """
    Results for one state or a batch; ``*_parts`` are None when solved with parts=False.

    ``tau_parts[body][cause]`` (and ``force_parts``, ``power_parts``) split the
    rigid-body torque into 4 bodies x 4 causes (``tau`` adds ``tau_friction``);
    ``tau_cells`` holds the same as one array (body, cause, [N,] actuator).
    ``tau_by_body`` / ``tau_by_cause`` are its sums over causes / bodies,
    (4, [N,] 4), rows in ``BODIES`` / ``CAUSES`` order.
    ``joints_out_of_range`` flags joints outside the model's limits (solved anyway).
    """

    __slots__ = ('flat', 'transmission', 'joint_limits', 'parts', 'friction', '_lazy')

    def __init__(self, flat, transmission, parts, joint_limits, friction=False):
        self.flat = flat
        self.transmission = transmission
        self.joint_limits = joint_limits
        self.parts = parts
        self.friction = friction        # whether tau_friction can be non-zero
        self._lazy = {}

    def _field(self, rows):
        view = self.flat[rows]
        return view.T if view.ndim == 2 else view

    def _derived(self, name, make):
        if name not in self._lazy:
            self._lazy[name] = make()
        return self._lazy[name]

    @property
    def force(self):
        """Axial actuator force [N] of the rigid bodies, G (tau - tau_friction)."""
        if not self.friction:
            return self._derived('force', lambda: self.transmission * self.tau)
        return self._derived('force',
                             lambda: self.transmission * (self.tau - self.tau_friction))

    @property
    def power(self):
        """Motor power [W], tau * motor_speed (= force * qd)."""
        return self._derived('power', lambda: self.tau * self.motor_speed)

    @property
    def motor_angle(self):
        """Motor angle [rad], G q."""
        return self._derived('motor_angle', lambda: self.transmission * self.q)

    @property
    def motor_speed(self):
        """Motor speed [rad/s], G qd."""
        return self._derived('motor_speed', lambda: self.transmission * self.qd)

    @property
    def det_jacobian(self):
        """Return det J (a float, or (N,) for a batch)."""
        value = self.flat[_DET]
        return value if self.flat.ndim == 2 else float(value)

    @property
    def inverse_condition(self):
        """Inverse condition number of J diag(1, 1/L_c, 1/L_c, 1/L_c), in [0, 1]."""
        value = self.flat[_ICOND]
        return value if self.flat.ndim == 2 else float(value)

    @property
    def tau_cells(self):
        """Torque cells [N m] as (body, cause, [N,] actuator), or None without parts."""
        if not self.parts:
            return None
        cells = self.flat[SLICE['tau_cells']].reshape((4, 4, 4) + self.flat.shape[1:])
        return cells.transpose(0, 1, 3, 2) if self.flat.ndim == 2 else cells

    @property
    def qdd_parts(self):
        """Split of qdd [m/s^2]: {'acceleration': J xdd, 'velocity': quadratic in xd}."""
        if not self.parts:
            return None
        return {'acceleration': self.qdd_acceleration, 'velocity': self.qdd_velocity}

    @property
    def qddd_parts(self):
        """Split of qddd [m/s^3]: {'jerk': J xddd, 'acceleration', 'velocity': cubic in xd}."""
        if not self.parts:
            return None
        return {'jerk': self.qddd_jerk, 'acceleration': self.qddd_acceleration,
                'velocity': self.qddd_velocity}

    @property
    def jacobian(self):
        """J (4 x 4, or N x 4 x 4): qd = J (v_z, w_x, w_y, w_z); computed on access."""
        if 'jacobian' not in self._lazy:
            self._lazy['jacobian'] = _jacobian_from(self)
        return self._lazy['jacobian']

    @property
    def joints_out_of_range(self):
        """Bool (4,) or (N, 4): joint outside ``joint_limits`` (the pose is still solved)."""
        lim = self.joint_limits
        return (self.q < lim[:, 0]) | (self.q > lim[:, 1])

    @property
    def within_limits(self):
        """Tell where every joint is inside its range (bool, or (N,) for a batch)."""
        return ~self.joints_out_of_range.any(-1)

    def _parts(self, name, scale):
        if self.tau_cells is None:
            return None
        if name not in self._lazy:
            cells = self.tau_cells * scale
            self._lazy[name] = {body: {cause: cells[b, c] for c, cause in enumerate(CAUSES)}
                                for b, body in enumerate(BODIES)}
        return self._lazy[name]

    @property
    def tau_parts(self):
        """Torque [N m] by body and cause: ``tau_parts[body][cause]``."""
        return self._parts('tau_parts', 1.0)

    @property
    def force_parts(self):
        """Axial force [N] by body and cause."""
        return self._parts('force_parts', self.transmission)

    @property
    def power_parts(self):
        """Power [W] by body and cause (each torque cell times motor speed)."""
        return self._parts('power_parts', self.motor_speed)

    @property
    def tau_by_body(self):
        """Sum tau over causes: (4, [N,] 4), rows in BODIES order."""
        return None if self.tau_cells is None else self.tau_cells.sum(1)

    @property
    def tau_by_cause(self):
        """Sum tau over bodies: (4, [N,] 4), rows in CAUSES order."""
        return None if self.tau_cells is None else self.tau_cells.sum(0)


def _field_property(name):
    rows = SLICE[name]
    return property(lambda self: self._field(rows), doc=f'{name} (4,) or (N, 4); see module doc')


for _name in FLAT:
    setattr(Solution, _name, _field_property(_name))


def jacobian_from_rows(rows):
    """Return J (..., 4, 4) of the outer limbs' rows (..., 12), (s_iz, c_i) each; row 0 is e_z."""
    jac = np.zeros(rows.shape[:-1] + (4, 4))
    jac[..., 0, 0] = 1.0
    jac[..., 1:, :] = rows.reshape(rows.shape[:-1] + (3, 4))
    return jac


def _jacobian_from(sol):
    rows = sol.flat[SLICE['jacobian_rows']]
    return jacobian_from_rows(rows.T if rows.ndim == 2 else rows)


__all__ = ['Solution', 'BODIES', 'CAUSES', 'jacobian_from_rows']
