"""
The parameters of dynamics_node, each written once (doc/interface.md, Node `dynamics_node`).

``TABLE`` (a ``param_table.Table``) is the one source of every name,
default, description and allowed range: the node declares it
(``nodes.node_parameters``), ``WatchdogConfig`` and the singularity map
take their defaults from ``DEFAULTS``, and a test holds
``config/dynamics_node.yaml`` to it. No ROS here.
"""

from .param_table import Below, Check, Interval, OneOf, Parameter, Table
from .shared_parameters import (AUTOSTART_DESCRIPTION, FRAME_RULE, JOINT_NAMES,
                                JOINT_NAMES_RULE, MARKERS_RATE, MARKERS_RATE_DEFAULT,
                                NON_NEGATIVE, PAYLOAD_PARAMETERS, POSITIVE, RigidPayload)

TABLE = Table((
    Parameter('model_file', '', "robot YAML (doc: robot parameters); '' = the packaged "
              'config/robot.yaml', Check(lambda v: True, 'a readable robot YAML file')),
    Parameter('joint_names', list(JOINT_NAMES),
              'JointState names of actuators 0..3 on actuator/command', JOINT_NAMES_RULE),
    Parameter('base_frame', 'base', 'frame_id every setpoint header must carry', FRAME_RULE),
    Parameter('sync_policy', 'exact',
              'exact: pose, twist and accel with the same stamp; latest: each pose with the '
              'newest twist and accel', OneOf('exact', 'latest')),
    Parameter('max_setpoint_age', 0.1,
              '[s] stamp difference beyond which a partial set (exact) is dropped or a '
              'twist/accel (latest) counts as zero', POSITIVE),
    Parameter('stale_timeout', 0.5, '[s] no setpoint for this long while commands flowed: '
              'WARN', POSITIVE),
    Parameter('effort_mode', 'motor_torque',
              'effort on actuator/command: motor_torque [N m] or joint_force (axial) [N]',
              OneOf('motor_torque', 'joint_force')),
    Parameter('effort_limit', 1.0, '[N m] |motor torque| above it: ERROR (in either '
              'effort_mode)', POSITIVE),
    Parameter('publish_breakdown', False,
              'publish actuator/effort_breakdown (8 x 4: by body, by cause)'),
    Parameter('on_error', 'hold',
              'on ERROR: hold (publish nothing) or zero_effort (last valid positions, zero '
              'velocity and effort)', OneOf('hold', 'zero_effort')),
    Parameter('position_tolerance', 1e-4,
              'x/y of A0, its velocity and acceleration may be off zero by this (own unit)',
              NON_NEGATIVE),
    Parameter('quaternion_tolerance', 1e-3,
              'allowed | |q| - 1 | of the orientation (then normalised)',
              Interval(0.0, 0.5, high_open=True)),
    Parameter('watchdog.warn_threshold', 0.01, 'inverse condition below it: WARN',
              Interval(0.0, 1.0, low_open=True), also='above watchdog.error_threshold'),
    Parameter('watchdog.error_threshold', 0.004,
              'inverse condition below it: ERROR, no command',
              Interval(0.0, 1.0, low_open=True, high_open=True),
              also='below watchdog.warn_threshold'),
    Parameter('watchdog.hysteresis', 0.2,
              'singularity ERROR clears above error_threshold * (1 + hysteresis)',
              NON_NEGATIVE),
    Parameter('watchdog.joint_margin', 0.005, '[m] a joint this close to a limit: WARN',
              NON_NEGATIVE),
    Parameter('diagnostics_rate', 10.0, '[Hz] rate of the watchdog status on /diagnostics',
              POSITIVE),
    Parameter('qos.depth', 10, 'history depth of every setpoint and command topic '
              '(start-up only)', Interval(1), read_only=True),
    Parameter('qos.reliability', 'reliable', 'reliability of the setpoint and command topics '
              '(start-up only)', OneOf('reliable', 'best_effort'), read_only=True),
    Parameter('publish_effort_command', False,
              "publish actuator/effort_command (each command's 4 efforts, for "
              'JointGroupEffortController)'),
    Parameter('max_trajectory_points', 100000,
              'most points a trajectory/platform message may have (more: rejected)',
              Interval(1, 2 ** 31 - 1)),
    Parameter('measured_state.max_rate', 100.0,
              '[Hz] most joint_states per second turned into platform/pose (0: every one)',
              NON_NEGATIVE),
    Parameter('markers.rate', MARKERS_RATE_DEFAULT,
              '[Hz] most robot_markers (MarkerArray of the commanded robot) per second '
              '(0: none)', MARKERS_RATE),
    Parameter('autostart', True, AUTOSTART_DESCRIPTION, read_only=True),
    Parameter('max_latency', 0.0,
              '[s] a set whose stamp is older than the node clock now minus this when taken '
              'is not served, counted setpoints_late (WARN); 0: off', Interval(0.0, 10.0)),
    *PAYLOAD_PARAMETERS,
    Parameter('payload.transition_time', 0.5, '[s] of setpoint stamps over which a change of '
              'the payload fed forward is ramped in (never a step)', Interval(0.0, 10.0)),
    Parameter('payload.estimate', False, 'estimate the payload online from joint_states '
              "(the drives' efforts) at the served setpoints"),
    Parameter('payload.adapt', False, 'feed the estimate forward once it is trusted (else '
              'the declared payload)'),
    Parameter('payload.memory', 10.0, '[s] forgetting time of the estimate: samples older '
              'than about this weigh little', POSITIVE),
    Parameter('payload.rate', 10.0, '[Hz] updates of the estimate (each run in stages, one '
              'after each command served), payload/estimate and its status (0: updated at '
              '10 Hz, nothing published)', Interval(0.0, 100.0)),
), cross=(Below('watchdog.error_threshold', 'watchdog.warn_threshold'), RigidPayload()))
DEFAULTS = TABLE.defaults

__all__ = ['DEFAULTS', 'TABLE']
