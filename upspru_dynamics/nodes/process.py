"""
The life of a node's process: init, make the node, spin, shut down cleanly (every main()).

``run_node(name, make_node, spin)``: Ctrl-C, SIGTERM and an external
shutdown end it with exit code 0 and no traceback. rclpy's signal handlers
shut the context down (the spin then ends with ``ExternalShutdownException``).
Our own Python handler, installed before ``rclpy.init`` so that rclpy's
handler chains to it, only records each signal. It raises nothing: a
``KeyboardInterrupt`` lands wherever the main thread is, inside a
``__del__`` or the shutdown's ``finally`` (seen on a loaded machine as
"Exception ignored in Future.__del__" on the second of two signals, which
``ros2 launch`` gives on Ctrl-C: the process group's and then launch's own).
Nor does it switch the signals to ``SIG_IGN``: a signal already received but
not yet handled is then reported as "Signal 15 ignored due to race
condition", with a traceback. A signal before ``rclpy.init`` has installed
rclpy's handler ends the process before it makes the node. Once the
context is shut down both signals are ignored: while Python finalizes, the
default action would kill the process (exit code -2).

``python_signals=True`` is for a node whose main thread publishes in its own
loop (``demo_setpoints``): rclpy's handler shuts the context down from
another thread, which can free a publisher while the main thread is inside
``publish`` (seen: SIGSEGV on Ctrl-C). Then rclpy installs no handler, and
the loop asks ``running(context)`` between two publishes; the context is
shut down here, after the loop.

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


#: Signals received by ``_note_signal`` (SIGINT, SIGTERM), in order.
_signalled = []


def _note_signal(signum, frame):
    """Record the signal; raise nothing (see the module docstring)."""
    _signalled.append(signum)


def note_signals():
    """Make SIGINT and SIGTERM only recorded (``running`` reads it), never raised."""
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, _note_signal)


def ignore_signals():
    """
    Ignore SIGINT and SIGTERM from now on: call it last, once the context is shut down.

    Python puts the default action back while the interpreter finalizes, and
    a signal then kills the process (exit code -2). Called from normal code
    (never from a handler), ``signal.signal`` first runs the handlers of
    signals already received, so none is left to be reported as ignored.
    """
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, signal.SIG_IGN)


def running(context):
    """Tell whether a loop should go on: ``context`` ok and no SIGINT or SIGTERM received."""
    return not _signalled and context.ok()


def shutting_down(context, timeout=1.0):
    """
    Tell whether ``context`` is, or within ``timeout`` s goes, down: an exception is the shutdown.

    rclpy's signal handler shuts the contexts down from another thread: a
    take or publish caught by it mid-way surfaces as an exception (e.g.
    pybind11's RuntimeError 'Unable to convert call argument') while the
    context is still ok for a moment. A recorded signal counts as the
    shutdown at once.
    """
    end = time.monotonic() + timeout
    while context.ok():
        if _signalled:
            return True
        if time.monotonic() >= end:
            return False
        time.sleep(0.01)
    return True


def run_node(name, make_node, spin, args=None, fatal=(ParameterError,), python_signals=False):
    """Run ``spin(make_node())`` in a fresh rclpy context; return the exit code (0 or 2)."""
    note_signals()              # before init: rclpy's handlers chain to ours
    rclpy.init(args=args, signal_handler_options=(
        SignalHandlerOptions.NO if python_signals else SignalHandlerOptions.ALL))
    node = None
    code = 0
    try:
        if _signalled:          # before rclpy's handlers were there to shut the context down
            return code
        node = make_node()
        spin(node)
    except fatal as exc:
        rclpy.logging.get_logger(name).fatal(str(exc))
        code = 2
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except Exception:
        if not _signalled:      # a take or publish cut short by the signal's shutdown
            raise
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()    # puts rclpy's handlers' predecessors (ours) back
        ignore_signals()
    return code


__all__ = ['ignore_signals', 'note_signals', 'run_node', 'running', 'shutting_down']
