"""
What the two nodes' parameter tables share, each written once (no ROS).

``dynamics_node_parameters`` and ``plant_node_parameters`` both take from
here: ``JOINT_NAMES`` (the actuators' JointState names by default, defined
in ``core.units`` for every layer), the rules of ``joint_names`` and of a
frame id, ``markers.rate`` and ``autostart``, and the positive and
non-negative intervals. Neither table imports the other.
"""

import math

from .param_table import Check, Interval, Parameter
from ..core.payload import inertia_tensor, Payload
from ..core.units import JOINT_NAMES

POSITIVE = Interval(0.0, low_open=True)
NON_NEGATIVE = Interval(0.0)
#: ``markers.rate`` of both nodes [Hz]: 0 publishes no markers.
MARKERS_RATE = Interval(0.0, 100.0)
MARKERS_RATE_DEFAULT = 20.0
AUTOSTART_DESCRIPTION = ('true: configured and activated at start-up; false: waits unconfigured '
                         'for lifecycle transitions (~/change_state; start-up only)')


def _joint_names(v):
    return len(v) == 4 and all(isinstance(n, str) and n for n in v) and len(set(v)) == 4


#: The rule of ``joint_names``.
JOINT_NAMES_RULE = Check(_joint_names, '4 distinct non-empty strings')
#: The rule of a frame id parameter (``base_frame``).
FRAME_RULE = Check(bool, 'a non-empty string')


def _three_finite(v):
    return len(v) == 3 and all(isinstance(x, float) and math.isfinite(x) for x in v)


def _inertia(v):
    if len(v) not in (3, 9) or not all(isinstance(x, float) for x in v):
        return False
    inertia_tensor(v)                   # ValueError: not finite, not symmetric
    return True


#: The payload's parameters of both nodes (doc/payload.md), on top of any ``payload:`` of
#: ``model_file``; the three together must be a rigid body (``RigidPayload``).
PAYLOAD_PARAMETERS = (
    Parameter('payload.mass', 0.0, '[kg] mass of the payload the platform carries, on top of '
              'any payload: in model_file (0: none)', Interval(0.0),
              also='a rigid body with payload.com and payload.inertia'),
    Parameter('payload.com', [0.0, 0.0, 0.0], "[m] the payload's centre of mass in {P}",
              Check(_three_finite, '3 finite numbers')),
    Parameter('payload.inertia', [0.0, 0.0, 0.0], "[kg m^2] the payload's inertia about its "
              'COM in {P}: 3 principal moments, or 9 values (row-major)',
              Check(_inertia, '3 principal moments or 9 symmetric values (row-major)')),
)


class RigidPayload:
    """Cross-parameter rule: ``payload.mass``, ``.com`` and ``.inertia`` are a rigid body."""

    def check(self, values, table):
        """None, or the message naming the parameter that is not (``Payload.of``'s)."""
        try:
            Payload.of(values['payload.mass'], values['payload.com'], values['payload.inertia'],
                       name='payload')
        except ValueError as exc:
            name = str(exc).split(':', 1)[0]
            param = table.by_name.get(name, table.by_name['payload.inertia'])
            return (f"parameter '{param.name}' = {values[param.name]!r} is invalid "
                    f'({exc}); allowed: {param.allowed}')
        return None


__all__ = ['AUTOSTART_DESCRIPTION', 'FRAME_RULE', 'JOINT_NAMES', 'JOINT_NAMES_RULE',
           'MARKERS_RATE', 'MARKERS_RATE_DEFAULT', 'NON_NEGATIVE', 'PAYLOAD_PARAMETERS',
           'POSITIVE', 'RigidPayload']
