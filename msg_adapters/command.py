"""
Core results into the node's output messages, preallocated and refilled in place.

``actuator/command`` (sensor_msgs/JointState): position q [m], velocity
q_dot [m/s], effort motor torque [N m] or axial force [N].
``actuator/effort_breakdown`` (std_msgs/Float64MultiArray): 8 x 4, rows
``BREAKDOWN_ROWS``, row-major; ``layout.dim[0]`` component (size 8, stride
32), ``layout.dim[1]`` actuator (size 4, stride 4).
"""

from array import array

import numpy as np
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray, MultiArrayDimension
from upspru_dynamics import BODIES, CAUSES

#: Row labels of the breakdown: the bodies, then the causes.
BREAKDOWN_ROWS = tuple(BODIES) + tuple(CAUSES)
ACTUATORS = 4


def new_joint_state(names):
    """Make a JointState for ``names`` (4) with zeroed position, velocity and effort arrays."""
    msg = JointState()
    msg.name = list(names)
    msg.position = array('d', bytes(8 * ACTUATORS))
    msg.velocity = array('d', bytes(8 * ACTUATORS))
    msg.effort = array('d', bytes(8 * ACTUATORS))
    return msg


def fill_joint_state(msg, stamp, position, velocity, effort):
    """
    Write a command into ``msg`` (from ``new_joint_state``) in place; stamp is copied.

    ``position``, ``velocity``, ``effort``: (4,) arrays (or scalars to broadcast).
    """
    msg.header.stamp.sec = stamp.sec
    msg.header.stamp.nanosec = stamp.nanosec
    for field, values in ((msg.position, position), (msg.velocity, velocity),
                          (msg.effort, effort)):
        if isinstance(values, (int, float)):
            field[0] = field[1] = field[2] = field[3] = float(values)
        else:
            field[0], field[1], field[2], field[3] = (
                values.tolist() if isinstance(values, np.ndarray) else values)


def new_breakdown():
    """Make a Float64MultiArray 8 x 4 with the doc/interface.md layout and zeroed data."""
    msg = Float64MultiArray()
    rows = len(BREAKDOWN_ROWS)
    msg.layout.dim = [
        MultiArrayDimension(label='component', size=rows, stride=rows * ACTUATORS),
        MultiArrayDimension(label='actuator', size=ACTUATORS, stride=ACTUATORS),
    ]
    msg.layout.data_offset = 0
    msg.data = array('d', bytes(8 * rows * ACTUATORS))
    return msg


def fill_breakdown(msg, by_body, by_cause, scale=1.0):
    """Write the (4, 4) by-body and by-cause splits (rows in BODIES / CAUSES order) times scale."""
    view = np.frombuffer(msg.data, dtype=np.float64).reshape(len(BREAKDOWN_ROWS), ACTUATORS)
    np.multiply(by_body, scale, out=view[:4])
    np.multiply(by_cause, scale, out=view[4:])
