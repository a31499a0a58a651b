# Example controller_manager parameters: effort_controllers/JointGroupEffortController
# taking dynamics_node's actuator/effort_command (std_msgs/Float64MultiArray, the four
# efforts of each command in joint_names order) on its ~/commands topic. It forwards the
# efforts as they are (no feedback): the feedforward alone, for a drive that closes its
# own position loop, or beside a controller that adds the feedback.
#
# Not run here (ros2_control is not on PyPI); test_ros2_control_config.py checks that it
# parses and names our joints and topics. Remaps: README, "Integrating with ros2_control".
controller_manager:
  ros__parameters:
    update_rate: 1000                # [Hz]
    joint_state_broadcaster:
      type: joint_state_broadcaster/JointStateBroadcaster
    upspru_effort_controller:
      type: effort_controllers/JointGroupEffortController

upspru_effort_controller:
  ros__parameters:
    joints: [act0, act1, act2, act3]  # the order of effort_command's data = joint_names
