# Motor catalog for `python -m upspru_dynamics size ... --motors motors.yaml`.
#
# ILLUSTRATIVE VALUES ONLY: these entries are made-up motors of plausible sizes, to show
# the format and try the tool. They are no vendor's data. Copy this file and put your
# candidates' datasheet values in it before you choose a motor.
#
# Format: one top-level key `motors`, a list; each motor has exactly these keys:
#   name           unique string
#   rated_torque   continuous torque [N m]; compared with the RMS torque the motion needs
#   peak_torque    peak torque [N m] (>= rated_torque); compared with the peak |torque|
#   max_speed      maximum speed [rpm]; compared with the peak |motor speed|
#   rotor_inertia  [kg m^2]; used in place of the robot model's actuator.rotor_inertia
#                  (the model's value also counts screw and coupler: add theirs to the
#                  motor's if they matter)
# A value is a plain number in the unit above, or a string '<number> <unit>' in another
# unit: torque N*m, mN*m, N*cm, oz*in, lbf*in; speed rpm, rev/min, rev/s, rad/s;
# inertia kg*m^2, kg*cm^2, kg*mm^2, g*cm^2, g*mm^2. Numbers are YAML 1.2 (1e-6 is a float).

motors:
  - name: EXAMPLE-30W (illustrative)
    rated_torque: 0.095
    peak_torque: 0.29
    max_speed: 5000
    rotor_inertia: 1.2e-6

  - name: EXAMPLE-50W (illustrative)
    rated_torque: 0.16
    peak_torque: 0.48
    max_speed: 5000
    rotor_inertia: 2.5e-6

  - name: EXAMPLE-100W (illustrative)      # the same kind of values, written with units
    rated_torque: '320 mN*m'
    peak_torque: '950 mN*m'
    max_speed: '524 rad/s'
    rotor_inertia: '0.051 kg*cm^2'

  - name: EXAMPLE-STEPPER (illustrative)   # a small motor that falls short on some axes
    rated_torque: 0.04
    peak_torque: 0.06
    max_speed: 600
    rotor_inertia: 5e-7
