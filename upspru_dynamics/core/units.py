"""Unit constants shared by every layer (ROS stamps are integer nanoseconds)."""

#: Nanoseconds per second: stamps [ns] <-> times [s].
NS_PER_S = 1_000_000_000
