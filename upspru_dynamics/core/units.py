"""Units and names shared by every layer (ROS stamps are integer nanoseconds)."""

#: Nanoseconds per second: stamps [ns] <-> times [s].
NS_PER_S = 1_000_000_000

#: JointState names of actuators 0..3 by default (the central one first).
JOINT_NAMES = ('act0', 'act1', 'act2', 'act3')
