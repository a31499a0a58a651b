"""
Conversions between ROS 2 messages and the dynamics core's types (no node logic).

- ``setpoint``: PoseStamped / TwistStamped / AccelStamped / WrenchStamped
  into a ``PlatformState.data`` row (31,), in place, and a row back into
  setpoint messages (``fill_setpoint``, for publishers).
- ``command``: results into sensor_msgs/JointState and the effort
  breakdown std_msgs/Float64MultiArray (preallocated, refilled in place).
- ``diagnostics``: the watchdog's and the plant's status into
  diagnostic_msgs/DiagnosticStatus.
- ``joint_state``: JointState commands by name into actuator order.
- ``markers`` (imported as ``msg_adapters.markers``): the robot's joint
  centres into a visualization_msgs/MarkerArray (``robot_markers``,
  ``sim/robot_markers``).
- ``cdr_setpoint``: serialized PoseStamped / TwistStamped / AccelStamped /
  WrenchStamped read with struct (for ``raw=True`` subscriptions) and
  written as bytes (``StampedWriter``, ``PoseStampedWriter``,
  ``SetpointWriter``).
- ``cdr_joint_state``: serialized JointState read with struct
  (``read_joint_state``; commands by name: ``JointStateCommands``; stamps
  only: ``JointStateStamps``) and written as bytes (``JointStateWriter``).
"""

from .cdr_joint_state import (JointStateCommands, JointStateStamps, JointStateWriter,
                              read_joint_state)
from .cdr_setpoint import (PoseStampedWriter, read_accel_stamped, read_pose_stamped,
                           read_twist_stamped, read_wrench_stamped, SetpointWriter,
                           StampedWriter)
from .command import (BREAKDOWN_ROWS, fill_breakdown, fill_joint_state, new_breakdown,
                      new_joint_state)
from .diagnostics import diagnostic_array, plant_status, watchdog_status
from .joint_state import command_values, joint_order
from .setpoint import (accel_into, fill_setpoint, NS_PER_S, pose_into, setpoint_into, stamp_ns,
                       twist_into, wrench_into, zero_accel, zero_twist)

__all__ = ['accel_into', 'BREAKDOWN_ROWS', 'command_values', 'diagnostic_array',
           'fill_breakdown', 'fill_joint_state', 'fill_setpoint', 'joint_order',
           'JointStateCommands', 'JointStateStamps', 'JointStateWriter', 'new_breakdown',
           'new_joint_state', 'NS_PER_S', 'plant_status', 'pose_into', 'PoseStampedWriter',
           'read_accel_stamped', 'read_joint_state', 'read_pose_stamped', 'read_twist_stamped',
           'read_wrench_stamped', 'setpoint_into', 'SetpointWriter', 'stamp_ns',
           'StampedWriter', 'twist_into', 'watchdog_status', 'wrench_into', 'zero_accel',
           'zero_twist']
