"""
demo_setpoints' start when the loop's answers reach it late.

DDS matches each side of a link on its own: the demo can see the plant's
``joint_states`` publisher a few seconds before that publisher's samples
reach the demo. A test-side loop here answers every setpoint on
``setpoint/point`` with a JointState of its stamp, but only from
``SILENT`` s after the first setpoint on (as such a link does). With the
closed loop's demo parameters (``LOOP_DEMO_PARAMETERS``: ``flow_timeout``
0.2 s) the demo goes on at the schedule's pace after 0.2 s of silence,
its stamps never jumping (the plant may have had the first windows, and
would hold its torque across a jump) but caught up: once the answers come
its stamps are on the clock, not ``SILENT`` s behind, and no row of the
motion is skipped.

Started by hand (every parameter its default: three setpoint topics,
both answer topics, ``flow_timeout`` 2 s, ``start_hold`` 2 s, depth-10
queues), ``HandLoop`` answers on both topics, but only from ``SILENT`` s on:
the demo's schedule, still at rest at the first answer, moves to the clock
(one jump of the stamps, of the rest pose), so the stamps are at most
``START_LAG`` (1 s) behind the clock from then on, every setpoint sent arrives on every topic
(no queue overflowed: at most a window a probe while silent) and the
motion starts at rest, whole.

With both answer topics (the defaults: ``joint_states``, then
``actuator/command``), the window counts the end of the loop:
``SplitLoop`` answers each setpoint on ``actuator/command`` at once and on
``joint_states`` only ``DELAY`` s later, and the demo must never be more
than ``flow_window`` setpoints ahead of the joint states (an answer
credited to the wrong topic lets it run ahead on the commands).
"""

from collections import deque
from contextlib import contextmanager
import threading
import time

from devkit import harness
from geometry_msgs.msg import AccelStamped, PoseStamped, TwistStamped
from msg_adapters import (JointStateWriter, read_accel_stamped, read_pose_stamped,
                          read_twist_stamped)
from msg_adapters.cdr import read_single_point
import numpy as np
import pytest
import rclpy
from rclpy.executors import SingleThreadedExecutor
from sensor_msgs.msg import JointState
from trajectory_msgs.msg import MultiDOFJointTrajectory
from upspru_dynamics.core.state import Column
from upspru_dynamics.core.units import NS_PER_S
from upspru_dynamics.logic.flow import START_TIMEOUT
from upspru_dynamics.logic.loop_wiring import loop_demo_arguments, LOOP_FLOW_TIMEOUT
from upspru_dynamics.logic.schedule import START_LAG
from upspru_dynamics.logic.shared_parameters import JOINT_NAMES
from upspru_dynamics.nodes.demo_setpoints import back_and_forth
from upspru_dynamics.nodes.lean_spin import lean_group, LeanSpinner
from upspru_dynamics.testing import reliable, spin_in_thread

DOMAIN = 'demo_flow'
NS = '/test_demo_flow'
RATE = 500.0                     # [Hz] setpoints
SILENT = 1.5                     # [s] the answers start this long after the first setpoint
PERIOD_NS = int(NS_PER_S / RATE)
DELAY = 0.3                      # [s] SplitLoop's joint state after its command
WINDOW = 8                       # demo_setpoints' default flow_window


class TestLoop:
    """A test-side loop node on the module's domain, in ``namespace``: spun in a thread."""

    def __init__(self, name, namespace):
        self.context = rclpy.Context()
        rclpy.init(context=self.context, args=[], domain_id=harness.domain(DOMAIN))
        self.node = rclpy.create_node(name, namespace=namespace, context=self.context)
        self.lock = threading.Lock()
        self.spinner = None
        self.arrivals = []                           # time.time_ns() of each setpoint
        self.first = None                            # monotonic time of the first setpoint
        self.answering_since = None                  # time.time_ns() of the first answer

    def arrived(self):
        """Note a setpoint's arrival (under ``lock``); tell whether to answer (from SILENT s)."""
        now = time.monotonic()
        self.arrivals.append(time.time_ns())
        if self.first is None:
            self.first = now
        if now - self.first < SILENT:
            return False
        if self.answering_since is None:
            self.answering_since = self.arrivals[-1]
        return True

    def spin(self, subscriptions=None):
        """Spin the node: an executor, or the lean loop of ``subscriptions``."""
        if subscriptions is None:
            self.spinner = SingleThreadedExecutor(context=self.context)
            self.spinner.add_node(self.node)
            self.thread = spin_in_thread(self.spinner, self.context)
        else:
            self.spinner = LeanSpinner(self.node, subscriptions)
            self.thread = threading.Thread(target=self.spinner.spin_while,
                                           args=(self.context.ok,), daemon=True)
            self.thread.start()

    def close(self):
        rclpy.try_shutdown(context=self.context)
        self.thread.join(2.0)
        self.spinner.shutdown(0.5)
        self.node.destroy_node()


@contextmanager
def demo_against(prefix, loop, namespace, *params):
    """Run demo_setpoints (``-p`` ``params``) against ``loop``; both stopped at the end."""
    demo = None
    try:
        demo = harness.NodeProcess(
            [harness.executable(prefix, 'demo_setpoints'), '--ros-args', '-r',
             f'__ns:={namespace}', *[arg for p in params for arg in ('-p', p)]],
            env=harness.ros_env(DOMAIN, prefix))
        yield demo
    finally:
        if demo is not None:
            assert demo.stop() == 0, demo.output()
        loop.close()


class LateLoop(TestLoop):
    """Records setpoint/point stamps and their arrival; answers them from SILENT s on."""

    def __init__(self):
        super().__init__('late_loop', NS)
        qos = reliable(1000)
        self.answers = self.node.create_publisher(JointState, 'joint_states', qos)
        self.node.create_subscription(MultiDOFJointTrajectory, 'setpoint/point', self._on_point,
                                      qos, raw=True)
        self.stamps = []                             # [ns] the setpoint's
        self.msg = JointState(name=list(JOINT_NAMES), position=[0.0] * 4,
                              velocity=[0.0] * 4, effort=[0.0] * 4)
        self.spin()

    def _on_point(self, raw):
        sec, nanosec = read_single_point(raw)[0]
        with self.lock:
            self.stamps.append(sec * NS_PER_S + nanosec)
            if not self.arrived():
                return
        self.msg.header.stamp.sec, self.msg.header.stamp.nanosec = sec, nanosec
        self.answers.publish(self.msg)


@pytest.fixture(scope='module')
def prefix():
    return harness.install_prefix()


def test_a_late_answer_link_does_not_leave_the_stamps_behind_the_clock(prefix):
    assert LOOP_FLOW_TIMEOUT < SILENT / 2
    loop = LateLoop()
    with demo_against(prefix, loop, NS, f'rate:={RATE}', 'start_hold:=0.5', 'qos.depth:=1000',
                      *loop_demo_arguments()[1::2]) as demo:
        assert harness.wait_for(lambda: loop.answering_since is not None, 30.0), demo.output()
        assert harness.wait_for(
            lambda: loop.arrivals[-1] > loop.answering_since + NS_PER_S, 10.0), \
            demo.output()
        with loop.lock:
            stamps, arrivals = np.array(loop.stamps), np.array(loop.arrivals)
            since = loop.answering_since
        output = demo.output()
    assert 'no answer on joint_states for 0.2 s' in output, output
    # every setpoint of the schedule came, in order, one period apart: when the flow opened
    # (no answer for flow_timeout, ~0.19 s behind) the schedule was not moved but caught up
    steps = np.diff(stamps)
    assert np.all(steps == PERIOD_NS), np.unique(steps)
    assert 'the schedule moved to the clock' not in output, output
    # answered for 0.5..1 s: the stamps lag the clock by the delivery and what is left of
    # the catching up (half a period each period at rest: ~0.19 s in ~0.4 s); the margin is
    # for a loaded machine's stalls of the demo
    answered = arrivals > since + 500_000_000
    lag = (arrivals - stamps)[answered] * 1e-9
    print(f'answered: {np.median(lag):.3f} s behind the clock (median; max {lag.max():.3f})')
    assert answered.sum() > 0.4 * RATE
    assert np.median(lag) < LOOP_FLOW_TIMEOUT + 0.3 < SILENT / 2, (np.median(lag), lag.max())


class SplitLoop(TestLoop):
    """Answers each setpoint/point on actuator/command at once, on joint_states DELAY s later."""

    def __init__(self, namespace):
        super().__init__('split_loop', namespace)
        qos = reliable(1000)
        self.commands = self.node.create_publisher(JointState, 'actuator/command', qos)
        self.states = self.node.create_publisher(JointState, 'joint_states', qos)
        self.node.create_subscription(MultiDOFJointTrajectory, 'setpoint/point', self._on_point,
                                      qos, raw=True)
        self.node.create_timer(0.001, self._on_timer)
        self.due = deque()                  # (monotonic time, stamp) of joint states owed
        self.received = self.answered = 0   # setpoints received, joint states published
        self.ahead = []                     # (monotonic time, received - answered) per setpoint
        self.first_state = None             # monotonic time of the first joint state
        self.spin()

    @staticmethod
    def _answer(stamp):
        msg = JointState(name=list(JOINT_NAMES), position=[0.0] * 4,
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


def test_the_window_counts_the_answers_of_the_end_of_the_loop(prefix):
    namespace = NS + '_split'
    loop = SplitLoop(namespace)
    with demo_against(prefix, loop, namespace, f'rate:={RATE}', 'start_hold:=0.0',
                      'setpoint_topics:=point') as demo:
        assert harness.wait_for(lambda: loop.first_state is not None, 30.0), demo.output()
        # the commands answer first (no joint state yet), then the joint states count
        steady = loop.first_state + 2 * DELAY + 0.2
        assert harness.wait_for(lambda: loop.ahead[-1][0] > steady + 1.5, 20.0), demo.output()
        with loop.lock:
            ahead = [count for when, count in loop.ahead if when > steady]
    # about WINDOW every DELAY s: paced by the joint states, not by the commands (at RATE)
    assert 0.5 * WINDOW / DELAY < len(ahead) / 1.5 < 0.2 * RATE, len(ahead)
    assert max(ahead) <= WINDOW + 1, (max(ahead), ahead)


class HandLoop(TestLoop):
    """
    The loop of a hand start, seen from the demo: its three setpoint topics (depth 10).

    Answers each pose on ``joint_states`` and ``actuator/command`` (its stamp),
    only from ``SILENT`` s after the first setpoint on; records every stamp of
    each topic, the poses' values and arrival times (time.time_ns()).
    """

    def __init__(self, namespace):
        super().__init__('hand_loop', namespace)
        self.answers = [self.node.create_publisher(JointState, topic, reliable(1000))
                        for topic in ('joint_states', 'actuator/command')]
        self.writer = JointStateWriter(JOINT_NAMES)
        self.stamps = {'pose': [], 'twist': [], 'accel': []}
        self.poses = []
        # served by the lean loop, as the nodes' are (an executor falls behind at 1 kHz)
        subs = [self.node.create_subscription(kind, f'setpoint/{name}',
                                              self._recorder(name, read), reliable(10),
                                              callback_group=lean_group(), raw=True)
                for kind, name, read in ((PoseStamped, 'pose', read_pose_stamped),
                                         (TwistStamped, 'twist', read_twist_stamped),
                                         (AccelStamped, 'accel', read_accel_stamped))]
        self.spin(subs)

    def _recorder(self, name, read):
        def record(raw):
            stamp_ns, stamp, _, values = read(raw)
            with self.lock:
                self.stamps[name].append(stamp_ns)
                if name != 'pose':
                    return
                self.poses.append(values)
                if not self.arrived():
                    return
            data = self.writer.write(stamp, 0.0, 0.0, 0.0)
            for pub in self.answers:
                pub.publish(data)
        return record


def test_a_hand_start_whose_answers_come_late_neither_stalls_nor_overflows(prefix):
    namespace = NS + '_hand'
    loop = HandLoop(namespace)
    with demo_against(prefix, loop, namespace) as demo:         # every parameter its default
        assert harness.wait_for(lambda: loop.answering_since is not None, 30.0), demo.output()
        # past the rest hold (2 s) and into the motion
        assert harness.wait_for(
            lambda: loop.arrivals[-1] > loop.answering_since + 3 * NS_PER_S, 20.0), \
            demo.output()
        with loop.lock:
            stamps = {k: np.array(v) for k, v in loop.stamps.items()}
            poses, arrivals = np.array(loop.poses), np.array(loop.arrivals)
            since = loop.answering_since
        output = demo.output()
    pose = stamps['pose']
    n = min(len(v) for v in stamps.values())
    # every set on every topic: nothing overwritten in a depth-10 queue, nothing lost
    assert n > len(pose) - 10 and all(np.array_equal(v[:n], pose[:n]) for v in stamps.values())
    steps = np.diff(pose)
    jumps = np.flatnonzero(steps != NS_PER_S // 1000)
    assert len(jumps) == 1 and steps[jumps[0]] > SILENT / 2 * NS_PER_S, (jumps, steps[jumps])
    assert 'the schedule moved to the clock' in output, output
    # the jump: at the first answer, between two rest poses; the motion after it, whole
    jump = jumps[0] + 1
    assert abs(int(arrivals[jump]) - since) < 0.2 * NS_PER_S
    rows = back_and_forth(1000.0)
    rest = rows[0, Column.POSE]
    assert np.array_equal(poses[:jump + 1], np.tile(rest, (jump + 1, 1)))
    moving = np.flatnonzero(np.any(poses != rest, axis=1))[0]
    assert moving > jump and np.array_equal(poses[moving - 1:], rows[:len(poses) - moving + 1,
                                                                     Column.POSE])
    # silent: at most a window a probe (START_TIMEOUT); answered: on the clock
    silent = arrivals[:jump]
    for t in silent:
        assert np.sum((silent >= t) & (silent < t + START_TIMEOUT / 2 * NS_PER_S)) <= WINDOW
    # the second after the first answer (a loaded machine's slower loop falls behind later)
    answered = (arrivals > since + NS_PER_S // 5) & (arrivals < since + NS_PER_S)
    lag = (arrivals - pose[:len(arrivals)])[answered] / NS_PER_S
    print(f'schedule moved {steps[jumps[0]] / NS_PER_S:.3f} s at the first answer; then '
          f'{np.median(lag):.3f} s behind the clock (median; p90 {np.percentile(lag, 90):.3f})')
    assert answered.sum() > 200 and -0.05 < np.median(lag) < START_LAG, \
        (np.median(lag), lag.max())
