"""
The life of a node's process: init, make the node, spin, shut down cleanly (every main()).

``run_node(name, make_node, spin)``: Ctrl-C, SIGTERM and an external
shutdown end it with exit code 0 and no traceback (rclpy's handlers shut the
context down, ``ExternalShutdownException``, or raise ``KeyboardInterrupt``;
both are the normal end). From then on both signals are ignored, so a second
one (``ros2 launch`` signals the process group and then each child) cannot
interrupt ``destroy_node``.

``python_signals=True`` is for a node whose main thread publishes in its own
loop (``demo_setpoints``): rclpy's signal handler shuts the context down
from another thread, which can free a publisher while the main thread is
inside ``publish`` (seen: SIGSEGV on Ctrl-C). Instead SIGINT and SIGTERM then
raise ``KeyboardInterrupt`` in the main thread, between two Python
statements, and the context is shut down here, after the loop.

A ``ParameterError`` (or another of ``fatal``) while making the node or
spinning is logged as one FATAL line naming the parameter and its range,
and gives exit code 2.

``shutting_down(context)``: whether an exception in a spin loop is the
signal's shutdown (the context goes down within a moment) or a real error.
"""

import signal
import time

import rclpy
from rclpy.executors import ExternalShutdownException
from rclpy.signals import SignalHandlerOptions
from upspru_dynamics.nodes.node_parameters import ParameterError


def quiet_signals():
    """Ignore SIGINT and SIGTERM from now on (the process is shutting down)."""
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, signal.SIG_IGN)


#: Signals received by ``_interrupt`` (Python's own handlers, ``python_signals``).
_signalled = []


def _interrupt(signum, frame):
    _signalled.append(signum)
    raise KeyboardInterrupt(signal.Signals(signum).name)


def shutting_down(context, timeout=1.0):
    """
    Tell whether ``context`` is, or within ``timeout`` s goes, down: an exception is the shutdown.

    rclpy's signal handler raises KeyboardInterrupt at once but shuts the
    contexts down from another thread: an interrupt inside a C call (a take
    converting its message, a publish) surfaces as another exception (e.g.
    pybind11's RuntimeError 'Unable to convert call argument') while the
    context is still ok for a moment.
    """
    end = time.monotonic() + timeout
    while context.ok():
        if _signalled:          # our own handler: the interrupt was lost inside a C call
            return True
        if time.monotonic() >= end:
            return False
        time.sleep(0.01)
    return True


def run_node(name, make_node, spin, args=None, fatal=(ParameterError,), python_signals=False):
    """Run ``spin(make_node())`` in a fresh rclpy context; return the exit code (0 or 2)."""
    if python_signals:
        rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
        for sig in (signal.SIGINT, signal.SIGTERM):
            signal.signal(sig, _interrupt)
    else:
        rclpy.init(args=args)
    node = None
    code = 0
    try:
        node = make_node()
        spin(node)
    except fatal as exc:
        rclpy.logging.get_logger(name).fatal(str(exc))
        code = 2
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except Exception:
        if not _signalled:      # a signal lost inside a C call surfaces as another error
            raise
    finally:
        quiet_signals()
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
    return code


__all__ = ['quiet_signals', 'run_node', 'shutting_down']
