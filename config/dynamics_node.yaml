# dynamics_node parameters: the built-in defaults (doc/interface.md, Node `dynamics_node`), in --params-file form.
#   dynamics_node --ros-args --params-file config/dynamics_node.yaml
/**:
  ros__parameters:
    model_file: ''                  # '' = the packaged config/robot.yaml
    joint_names: [act0, act1, act2, act3]
    base_frame: base                # frame_id every setpoint header must carry
    sync_policy: exact              # exact | latest
    max_setpoint_age: 0.1           # [s] > 0, differences of header.stamp
    stale_timeout: 0.5              # [s] > 0
    effort_mode: motor_torque       # motor_torque [N m] | joint_force [N]
    effort_limit: 1.0               # [N m] > 0, on the motor torque
    publish_breakdown: false        # actuator/effort_breakdown (8 x 4)
    on_error: hold                  # hold | zero_effort
    position_tolerance: 1.0e-4      # >= 0, x/y of A0 and its rates, own unit
    quaternion_tolerance: 1.0e-3    # [0, 0.5)
    watchdog:
      warn_threshold: 0.01          # (0, 1], > error_threshold (inverse condition)
      error_threshold: 0.004        # (0, 1)
      hysteresis: 0.2               # >= 0: ERROR clears above error * (1 + hysteresis)
      joint_margin: 0.005           # [m] >= 0
    diagnostics_rate: 10.0          # [Hz] > 0
    qos:
      depth: 10                     # >= 1 (start-up only)
      reliability: reliable         # reliable | best_effort (start-up only)
    publish_effort_command: false   # actuator/effort_command (Float64MultiArray, 4 efforts)
    max_trajectory_points: 100000   # >= 1, points of one trajectory/platform message
    measured_state:
      max_rate: 100.0               # [Hz] >= 0, joint_states -> platform/pose (0: every one)
    markers:
      rate: 20.0                    # [Hz] in [0, 100]: robot_markers at most this often (0: none)
    autostart: true                 # false: wait unconfigured for lifecycle transitions
    max_latency: 0.0                # [s] in [0, 10]: a set older than now - this is late (0: off)
    payload:                        # carried on top of model_file's (doc/payload.md)
      mass: 0.0                     # [kg] >= 0 (0: none)
      com: [0.0, 0.0, 0.0]          # [m] in {P}
      inertia: [0.0, 0.0, 0.0]      # [kg m^2] about its COM in {P}: 3 principal or 9 values
      transition_time: 0.5          # [s] in [0, 10]: a change is ramped over this, never a step
      estimate: false               # estimate the payload from joint_states' efforts
      adapt: false                  # feed the estimate forward once trusted
      memory: 10.0                  # [s] > 0: the estimate's forgetting time
      rate: 10.0                    # [Hz] in [0, 100]: payload/estimate and its status
