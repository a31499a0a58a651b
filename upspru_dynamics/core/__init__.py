"""
The physics of the 3UPS-PRU robot: numpy only (PyYAML reads the robot file), no ROS.

``parameters`` (robot YAML -> validated ``RobotParameters``, read by
``yaml12``), ``state`` (``PlatformState`` and the named ``Column``s),
``kinematics`` (pose, limb rates, singularity measure), ``dynamics``
(virtual-work torques split by body and cause), ``model`` (``RobotModel``:
immutable parameters and precomputed ``geometry``; ``solve``,
``solve_batch``), ``checks`` (the input checks and their tolerances),
``solution`` (the flat result layout), ``forward`` (forward kinematics and
dynamics), ``simulation`` (plant, servo drives, the closed loop's time rule,
``simulate``), ``regressor`` (the torque as linear in the dynamic
parameters, tau = Y pi, and the base parameters), ``trajectory`` (reference
example, point-to-point), ``work`` (energy of a motion), ``allocator`` (the
batch heap policy).
Conventions: base frame {B}, z up, SI units, quaternions (x, y, z, w).
"""
