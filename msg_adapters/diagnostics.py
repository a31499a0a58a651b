"""
The nodes' statuses into diagnostic_msgs (DiagnosticStatus, DiagnosticArray).

Each node builds its status without ROS (dynamics_node: ``Watchdog``'s
level, reason and key values; plant_node: ``PlantServer.status``): a level
(0 OK, 1 WARN, 2 ERROR), a message and (key, value string) pairs. Here
they become messages, named after the node's plain name.
"""

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue

HARDWARE_ID = 'upspru'


def status_name(node_name):
    """Name of the watchdog's status for a node's plain name."""
    return f'{node_name}: singularity watchdog'


def watchdog_status(node_name, level, message, key_values):
    """Build the DiagnosticStatus from a level (0 OK, 1 WARN, 2 ERROR), message, key values."""
    return diagnostic_status(status_name(node_name), level, message, key_values)


def plant_status(node_name, level, message, key_values):
    """Build the plant's DiagnosticStatus, named ``<node name>: plant``."""
    return diagnostic_status(f'{node_name}: plant', level, message, key_values)


def diagnostic_status(name, level, message, key_values):
    """Build a DiagnosticStatus (hardware ``upspru``): level 0 OK, 1 WARN, 2 ERROR."""
    return DiagnosticStatus(level=bytes([level]), name=name, message=message,
                            hardware_id=HARDWARE_ID,
                            values=[KeyValue(key=k, value=v) for k, v in key_values])


def diagnostic_array(stamp, statuses):
    """Build a DiagnosticArray stamped ``stamp`` (builtin_interfaces/Time) holding ``statuses``."""
    msg = DiagnosticArray(status=list(statuses))
    msg.header.stamp = stamp
    return msg
