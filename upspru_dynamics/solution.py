"""Solution: the results of ``RobotModel.solve`` / ``solve_batch``.

Arrays are indexed by actuator 0..3 on the last axis (with a leading N for a
batch). Units: q [m], qd [m/s], qdd [m/s^2], qddd [m/s^3], tau [N m] (motor
torque), force [N] (axial, = G tau), power [W] (= tau * motor_speed),
motor_angle [rad] (= G q), motor_speed [rad/s].
"""

from .dynamics import BODIES, CAUSES

class Solution:
    """Results for one state or a batch; ``*_parts`` are None when solved with parts=False.

    ``tau_parts[body][cause]`` (and ``force_parts``, ``power_parts``) split the
    total into 4 bodies x 4 causes; ``tau_cells`` holds the same as one array
    (body, cause, [N,] actuator). ``tau_by_body`` / ``tau_by_cause`` are its
    sums over causes / bodies, (4, [N,] 4), rows in ``BODIES`` / ``CAUSES`` order.
    """

    __slots__ = ('q', 'qd', 'qdd', 'qddd', 'tau', 'force', 'power', 'motor_angle',
                 'motor_speed', 'qdd_parts', 'qddd_parts', 'jacobian', 'det_jacobian',
                 'inverse_condition', 'joints_out_of_range', 'tau_cells', 'transmission',
                 '_lazy')

    def __init__(self, transmission, q, rt, jacobian, det, icond, torque, parts):
        self.transmission = transmission
        self.q = q
        self.qd = rt.qd
        self.qdd = rt.qdd_acc + rt.qdd_vel
        self.qddd = rt.qddd_jerk + rt.qddd_acc + rt.qddd_vel
        self.jacobian = jacobian
        self.det_jacobian = det
        self.inverse_condition = icond
        self.motor_angle = transmission * q
        self.motor_speed = transmission * rt.qd
        if parts:
            self.tau_cells = torque
            self.tau = torque.sum((0, 1))
            self.qdd_parts = {'acceleration': rt.qdd_acc, 'velocity': rt.qdd_vel}
            self.qddd_parts = {'jerk': rt.qddd_jerk, 'acceleration': rt.qddd_acc,
                               'velocity': rt.qddd_vel}
        else:
            self.tau_cells = None
            self.tau = torque
            self.qdd_parts = self.qddd_parts = None
        self.force = transmission * self.tau
        self.power = self.tau * self.motor_speed
        self._lazy = {}

    def squeezed(self):
        """The single-state view of a batch of one (drops the leading N)."""
        for name in ('q', 'qd', 'qdd', 'qddd', 'tau', 'force', 'power', 'motor_angle',
                     'motor_speed', 'jacobian', 'joints_out_of_range'):
            setattr(self, name, getattr(self, name)[0])
        self.det_jacobian = float(self.det_jacobian[0])
        self.inverse_condition = float(self.inverse_condition[0])
        for d in (self.qdd_parts, self.qddd_parts):
            if d is not None:
                for key in d:
                    d[key] = d[key][0]
        if self.tau_cells is not None:
            self.tau_cells = self.tau_cells[:, :, 0]
        return self

    @property
    def within_limits(self):
        """True where every joint is inside its range (bool, or (N,) for a batch)."""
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
        """tau [N m] by body and cause: ``tau_parts[body][cause]``."""
        return self._parts('tau', 1.0)

    @property
    def force_parts(self):
        """Axial force [N] by body and cause."""
        return self._parts('force', self.transmission)

    @property
    def power_parts(self):
        """Power [W] by body and cause (each torque cell times motor speed)."""
        return self._parts('power', self.motor_speed)

    @property
    def tau_by_body(self):
        """(4, [N,] 4): tau summed over causes, rows platform, platform_strut, base_strut, rotor."""
        return None if self.tau_cells is None else self.tau_cells.sum(1)

    @property
    def tau_by_cause(self):
        """(4, [N,] 4): tau summed over bodies, rows acceleration, velocity, gravity, external."""
        return None if self.tau_cells is None else self.tau_cells.sum(0)

__all__ = ['Solution', 'BODIES', 'CAUSES']
