# Example controller_manager parameters: joint_trajectory_controller executing the
# actuator trajectories of dynamics_node (trajectory/actuators) on the four ball-screw
# actuators, with command interfaces `position, effort` (the trajectory's effort is sent
# as feedforward; JTC runs no PID loop in this combination) and state interfaces
# `position, velocity`. joint_state_broadcaster publishes /joint_states, which
# dynamics_node turns into platform/pose and the tracking error.
#
# Not run here (ros2_control is not on PyPI); test_ros2_control_config.py checks that it
# parses and names our joints and topics. Remaps: README, "Integrating with ros2_control".
# The hardware interface must export act0..act3 with these interfaces; its effort unit
# decides dynamics_node's effort_mode (motor_torque: N m at the motor, joint_force: N
# along the actuator).
controller_manager:
  ros__parameters:
    update_rate: 1000                # [Hz]
    joint_state_broadcaster:
      type: joint_state_broadcaster/JointStateBroadcaster
    upspru_trajectory_controller:
      type: joint_trajectory_controller/JointTrajectoryController

upspru_trajectory_controller:
  ros__parameters:
    joints: [act0, act1, act2, act3]         # = dynamics_node's joint_names
    command_interfaces: [position, effort]   # effort: the feedforward of each point
    state_interfaces: [position, velocity]   # required with an effort command interface
    # Platform trajectories need not end at rest; without this JTC refuses those.
    allow_nonzero_velocity_at_trajectory_end: true
    interpolation_method: splines
    constraints:
      stopped_velocity_tolerance: 0.001      # [m/s]
      goal_time: 0.0
      act0: {trajectory: 0.002, goal: 0.0005}  # [m]
      act1: {trajectory: 0.002, goal: 0.0005}
      act2: {trajectory: 0.002, goal: 0.0005}
      act3: {trajectory: 0.002, goal: 0.0005}
