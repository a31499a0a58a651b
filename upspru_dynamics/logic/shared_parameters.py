"""
What the two nodes' parameter tables share, each written once (no ROS).

``dynamics_node_parameters`` and ``plant_node_parameters`` both take from
here: ``JOINT_NAMES`` (the actuators' JointState names by default, defined
in ``core.units`` for every layer), the rules of ``joint_names`` and of a
frame id, ``markers.rate`` and ``autostart``, and the positive and
non-negative intervals. Neither table imports the other.
"""

from .param_table import Check, Interval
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

__all__ = ['AUTOSTART_DESCRIPTION', 'FRAME_RULE', 'JOINT_NAMES', 'JOINT_NAMES_RULE',
           'MARKERS_RATE', 'MARKERS_RATE_DEFAULT', 'NON_NEGATIVE', 'POSITIVE']
