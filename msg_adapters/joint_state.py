"""
sensor_msgs/JointState commands into actuator order.

``command_values`` reads an ``actuator/command`` message by name into the
order of ``joint_names``: a ``logic.plant_server.Command`` (q [m], qd
[m/s], effort [N m]), or ValueError saying why not. Conversions
only: the plant's rules live in the core and ``logic.plant_server``.
"""

from upspru_dynamics.logic.plant_server import Command

from .setpoint import stamp_ns


def joint_order(msg_names, joint_names):
    """
    Index into the message's arrays of each of ``joint_names`` (a tuple), or a reason (str).

    The message must name each joint exactly once and nothing else.
    """
    names = list(msg_names)
    if names == list(joint_names):
        return tuple(range(len(names)))
    if len(names) != len(joint_names) or set(names) != set(joint_names):
        return f'names {names} are not the joints {list(joint_names)}'
    return tuple(names.index(name) for name in joint_names)


def command_values(msg, joint_names):
    """
    Return the ``logic.plant_server.Command`` of a JointState, in ``joint_names`` order.

    Empty ``velocity`` or ``effort`` arrays mean zero (the JointState
    convention for a field not given). ValueError saying why when the names
    or the array lengths do not fit.
    """
    order = joint_order(msg.name, joint_names)
    if isinstance(order, str):
        raise ValueError(order)
    n = len(order)
    values = []
    for field, arr in (('position', msg.position), ('velocity', msg.velocity),
                       ('effort', msg.effort)):
        if len(arr) == 0 and field != 'position':
            values.append([0.0] * n)
        elif len(arr) != n:
            raise ValueError(f'{field} has {len(arr)} values for {n} names')
        else:
            values.append([float(arr[k]) for k in order])
    stamp = msg.header.stamp
    return Command(stamp_ns(stamp), (stamp.sec, stamp.nanosec), *values)
