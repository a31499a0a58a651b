"""
Analysis tools: setpoint CSV (or bag) in, results CSV, work table and figures out (no ROS).

Modules: ``columns`` (CSV column names of doc/interface.md), ``csv_io``
(reading setpoints, writing results atomically), ``analyze`` (a setpoint
file through the core), ``example`` (the reference example of doc/model.md §8),
``figures`` (fig4..fig8, matplotlib Agg, imported lazily),
``singularity_map`` and ``progress`` (a progress bar on stderr); ``sizing``
(motor sizing over motions), ``motors`` (the motor catalog), ``workspace``
(the reachable grid and its static torques), ``outdir`` (all-or-nothing
output directories); ``bags`` (ROS 2 bags in place of CSV files, read and
written with ``rosbags``: doc/bags.md), ``excite`` (an excitation motion) and
``identify`` (the robot's parameters from a log: doc/identification.md).
"""
