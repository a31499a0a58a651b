# plant_node parameters: the built-in defaults (doc/interface.md, Node `plant_node`), in --params-file form.
#   plant_node --ros-args --params-file config/plant_node.yaml
/**:
  ros__parameters:
    model_file: ''                  # the plant's robot YAML, '' = packaged (start-up only)
    # [z, qx, qy, qz, qw]: the reference example's start (start-up only)
    initial_pose: [0.38, -0.04721010616368058, 0.0396139826697846, 0.08888532658338243,
                   0.9941334603418283]
    drive:
      kp: 0.09                      # [N m/rad] >= 0, on the motor angle (stable at 1 kHz)
      kd: 0.00066                   # [N m s/rad] >= 0
      torque_limit: 1.0             # [N m] > 0
    use_feedforward: true           # false: PD alone
    max_gap: 0.5                    # [s] > 0: a longer jump restarts the clock
    max_hold: 0.0015                # [s] > 0: a longer command interval is counted as a gap
    stale_timeout: 0.5              # [s] > 0: no command for this long: WARN 'no commands'
    joint_names: [act0, act1, act2, act3]
    base_frame: base                # frame of sim/platform_pose
    diagnostics_rate: 10.0          # [Hz] > 0
    noise:                          # Gaussian, on joint_states only (never on the plant)
      position: 0.0                 # [m] >= 0, standard deviation
      velocity: 0.0                 # [m/s] >= 0
      effort: 0.0                   # [N m] >= 0
      seed: 0                       # the same seed and commands give the same joint_states
    markers:
      rate: 20.0                    # [Hz] in [0, 100]: sim/robot_markers at most this often
    autostart: true                 # false: wait unconfigured for lifecycle transitions
    payload:                        # carried on top of model_file's; set at run time: a load put on
      mass: 0.0                     # [kg] >= 0 (0: none)
      com: [0.0, 0.0, 0.0]          # [m] in {P}
      inertia: [0.0, 0.0, 0.0]      # [kg m^2] about its COM in {P}: 3 principal or 9 values
