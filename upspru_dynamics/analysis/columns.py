"""
CSV column names of INTERFACE.md ("Command line") and their place in the core's arrays.

Setpoint columns: ``t`` [s], ``z`` [m], quaternion ``qx, qy, qz, qw``,
``vz`` [m/s], ``wx..wz`` [rad/s], ``az`` [m/s^2], ``dwx..dwz`` [rad/s^2]
(required), then optional (default 0) ``jz`` [m/s^3], ``ddwx..ddwz``
[rad/s^3], external wrench at the platform COM ``fx..fz`` [N], ``mx..mz``
[N m]; all in the base frame.
"""

from ..dynamics import BODIES, CAUSES
from ..state import FIELDS

REQUIRED = ('t', 'z', 'qx', 'qy', 'qz', 'qw', 'vz', 'wx', 'wy', 'wz',
            'az', 'dwx', 'dwy', 'dwz')
OPTIONAL = ('jz', 'ddwx', 'ddwy', 'ddwz', 'fx', 'fy', 'fz', 'mx', 'my', 'mz')
SETPOINT = REQUIRED + OPTIONAL


def _state_columns():
    def col(field, k):
        return FIELDS[field][0] + k

    xyz = {'x': 0, 'y': 1, 'z': 2}
    out = {'z': col('position', 2), 'vz': col('linear_velocity', 2),
           'az': col('linear_acceleration', 2), 'jz': col('linear_jerk', 2)}
    for k, axis in enumerate('xyzw'):
        out['q' + axis] = col('orientation', k)
    for axis, k in xyz.items():
        out['w' + axis] = col('angular_velocity', k)
        out['dw' + axis] = col('angular_acceleration', k)
        out['ddw' + axis] = col('angular_jerk', k)
        out['f' + axis] = col('external_force', k)
        out['m' + axis] = col('external_moment', k)
    return out


#: Setpoint column (all but t) -> column of ``PlatformState.data``.
STATE_COLUMN = _state_columns()
#: Core field name as in its messages (e.g. ``'orientation[w]'``) -> setpoint column.
FIELD_TO_CSV = {}
for _name, _col in STATE_COLUMN.items():
    for _field, (_start, _width) in FIELDS.items():
        if _start <= _col < _start + _width:
            FIELD_TO_CSV[f'{_field}[{("xyzw" if _width == 4 else "xyz")[_col - _start]}]'] = _name

#: Per actuator i, the result quantities in their order (i outer).
PER_ACTUATOR = ('q', 'qd', 'qdd', 'qddd', 'tau', 'force', 'power')


def result_columns():
    """Build the result CSV header by the rule of INTERFACE.md."""
    cols = ['t']
    cols += [f'{name}{i}' for i in range(4) for name in PER_ACTUATOR]
    for kind in ('tau', 'power'):
        cols += [f'{kind}_{body}_{cause}_{i}' for body in BODIES for cause in CAUSES
                 for i in range(4)]
    return cols + ['det_jacobian', 'inverse_condition']


RESULT = tuple(result_columns())
