# EXAMPLE of a "real" 3UPS-PRU robot: NOT the packaged model (config/robot.yaml).
# It stands for the robot on the bench, whose values the configuration file never quite
# has; use it as the plant of `simulate --plant` (or plant_node) to try `excite` and
# `identify`, which should recover these values. It differs from config/robot.yaml in:
#   - platform mass +20 % (2.597704 -> 3.1172448 kg; the disc's inertia follows the mass),
#   - platform COM a few mm off A0: (3, -2, 4) mm in {P},
#   - rotor inertia x1.5 (1.0e-6 -> 1.5e-6 kg m^2),
#   - actuator friction: Coulomb levels of a few mN m, different per actuator, and viscous
#     coefficients of about 1e-5 N m s/rad (config/robot.yaml has none).
# Everything else (geometry, struts, screw, limits) is as in config/robot.yaml. SI units.

gravity: 9.81                       # [m/s^2], gravity is (0, 0, -gravity) in the base frame

geometry:
  # Joint centres b0..b3 on the base, in {B} [m]. b0 is the central (PRU) limb: on the z axis.
  base_points:
    - [0.0, 0.0, 0.0]
    - [0.2, 0.0, 0.0]
    - [-0.1, 0.173205, 0.0]
    - [-0.1, -0.173205, 0.0]
  # Joint centres a0..a3 on the platform, in {P} [m]. a0 is the pivot A0 (origin of {P}).
  platform_points:
    - [0.0, 0.0, 0.0]
    - [0.175, 0.0, 0.0]
    - [-0.0875, 0.151554, 0.0]
    - [-0.0875, -0.151554, 0.0]

platform:
  mass: 3.1172448                   # [kg] EXAMPLE: 1.2 x the packaged 2.597704
  com: [0.003, -0.002, 0.004]       # [m] in {P}, EXAMPLE: a few mm off A0
  solid: {shape: disc, radius: 0.175, thickness: 0.01}            # [m], z = platform normal

platform_strut:                     # strut connected with the platform (also the central limb's)
  mass: 0.145047                    # [kg]
  com_offset: 0.15                  # [m] e_u: COM from A_i back along s_i
  solid: {shape: tube, outer_radius: 0.011, inner_radius: 0.008, length: 0.3}   # [m]

base_strut:                         # strut connected with the base (outer limbs only)
  mass: 0.099243                    # [kg]
  com_offset: 0.15                  # [m] e_d: COM from b_i along s_i
  solid: {shape: tube, outer_radius: 0.008, inner_radius: 0.005, length: 0.3}   # [m]

actuator:                           # ball screw + reduction + motor, same on all four limbs
  screw_lead: 0.01                  # [m/rev] l, ASSUMED
  reduction_ratio: 1.0              # [-] k, ASSUMED (motor turns per screw turn)
  rotor_inertia: 1.5e-6             # [kg m^2] J_m: screw + coupler + rotor, EXAMPLE: 1.5 x 1.0e-6
  # Joint ranges [m] of q0..q3 for the watchdog, ASSUMED (not in the paper).
  joint_limits:
    - [0.32, 0.58]
    - [0.32, 0.58]
    - [0.32, 0.58]
    - [0.32, 0.58]
  # EXAMPLE friction per actuator 0..3, on the motor side: tau_f = F_c tanh(w / w_s) + F_v w,
  # w the motor speed [rad/s] (doc/model.md, friction)
  friction:
    coulomb: [0.004, 0.003, 0.005, 0.0035]        # [N m] F_c
    viscous: [1.0e-5, 1.2e-5, 0.8e-5, 1.1e-5]     # [N m s/rad] F_v
    smoothing: 1.0                                # [rad/s] w_s
