# Design space for `python -m upspru_dynamics design ... --space design_space.yaml`
# (doc/design.md): what the optimiser may change, the workspace every design must reach,
# and what it minimises. `make design-demo` runs it against the packaged robot.
#
# variables: each a `key` of the robot YAML by its dotted path (a number in the --config
#   robot, e.g. actuator.screw_lead, platform_strut.com_offset, actuator.joint_limits.0.1)
#   or a named one: base_radius, platform_radius (the outer joints' distance from the axis
#   [m], angles kept; the platform's disc and its mass follow its radius), stroke_min,
#   stroke_max (every actuator's lower / upper joint limit [m]); each over [low, high].
# workspace: z [m], roll, pitch, yaw [deg] (R = Rz(yaw) Ry(pitch) Rx(roll)), each [lo, hi],
#   `steps` points per axis (one number, or four: z, roll, pitch, yaw); every pose must be
#   reachable: joints inside their limits by the watchdog's margin (0.005 m), inverse
#   condition >= twice its error threshold (0.008).
# objectives: two or more of peak_torque_central, peak_torque_outer, rms_torque_central,
#   rms_torque_outer [N m], peak_speed [rpm], energy [J], moving_mass [kg] (minimised) and
#   worst_inverse_condition (maximised), over every row of every task.

variables:
  - {key: base_radius, low: 0.15, high: 0.26}          # [m] packaged: 0.2
  - {key: platform_radius, low: 0.12, high: 0.21}      # [m] packaged: 0.175
  - {key: actuator.screw_lead, low: 0.004, high: 0.02}  # [m/rev] packaged: 0.01

workspace:
  z: [0.40, 0.52]                   # [m]
  roll: [-8.0, 8.0]                 # [deg]
  pitch: [-8.0, 8.0]
  yaw: [8.0, 20.0]
  steps: [10, 5, 5, 4]              # 1,000 poses

objectives: [peak_torque_central, rms_torque_outer, energy]
