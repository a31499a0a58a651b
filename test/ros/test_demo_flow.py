"""
demo_setpoints' start when the loop's answers reach it late.

DDS matches each side of a link on its own: the demo can see the plant's
``joint_states`` publisher a few seconds before that publisher's samples
reach the demo. A test-side loop here answers every setpoint on
``setpoint/point`` with a JointState of its stamp, but only from
``SILENT`` s after the first setpoint on (as such a link does). With the
closed loop's demo parameters (``LOOP_DEMO_PARAMETERS``: ``flow_timeout``
0.2 s) the demo goes on at the schedule's pace after 0.2 s of silence, so
once the answers come its stamps are at most that far behind the clock
(the start's slow windows), not ``SILENT`` s, and none is skipped.

With both answer topics (the defaults: ``joint_states``, then
``actuator/command``), the window counts the end of the loop:
``SplitLoop`` answers each setpoint on ``actuator/command`` at once and on
``joint_states`` only ``DELAY`` s later, and the demo must never be more
than ``flow_window`` setpoints ahead of the joint states (an answer
credited to the wrong topic lets it run ahead on the commands).
"""

from collections import deque
import threading
import time

from devkit import harness
from msg_adapters.cdr import read_single_point
import numpy as np
import pytest
import rclpy
from rclpy.executors import SingleThreadedExecutor
from sensor_msgs.msg import JointState
from trajectory_msgs.msg import MultiDOFJointTrajectory
from upspru_dynamics.core.units import NS_PER_S
from upspru_dynamics.logic.loop_wiring import loop_demo_arguments, LOOP_FLOW_TIMEOUT
from upspru_dynamics.testing import reliable, spin_in_thread

DOMAIN = 'demo_flow'
NS = '/test_demo_flow'
RATE = 500.0                     # [Hz] setpoints
SILENT = 1.5                     # [s] the answers start this long after the first setpoint
PERIOD_NS = int(NS_PER_S / RATE)
DELAY = 0.3                      # [s] SplitLoop's joint state after its command
WINDOW = 8                       # demo_setpoints' default flow_window


class LateLoop:
    """Records setpoint/point stamps and their arrival; answers them from SILENT s on."""

    def __init__(self):
        self.context = rclpy.Context()
        rclpy.init(context=self.context, args=[], domain_id=harness.domain(DOMAIN))
        self.node = rclpy.create_node('late_loop', namespace=NS, context=self.context)
        qos = reliable(1000)
        self.answers = self.node.create_publisher(JointState, 'joint_states', qos)
        self.node.create_subscription(MultiDOFJointTrajectory, 'setpoint/point', self._on_point,
                                      qos, raw=True)
        self.lock = threading.Lock()
        self.stamps, self.arrivals = [], []          # [ns] the setpoint's, time.time_ns()
        self.first = None                            # monotonic time of the first setpoint
        self.answering_since = None                  # time.time_ns() of the first answer
        self.msg = JointState(name=['act0', 'act1', 'act2', 'act3'], position=[0.0] * 4,
                              velocity=[0.0] * 4, effort=[0.0] * 4)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self.thread = spin_in_thread(self.executor, self.context)

    def _on_point(self, raw):
        sec, nanosec = read_single_point(raw)[0]
        now = time.monotonic()
        with self.lock:
            self.stamps.append(sec * NS_PER_S + nanosec)
            self.arrivals.append(time.time_ns())
            if self.first is None:
                self.first = now
            if now - self.first < SILENT:
                return
            if self.answering_since is None:
                self.answering_since = self.arrivals[-1]
        self.msg.header.stamp.sec, self.msg.header.stamp.nanosec = sec, nanosec
        self.answers.publish(self.msg)

    def close(self):
        rclpy.try_shutdown(context=self.context)
        self.thread.join(2.0)
        self.executor.shutdown(0.5)
        self.node.destroy_node()


@pytest.fixture(scope='module')
def prefix():
    return harness.install_prefix()


def test_a_late_answer_link_does_not_leave_the_stamps_behind_the_clock(prefix):
    assert LOOP_FLOW_TIMEOUT < SILENT / 2
    loop = LateLoop()
    demo = None
    try:
        demo = harness.NodeProcess(
            [harness.executable(prefix, 'demo_setpoints'), '--ros-args', '-r', f'__ns:={NS}',
             '-p', f'rate:={RATE}', '-p', 'start_hold:=0.5', '-p', 'qos.depth:=1000',
             *loop_demo_arguments()], env=harness.ros_env(DOMAIN, prefix))
        assert harness.wait_for(lambda: loop.answering_since is not None, 30.0), demo.output()
        assert harness.wait_for(
            lambda: loop.arrivals[-1] > loop.answering_since + NS_PER_S, 10.0), \
            demo.output()
        with loop.lock:
            stamps, arrivals = np.array(loop.stamps), np.array(loop.arrivals)
            since = loop.answering_since
        output = demo.output()
    finally:
        if demo is not None:
            assert demo.stop() == 0, demo.output()
        loop.close()
    assert 'no answer on joint_states for 0.2 s' in output, output
    # every setpoint of the schedule came, in order: none skipped, none repeated
    steps = np.diff(stamps)
    assert np.all(steps == PERIOD_NS), np.unique(steps)
    # answered for 0.5..1 s: the stamps lag the clock by what the silent start cost, about
    # flow_timeout (0.17 s measured; with the default 2 s: 1.19 s, ~SILENT), and by the
    # delivery; the margin is for a loaded machine's stalls of the demo
    answered = arrivals > since + 500_000_000
    lag = (arrivals - stamps)[answered] * 1e-9
    assert answered.sum() > 0.4 * RATE
    assert np.median(lag) < LOOP_FLOW_TIMEOUT + 0.3 < SILENT / 2, (np.median(lag), lag.max())


class SplitLoop:
    """Answers each setpoint/point on actuator/command at once, on joint_states DELAY s later."""

    def __init__(self, namespace):
        self.context = rclpy.Context()
        rclpy.init(context=self.context, args=[], domain_id=harness.domain(DOMAIN))
        self.node = rclpy.create_node('split_loop', namespace=namespace, context=self.context)
        qos = reliable(1000)
        self.commands = self.node.create_publisher(JointState, 'actuator/command', qos)
        self.states = self.node.create_publisher(JointState, 'joint_states', qos)
        self.node.create_subscription(MultiDOFJointTrajectory, 'setpoint/point', self._on_point,
                                      qos, raw=True)
        self.node.create_timer(0.001, self._on_timer)
        self.lock = threading.Lock()
        self.due = deque()                  # (monotonic time, stamp) of joint states owed
        self.received = self.answered = 0   # setpoints received, joint states published
        self.ahead = []                     # (monotonic time, received - answered) per setpoint
        self.first_state = None             # monotonic time of the first joint state
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self.thread = spin_in_thread(self.executor, self.context)

    @staticmethod
    def _answer(stamp):
        msg = JointState(name=['act0', 'act1', 'act2', 'act3'], position=[0.0] * 4,
                         velocity=[0.0] * 4, effort=[0.0] * 4)
        msg.header.stamp.sec, msg.header.stamp.nanosec = stamp
        return msg

    def _on_point(self, raw):
        stamp = read_single_point(raw)[0]
        now = time.monotonic()
        with self.lock:
            self.received += 1
            self.ahead.append((now, self.received - self.answered))
            self.due.append((now + DELAY, stamp))
        self.commands.publish(self._answer(stamp))

    def _on_timer(self):
        now = time.monotonic()
        while True:
            with self.lock:
                if not self.due or self.due[0][0] > now:
                    return
                _, stamp = self.due.popleft()
                self.answered += 1
                if self.first_state is None:
                    self.first_state = now
            self.states.publish(self._answer(stamp))

    def close(self):
        rclpy.try_shutdown(context=self.context)
        self.thread.join(2.0)
        self.executor.shutdown(0.5)
        self.node.destroy_node()


def test_the_window_counts_the_answers_of_the_end_of_the_loop(prefix):
    namespace = NS + '_split'
    loop = SplitLoop(namespace)
    demo = None
    try:
        demo = harness.NodeProcess(
            [harness.executable(prefix, 'demo_setpoints'), '--ros-args', '-r',
             f'__ns:={namespace}', '-p', f'rate:={RATE}', '-p', 'start_hold:=0.0',
             '-p', 'setpoint_topics:=point'], env=harness.ros_env(DOMAIN, prefix))
        assert harness.wait_for(lambda: loop.first_state is not None, 30.0), demo.output()
        # the commands answer first (no joint state yet), then the joint states count
        steady = loop.first_state + 2 * DELAY + 0.2
        assert harness.wait_for(lambda: loop.ahead[-1][0] > steady + 1.5, 20.0), demo.output()
        with loop.lock:
            ahead = [count for when, count in loop.ahead if when > steady]
    finally:
        if demo is not None:
            assert demo.stop() == 0, demo.output()
        loop.close()
    # about WINDOW every DELAY s: paced by the joint states, not by the commands (at RATE)
    assert 0.5 * WINDOW / DELAY < len(ahead) / 1.5 < 0.2 * RATE, len(ahead)
    assert max(ahead) <= WINDOW + 1, (max(ahead), ahead)
