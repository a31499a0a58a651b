"""
CSV column names of doc/interface.md ("Command line") and their place in the core's arrays.

The result columns are here; the setpoint columns are the one CSV reader's
(``core.csv_table.SETPOINT_COLUMNS``, ``STATE_COLUMN``). Setpoint columns:
``t`` [s], ``z`` [m], quaternion ``qx, qy, qz, qw``, ``vz`` [m/s],
``wx..wz`` [rad/s], ``az`` [m/s^2], ``dwx..dwz`` [rad/s^2] (required), then
optional (default 0) ``jz`` [m/s^3], ``ddwx..ddwz`` [rad/s^3], external
wrench at the platform COM ``fx..fz`` [N], ``mx..mz`` [N m]; all in the
base frame.
"""

from ..core.csv_table import STATE_COLUMN
from ..core.dynamics import BODIES, CAUSES
from ..core.state import field_of_column

#: Core field name as in its messages (e.g. ``'orientation[w]'``) -> setpoint column.
FIELD_TO_CSV = {field_of_column(col): name for name, col in STATE_COLUMN.items()}

#: Per actuator i, the result quantities in their order (i outer).
PER_ACTUATOR = ('q', 'qd', 'qdd', 'qddd', 'tau', 'force', 'power')


def result_columns():
    """
    Build the result CSV header by the rule of doc/interface.md.

    Last the actuators' friction torques ``tau_friction0..3`` [N m] (included in ``tau{i}``).
    """
    cols = ['t']
    cols += [f'{name}{i}' for i in range(4) for name in PER_ACTUATOR]
    for kind in ('tau', 'power'):
        cols += [f'{kind}_{body}_{cause}_{i}' for body in BODIES for cause in CAUSES
                 for i in range(4)]
    cols += ['det_jacobian', 'inverse_condition']
    return cols + [f'tau_friction{i}' for i in range(4)]


RESULT = tuple(result_columns())
