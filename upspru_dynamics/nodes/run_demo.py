"""
make run: the closed loop demo_setpoints -> dynamics_node -> plant_node on the packaged defaults.

Starts the three as subprocesses (``python -m upspru_dynamics.nodes.<exe>``,
as ``closed_loop.launch.py`` configures them), then prints about once a
second the command rate [Hz], the latency [ms] from the setpoint's arrival
to its command's arrival, both seen here (p50 / max over the second: the
controller's own delay and one hop, whatever the stamps say), how far the
commands run behind their stamps (the demo's schedule: a loop slower than
real time, or a stall, shows there), the watchdog level, the tracking error
(max |q - q_cmd| over the second, the plant's joint state against the
command of the same stamp) and the plant's status (its steps, their rate
since the last line, its counters), after a first line that says what each
figure is, until Ctrl-C or SIGTERM,
or for ``DURATION`` seconds if that environment variable is set.
``USE_FEEDFORWARD=false`` runs the drives as PD alone; ``PLANT_MODEL=file``
gives the plant another robot YAML. Stops its children with SIGINT (then
SIGKILL).
"""

import os
from pathlib import Path
import signal
import subprocess
import sys
import time

from diagnostic_msgs.msg import DiagnosticArray
from msg_adapters import NS_PER_S, stamp_ns
from msg_adapters.cdr import CdrError, read_single_point
import numpy as np
import rclpy
from rclpy.executors import ExternalShutdownException
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.signals import SignalHandlerOptions
from sensor_msgs.msg import JointState
from trajectory_msgs.msg import MultiDOFJointTrajectory
from upspru_dynamics.logic.loop_wiring import (loop_demo_arguments, LOOP_DEPTH,
                                               LOOP_MAX_SETPOINT_AGE)
from upspru_dynamics.logic.watchdog import LEVEL_NAMES
from upspru_dynamics.nodes.lean_spin import lean_group, LeanSpinner
from upspru_dynamics.nodes.process import ignore_signals, note_signals, running


def packaged_node_yaml():
    """Path of config/dynamics_node.yaml (source tree or install prefix)."""
    here = Path(__file__).resolve()
    candidates = [here.parents[2] / 'config' / 'dynamics_node.yaml',
                  Path(sys.prefix) / 'share' / 'upspru_dynamics' / 'config' / 'dynamics_node.yaml']
    if len(here.parents) > 5:
        candidates.append(here.parents[5] / 'share' / 'upspru_dynamics' / 'config'
                          / 'dynamics_node.yaml')
    for path in candidates:
        if path.is_file():
            return path
    raise FileNotFoundError('dynamics_node.yaml not found in ' + ', '.join(map(str, candidates)))


def start(module, *ros_args):
    """
    Start ``python -m upspru_dynamics.nodes.<module> --ros-args ...`` in its own session.

    Ctrl-C then reaches only this process, which stops the children in order.
    """
    return subprocess.Popen([sys.executable, '-m', f'upspru_dynamics.nodes.{module}',
                             '--ros-args', *ros_args], start_new_session=True)


def stop(proc, timeout=5.0):
    """SIGINT, then SIGKILL after ``timeout`` s; return the exit code."""
    if proc.poll() is None:
        proc.send_signal(signal.SIGINT)
        try:
            proc.wait(timeout)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()
    return proc.returncode


LEGEND = ("each second: commands [Hz] on actuator/command; latency from a setpoint's arrival "
          "here to its command's; behind stamps: how far each command's stamp (the time its "
          "setpoint is for) is behind the clock when it arrives here (the loop's lag, and this "
          "monitor's own if it falls behind); the watchdog; tracking max|q - q_cmd| (plant "
          "against command, same stamp); the plant's status: steps and their rate, its time "
          "behind the clock (the loop's lag alone), its counters")


def plant_lag_ms(published_ns, plant_time):
    """[ms] how far the plant's time (its status key ``time``) is behind its status's stamp."""
    sec, _, fraction = plant_time.partition('.')
    if not sec.isdigit() or not fraction.isdigit():
        return None
    return (published_ns - (int(sec) * NS_PER_S + int(fraction.ljust(9, '0')[:9]))) * 1e-6


class Monitor:
    """Collects latencies, tracking errors, watchdog and plant status; one line per period."""

    def __init__(self, node):
        self.node = node
        self.latencies = []
        self.behind = []
        self.arrivals = {}                # setpoint stamp [ns] -> its arrival here [ns]
        self.level = None
        self.reason = ''
        self.plant = {}
        self.plant_level = None
        self.commanded = {}               # stamp [ns] -> q_cmd, until its joint state comes
        self.tracking = 0.0
        qos = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=LOOP_DEPTH,
                         reliability=ReliabilityPolicy.RELIABLE)
        self.command_sub = node.create_subscription(JointState, 'actuator/command',
                                                    self.on_command, qos,
                                                    callback_group=lean_group())
        self.state_sub = node.create_subscription(JointState, 'joint_states', self.on_state,
                                                  qos, callback_group=lean_group())
        # the loop's setpoints come on setpoint/point (LOOP_DEMO_PARAMETERS); only their stamps
        self.point_sub = node.create_subscription(MultiDOFJointTrajectory, 'setpoint/point',
                                                  self.on_point, qos,
                                                  callback_group=lean_group(), raw=True)
        # served by the lean loop too: left to the housekeeping executor (one callback a
        # poll, its timers first) the statuses were taken far slower than they came, and the
        # plant's printed counters stayed at one value for 20-36 s while the loop ran
        self.status_sub = node.create_subscription(
            DiagnosticArray, '/diagnostics', self.on_diagnostics, QoSProfile(
                history=HistoryPolicy.KEEP_LAST, depth=100,
                reliability=ReliabilityPolicy.RELIABLE), callback_group=lean_group())
        self.last = time.monotonic()
        self.last_steps = None            # (plant steps, when) at the last report
        self.plant_lag = None             # [ms] the plant's time behind the clock

    def on_point(self, raw):
        try:
            sec, nanosec = read_single_point(raw)[0]
        except CdrError:
            return
        if len(self.arrivals) < 10 * LOOP_DEPTH:          # bounded if nothing answers
            self.arrivals[sec * NS_PER_S + nanosec] = time.monotonic_ns()

    def on_command(self, msg):
        now = time.time_ns()
        stamp = stamp_ns(msg.header.stamp)
        self.behind.append((now - stamp) * 1e-6)
        arrived = self.arrivals.pop(stamp, None)
        if arrived is not None:
            self.latencies.append((time.monotonic_ns() - arrived) * 1e-6)
        if len(self.commanded) < 10 * LOOP_DEPTH:        # bounded if the plant is absent
            self.commanded[stamp] = msg.position.tolist()

    def on_state(self, msg):
        q_cmd = self.commanded.pop(stamp_ns(msg.header.stamp), None)
        if q_cmd is not None:
            self.tracking = max(self.tracking, *(abs(a - b) for a, b in zip(msg.position, q_cmd)))

    def on_diagnostics(self, msg):
        for status in msg.status:
            if status.name.startswith('dynamics_node'):
                self.level = status.level[0]
                self.reason = status.message
            elif status.name.startswith('plant_node'):
                self.plant_level = status.level[0]
                self.plant = {kv.key: kv.value for kv in status.values}
                self.plant_lag = plant_lag_ms(stamp_ns(msg.header.stamp),
                                              self.plant.get('time', 'none'))

    def steps_rate(self, now):
        """Return the plant's steps per second since the last report (text), from its status."""
        steps = self.plant.get('steps', '')
        if not steps.isdigit():
            return '-'
        last, self.last_steps = self.last_steps, (int(steps), now)
        if last is None or now <= last[1]:
            return '-'
        return f'{(int(steps) - last[0]) / (now - last[1]):.0f}'

    def report(self):
        now = time.monotonic()
        period, self.last = now - self.last, now
        lat, self.latencies = np.array(self.latencies), []
        behind, self.behind = np.array(self.behind), []
        level = LEVEL_NAMES.get(self.level, 'no status yet')
        tracking, self.tracking = self.tracking, 0.0
        plant = self.plant
        median = plant.get('step_time_median_ms', '-')
        plant_line = (f'plant {LEVEL_NAMES.get(self.plant_level, "no status yet")} '
                      f'(steps {plant.get("steps", "-")}, {self.steps_rate(now)}/s, '
                      + ('' if self.plant_lag is None else
                         f'{self.plant_lag:.1f} ms behind the clock, ')
                      + 'ignored '
                      f'{plant.get("commands_ignored", "-")}, saturated '
                      f'{plant.get("saturated", "-")}, gaps {plant.get("gaps", "-")}, '
                      f'step p50 since start '
                      f'{"-" if median in ("nan", "-") else median + " ms"}'
                      + ('' if self.plant_level in (0, None) else ': ' + plant.get('reason', ''))
                      + ')')
        if behind.size:
            latency = (f'latency p50 {np.median(lat):6.3f} ms max {lat.max():7.3f} ms'
                       if lat.size else 'latency -')
            print(f'commands {behind.size / period:7.1f} Hz   {latency}   behind stamps p50 '
                  f'{np.median(behind):8.1f} ms   watchdog {level}'
                  f'{"" if self.level == 0 else ": " + self.reason}   tracking max|q - q_cmd| '
                  f'{tracking:.2e} m   {plant_line}', flush=True)
        else:
            print(f'commands       0 Hz   watchdog {level}: {self.reason}   {plant_line}',
                  flush=True)


class _Done(Exception):
    """End of the demo (DURATION reached, or a child exited: the message)."""


def main():
    """Run the demo; exit 0 on Ctrl-C, SIGTERM or after DURATION seconds."""
    duration = float(os.environ.get('DURATION', 0) or 0)
    note_signals()      # recorded only (never raised); also when started with SIGINT ignored
    plant = ['-p', f"use_feedforward:={os.environ.get('USE_FEEDFORWARD', 'true')}"]
    if os.environ.get('PLANT_MODEL'):
        plant += ['-p', f"model_file:={os.environ['PLANT_MODEL']}"]
    depth = f'qos.depth:={LOOP_DEPTH}'
    children = [start('plant_node', *plant),
                start('dynamics_node', '--params-file', str(packaged_node_yaml()), '-p', depth,
                      '-p', f'max_setpoint_age:={LOOP_MAX_SETPOINT_AGE}'),
                start('demo_setpoints', '-p', 'stamps:=schedule', '-p', 'start_hold:=2.0',
                      '-p', depth, *loop_demo_arguments())]
    rclpy.init(signal_handler_options=SignalHandlerOptions.NO)
    node = rclpy.create_node('run_demo_monitor')
    code = 0
    try:
        monitor = Monitor(node)
        print(LEGEND, flush=True)
        node.create_timer(1.0, monitor.report)
        end = time.monotonic() + duration if duration > 0 else None

        def watch():
            if end is not None and time.monotonic() >= end:
                raise _Done()
            for child in children:
                if child.poll() is not None:
                    raise _Done(*(() if child.returncode == 0 else
                                  (f'{child.args[2]} exited with {child.returncode}',)))

        node.create_timer(0.1, watch)
        spinner = LeanSpinner(node, [monitor.point_sub, monitor.command_sub, monitor.state_sub,
                                     monitor.status_sub])
        spinner.spin_while(lambda: running(node.context))
    except _Done as done:
        if done.args:
            print(done.args[0], file=sys.stderr)
            code = 1
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
        for child in reversed(children):
            stop(child)
        ignore_signals()
    return code


if __name__ == '__main__':
    sys.exit(main())
