"""
The life of a node's process: init, make the node, spin, shut down cleanly (every main()).

``run_node(name, make_node, spin)``: Ctrl-C, SIGTERM and an external
shutdown end it with exit code 0; a ``ParameterError`` while making the
node is logged as FATAL (it names the parameter and its range) and gives 2.
"""

import rclpy
from rclpy.executors import ExternalShutdownException
from upspru_dynamics.nodes.node_parameters import ParameterError


def run_node(name, make_node, spin, args=None):
    """Run ``spin(make_node())`` in a fresh rclpy context; return the exit code."""
    rclpy.init(args=args)
    node = None
    code = 0
    try:
        node = make_node()
        spin(node)
    except ParameterError as exc:
        rclpy.logging.get_logger(name).fatal(str(exc))
        code = 2
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
    return code


__all__ = ['run_node']
