# 3UPS-PRU robot model (doc/model.md §2). SI units throughout.
# Values from the paper's Tables 1-4 unless marked ASSUMED (the paper's value was lost:
# a documented, configurable default). Inertias are derived from the `solid` of each body
# (aluminium solids reproduce the paper's masses exactly); give `inertia` instead to override.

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
  mass: 2.597704                    # [kg]
  com: [0.0, 0.0, 0.0]              # [m] in {P}, ASSUMED (paper: a0 at the COM, self-balanced)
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
  rotor_inertia: 1.0e-6             # [kg m^2] J_m: screw + coupler + rotor, ASSUMED
  # Joint ranges [m] of q0..q3 for the watchdog, ASSUMED (not in the paper).
  joint_limits:
    - [0.32, 0.58]
    - [0.32, 0.58]
    - [0.32, 0.58]
    - [0.32, 0.58]
