"""Units and names shared by every layer (ROS stamps are integer nanoseconds)."""

#: Nanoseconds per second: stamps [ns] <-> times [s].
NS_PER_S = 1_000_000_000
#: Seconds per nanosecond: the same double as the literal 1e-9 (a product by it is bit
#: for bit a product by 1e-9).
S_PER_NS = 1.0 / NS_PER_S

#: JointState names of actuators 0..3 by default (the central one first).
JOINT_NAMES = ('act0', 'act1', 'act2', 'act3')
