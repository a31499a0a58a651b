"""
One ``main`` for every executable: init, build the node, spin, clean shutdown.

SIGINT and SIGTERM end the run with exit code 0 and no traceback: rclpy's
handlers shut the context down (``ExternalShutdownException``) or raise
``KeyboardInterrupt``; both are the normal end. From then on both signals
are ignored, so a second one (``ros2 launch`` sends SIGINT to the process
group and again to each child) cannot interrupt ``destroy_node``.
"""

import signal

import rclpy
from rclpy.executors import ExternalShutdownException


def quiet_signals():
    """Ignore SIGINT and SIGTERM from now on (the process is shutting down)."""
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, signal.SIG_IGN)


def run_node(name, build, spin, args=None, fatal=()):
    """
    rclpy.init, ``node = build()``, ``spin(node)`` until shutdown; return the exit code.

    0 on SIGINT, SIGTERM or external shutdown; 2 when ``build`` or ``spin``
    raises one of ``fatal`` (logged as FATAL, one line, under ``name``).
    """
    rclpy.init(args=args)
    node = None
    code = 0
    try:
        node = build()
        spin(node)
    except fatal as exc:
        rclpy.logging.get_logger(name).fatal(str(exc))
        code = 2
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        quiet_signals()
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
    return code
