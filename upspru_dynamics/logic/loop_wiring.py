"""
The closed loop's wiring: demo_setpoints -> dynamics_node -> plant_node (no ROS).

One home for what ``closed_loop.launch.py``, ``make run``
(``nodes.run_demo``), the loop's tests and benches (``devkit.loop_harness``)
and plant_node's command queue share: ``LOOP_DEPTH`` on every link,
dynamics_node's ``LOOP_MAX_SETPOINT_AGE``, and demo_setpoints'
``LOOP_DEMO_PARAMETERS`` (``loop_demo_arguments()``: the same as
command-line arguments). The three nodes started by hand with their
defaults need none of it (doc/ros.md).
"""

#: History depth of every link of the closed loop (closed_loop.launch.py, ``make run``, the
#: tests): 10 s of backlog at 1 kHz. On a loaded machine the loop runs slower than the
#: demo's real-time schedule and a backlog builds up; a KEEP_LAST queue shorter than the
#: backlog overwrites the oldest setpoints and commands (a gap the plant then integrates
#: under a held torque). 10000 is demo_setpoints' largest ``qos.depth``.
LOOP_DEPTH = 10000
#: dynamics_node's max_setpoint_age [s] in the closed loop: one setpoint topic may lag the
#: others (a reliable repair of a lost packet, a backlog) by up to this long without its
#: sets being dropped (the exact sync then keeps 320 partial sets per second of it).
LOOP_MAX_SETPOINT_AGE = 5.0
#: demo_setpoints' parameters in the closed loop (launch file, make run, the loop's tests and
#: bench): each setpoint as one message on setpoint/point (one DDS delivery, not three), and
#: answered by the plant alone (no subscription to actuator/command, the fallback for a loop
#: without a plant). Together ~10 % of the loop's CPU (doc/performance.md). flow_timeout
#: 0.2 s: DDS sometimes matches the plant's joint_states writer to the demo's reader ~2 s
#: after the demo saw the writer; with the default 2 s the demo held back that long at the
#: start and its stamps stayed behind the clock for the whole run. The loop's queues hold
#: LOOP_DEPTH, so going on at the schedule's pace meanwhile loses nothing.
LOOP_FLOW_TIMEOUT = 0.2
LOOP_DEMO_PARAMETERS = {'setpoint_topics': 'point', 'loop_topics': ['joint_states'],
                        'flow_timeout': LOOP_FLOW_TIMEOUT}


def loop_demo_arguments():
    """``LOOP_DEMO_PARAMETERS`` as command-line arguments: ['-p', 'name:=value', ...]."""
    return [arg for name, value in LOOP_DEMO_PARAMETERS.items()
            for arg in ('-p', f'{name}:=' + (f'[{", ".join(value)}]' if isinstance(value, list)
                                             else str(value)))]


__all__ = ['LOOP_DEMO_PARAMETERS', 'LOOP_DEPTH', 'LOOP_FLOW_TIMEOUT', 'LOOP_MAX_SETPOINT_AGE',
           'loop_demo_arguments']
