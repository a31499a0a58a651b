"""
The online payload estimate on synthetic joint states (no ROS).

Each joint state is what a drive reports along the ordinary reference motion
(the reference example forth and back at 1 kHz): the motor torque of the
robot carrying a known payload, computed by the core's inverse dynamics of
the loaded robot, with Gaussian effort noise of 2e-4 N m, stamped like the
command that was served for its setpoint.
"""

import math

import numpy as np
import pytest
from upspru_dynamics import RobotModel
from upspru_dynamics.core.payload import NONE, Payload
from upspru_dynamics.core.state import Column, PlatformState, WIDTH
from upspru_dynamics.logic.dynamics_node_parameters import DEFAULTS as CONTROLLER
from upspru_dynamics.logic.motion_file import back_and_forth, reference_motion
from upspru_dynamics.logic.payload_estimate import EXCLUDED, PayloadEstimator, RATE_DELAY
from upspru_dynamics.logic.payload_supervisor import PayloadSupervisor

RATE = 1000.0
EFFORT_NOISE = 2e-4
BATCH = 100                         # joint states per update: 10 Hz


@pytest.fixture(scope='module')
def motion():
    """Return (t (N,) [s], state rows (N, WIDTH)) of one cycle forth and back, and its period."""
    t, rows = reference_motion(RATE)
    times, cycle = back_and_forth(t, rows)
    data = np.zeros((times.shape[0], WIDTH))
    data[:, :cycle.shape[1]] = cycle
    return times, data, float(times[-1] + 1.0 / RATE)


def torques(robot, payload, data):
    """Return the loaded robot's motor torques at the state rows (N, 4) [N m]."""
    return robot.with_payload(payload).solve_batch(PlatformState.from_array(data),
                                                   parts=False).tau


class Stream:
    """
    Feed an estimator joint states along the motion; ``run(seconds)`` returns the log.

    ``staged``: each update in stages, one after each joint state from the
    batch's end on (as dynamics_node runs them between commands), logged
    when it ends; else at once at the batch's end.
    """

    def __init__(self, motion, estimator, seed=0, staged=False):
        self.t, self.data, self.period = motion
        self.estimator = estimator
        self.rng = np.random.default_rng(seed)
        self.k = 0
        self.extra = None              # (4,) torque added to the drives' [N m], or None
        self.staged = staged
        self.steps = None              # the update in stages running, or None
        self.stages = []               # the stages each staged update took

    def run(self, seconds, tau, positions=None):
        """Play ``seconds`` of joint states, torques ``tau`` (N, 4) (and positions): the log."""
        log = []
        n = self.t.shape[0]
        for _ in range(int(round(seconds * RATE))):
            i = self.k % n
            now = (self.k // n) * self.period + self.t[i]
            stamp = int(round(now * 1e9))
            effort = tau[i] + self.rng.normal(0.0, EFFORT_NOISE, 4)
            if self.extra is not None:
                effort = effort + self.extra
            self.estimator.served(stamp, self.data[i])
            self.estimator.measured(stamp, list(effort),
                                    None if positions is None else list(positions[i]))
            self.k += 1
            if self.steps is not None and self._advance():
                log.append((now, self.estimator.state, self.estimator.summary()))
            if self.k % BATCH == 0:
                if not self.staged:
                    self.estimator.update()
                    log.append((now, self.estimator.state, self.estimator.summary()))
                else:
                    assert self.steps is None, 'an update in stages outlasted its batch'
                    self.steps = self.estimator.update_steps()
                    self.stages.append(0)
        return log

    def _advance(self):
        """Run a stage of the update begun; True when it ended."""
        self.stages[-1] += 1
        try:
            next(self.steps)
        except StopIteration:
            self.steps = None
            return True
        return False


def first_within(log, payload, mass_rel=0.02, com_mm=2.0):
    """Return the first time [s] from which every update is trusted and within the bounds."""
    start = None
    for now, state, (mass, _, com) in log:
        ok = state == 'trusted' and abs(mass - payload.mass) <= mass_rel * payload.mass and \
            np.abs(np.array(com) - payload.com).max() <= com_mm * 1e-3
        start = (start if start is not None else now) if ok else None
    return start


@pytest.mark.parametrize('mass, com', [(0.5, (0.0, 0.0, 0.02)), (1.0, (0.05, 0.0, 0.0)),
                                       (1.5, (0.03, -0.02, 0.05)), (2.0, (-0.035, 0.035, 0.03))])
def test_a_payload_is_found_within_five_seconds(motion, mass, com):
    """Check mass within 2 % and COM within 2 mm, from at most 5 s on, to the end."""
    robot = RobotModel.default()
    load = Payload.of(mass, com, [0.01, 0.012, 0.015])
    stream = Stream(motion, PayloadEstimator(robot, NONE, 10.0, 1.0))
    log = stream.run(8.0, torques(robot, load, motion[1]))
    since = first_within(log, load)
    assert since is not None and since <= 5.0, log[-1]
    assert stream.estimator.used == 8000 and stream.estimator.excluded_total == 0


def test_a_load_put_on_is_followed_within_five_seconds(motion):
    """Check a second load put on mid-run: held at once, the new total within 5 s."""
    robot = RobotModel.default()
    first = Payload.of(1.5, (0.03, -0.02, 0.05), [0.01, 0.012, 0.015])
    both = first + Payload.of(0.8, (-0.04, 0.03, 0.08), [0.002, 0.002, 0.002])
    stream = Stream(motion, PayloadEstimator(robot, NONE, 10.0, 1.0))
    stream.run(6.0, torques(robot, first, motion[1]))
    assert stream.estimator.state == 'trusted'
    log = stream.run(8.0, torques(robot, both, motion[1]))
    assert log[0][1] == 'held'                       # the change is not learned as noise
    since = first_within(log, both)
    assert since is not None and since - 6.0 <= 5.0, log[-1]


def test_a_sudden_external_torque_is_held_not_learned(motion):
    """Check a 0.5 s push of several times the payload's torque leaves the estimate alone."""
    robot = RobotModel.default()
    load = Payload.of(1.5, (0.03, -0.02, 0.05), [0.01, 0.012, 0.015])
    tau = torques(robot, load, motion[1])
    payload_torque = tau - torques(robot, NONE, motion[1])
    stream = Stream(motion, PayloadEstimator(robot, NONE, 10.0, 1.0))
    stream.run(6.0, tau)
    before = stream.estimator.summary()
    stream.extra = 4.0 * np.abs(payload_torque).max(axis=0) * np.array([1.0, -1.0, 1.0, 1.0])
    log = stream.run(0.5, tau)
    assert all(state == 'held' for _, state, _ in log)
    assert 'unexplained torque' in stream.estimator.reason
    assert stream.estimator.summary()[0] == before[0]
    assert stream.estimator.excluded['fault'] >= 400
    stream.extra = None
    log = stream.run(2.0, tau)
    assert log[-1][1] == 'trusted'
    assert abs(stream.estimator.summary()[0] - 1.5) <= 0.02 * 1.5


def test_a_jam_on_one_actuator_stays_held(motion):
    """Check a lasting torque no rigid payload explains is never taken as a new load."""
    robot = RobotModel.default()
    load = Payload.of(1.0, (0.02, 0.0, 0.03), [0.01, 0.01, 0.01])
    tau = torques(robot, load, motion[1])
    stream = Stream(motion, PayloadEstimator(robot, NONE, 10.0, 1.0))
    stream.run(6.0, tau)
    mass = stream.estimator.summary()[0]
    # a jam: a torque on actuator 2 alone that follows its speed
    speed_sign = np.sign(np.gradient(robot.solve_batch(PlatformState.from_array(
        motion[1]), parts=False).q[:, 2]))
    jam = np.zeros_like(tau)
    jam[:, 2] = 0.05 * speed_sign
    log = stream.run(4.0, tau + jam)
    assert all(state == 'held' for _, state, _ in log[2:]), [s for _, s, _ in log]
    assert stream.estimator.summary()[0] == pytest.approx(mass, rel=0.02)


def test_bad_joint_states_are_excluded_and_counted(motion):
    """Check each reason of exclusion counts, and nothing NaN or inconsistent comes out."""
    robot = RobotModel.default()
    load = Payload.of(1.5, (0.03, -0.02, 0.05), [0.01, 0.012, 0.015])
    tau = torques(robot, load, motion[1])
    estimator = PayloadEstimator(robot, NONE, 10.0, 1.0)
    t, data, _ = motion
    wrenched = data[5].copy()
    wrenched[Column.FZ] = 10.0
    cases = [(None, 'no_effort'), ([0.0, 0.0, 0.0], 'no_effort'),
             ([math.nan, 0.0, 0.0, 0.0], 'not_finite'), ([math.inf, 0, 0, 0], 'not_finite'),
             ([1e300, 0.0, 0.0, 0.0], 'saturated'), ([0.0, 0.99, 0.0, 0.0], 'saturated')]
    for i in range(3000):
        stamp = int(round(t[i] * 1e9))
        estimator.served(stamp, wrenched if i == 5 else data[i])
        effort, expected = cases[i % len(cases)] if i % 50 == 7 else (list(tau[i]), None)
        if i == 5:
            effort, expected = list(tau[i]), 'wrench'
        if i == 9:
            stamp, expected = stamp + 1, 'unmatched'
        assert estimator.measured(stamp, effort) == expected, i
        if i % BATCH == 0:
            estimator.update()
    stale = int(round(t[0] * 1e9))                   # 3 s older than the newest command
    assert estimator.measured(stale, list(tau[0])) == 'stale'
    estimator.update()
    for reason in EXCLUDED:
        if reason not in ('settling', 'tracking', 'fault', 'unsolved'):   # their own tests
            assert estimator.excluded[reason] >= 1, reason
    mass, mass_std, com = estimator.summary()
    assert all(math.isfinite(v) for v in (mass, mass_std, *com))
    assert estimator.estimate.payload.mass == pytest.approx(1.5, rel=0.05)


def test_the_second_after_a_jump_of_the_stamps_is_excluded_as_settling(motion):
    """
    Check a jump of 150 ms in the stamps 0.3 s into the run (the drives held a torque over it).

    The samples of the next second are excluded (``settling``), the rest
    used; the transient torque of that second (0.2-0.5 N m: the drives
    recovering the platform), before anything is trusted, is not learned:
    the payload is found within 5 s as without it.
    """
    robot = RobotModel.default()
    load = Payload.of(1.5, (0.03, -0.02, 0.05), [0.01, 0.012, 0.015])
    estimator = PayloadEstimator(robot, NONE, 10.0, 1.0)
    stream = Stream(motion, estimator)
    tau = torques(robot, load, motion[1])
    log = stream.run(0.3, tau)
    stream.k += 150                                 # 150 ms of stamps skipped
    stream.extra = np.array([0.5, -0.3, 0.2, 0.4])
    log += stream.run(1.0, tau)
    stream.extra = None
    settled = estimator.excluded['settling']
    assert 990 <= settled <= 1000, settled          # the second after the jump
    log += stream.run(6.0, tau)
    assert estimator.excluded['settling'] == settled
    since = first_within(log, load)
    assert since is not None and since <= 5.0, log[-1]


def test_joint_states_far_from_their_setpoint_are_excluded_as_tracking(motion):
    """
    Check positions 20 mm off on one actuator for 0.5 s, 0.3 s into the run (a fall).

    The first found far is excluded (``tracking``), and from it on, the
    second after the last (``settling``: the drives recovering, and the
    filter's context), the rest
    used at the measured state; before anything is trusted they would be
    learned (the COM 4 mm off at the end): the payload is found within 5 s.
    """
    robot = RobotModel.default()
    load = Payload.of(1.5, (0.03, -0.02, 0.05), [0.01, 0.012, 0.015])
    estimator = PayloadEstimator(robot, NONE, 10.0, 1.0)
    stream = Stream(motion, estimator)
    tau = torques(robot, load, motion[1])
    q = robot.solve_batch(PlatformState.from_array(motion[1]), parts=False).q
    off = q.copy()
    off[:, 2] += 0.02
    log = stream.run(0.3, tau, q)
    log += stream.run(0.5, tau, off)
    log += stream.run(6.0, tau, q)
    tracking, settling = estimator.excluded['tracking'], estimator.excluded['settling']
    assert tracking >= 1 and 1400 <= tracking + settling <= 1600, estimator.excluded
    since = first_within(log, load)
    assert since is not None and since <= 5.0, log[-1]


def test_an_update_in_stages_is_the_update_at_once(motion):
    """
    Check ``update_steps`` run to its end with nothing measured meanwhile: ``update``, exactly.

    Two estimators fed the same joint states (positions too: every stage
    runs), one updated at once, the other stage by stage: the same
    estimate, bit for bit, in six stages or fewer.
    """
    robot = RobotModel.default()
    load = Payload.of(1.5, (0.03, -0.02, 0.05), [0.01, 0.012, 0.015])
    tau = torques(robot, load, motion[1])
    q = robot.solve_batch(PlatformState.from_array(motion[1]), parts=False).q
    at_once, staged = (PayloadEstimator(robot, NONE, 10.0, 1.0) for _ in range(2))
    for k in range(3000):
        stamp = k * 1_000_000
        for estimator in (at_once, staged):
            estimator.served(stamp, motion[1][k])
            estimator.measured(stamp, list(tau[k]), list(q[k]))
        if k % BATCH == BATCH - 1:
            changed = at_once.update()
            between = []                           # a call between two stages each
            assert _staged(staged, lambda: between.append(1)) == changed
            stages = len(between) + 1
            assert stages <= 6
            if k > RATE_DELAY:
                assert stages == 6
    assert at_once.state == staged.state == 'trusted'
    assert np.array_equal(at_once.estimate.values, staged.estimate.values)
    assert at_once.estimate.payload == staged.estimate.payload
    assert at_once.used == staged.used and at_once.excluded == staged.excluded


def test_joint_states_measured_during_an_update_in_stages_wait_for_the_next(motion):
    """
    Check updates in stages, one stage a joint state: none lost, the payload found within 5 s.

    What dynamics_node does: the stages run after the next commands, whose
    joint states arrive meanwhile; they belong to the next update. Every
    sample is used or still pending at the end, and the payload is found
    as fast as updating at once.
    """
    robot = RobotModel.default()
    load = Payload.of(1.5, (0.03, -0.02, 0.05), [0.01, 0.012, 0.015])
    tau = torques(robot, load, motion[1])
    q = robot.solve_batch(PlatformState.from_array(motion[1]), parts=False).q
    stream = Stream(motion, PayloadEstimator(robot, NONE, 10.0, 1.0), staged=True)
    log = stream.run(8.0, tau, q)
    since = first_within(log, load)
    assert since is not None and since <= 5.0, log[-1]
    assert max(stream.stages) <= 6
    estimator = stream.estimator
    assert estimator.excluded_total == 0
    assert estimator.used + len(estimator.pending) == 8000     # the last update not begun


def test_a_first_update_of_a_few_rows_waits_for_more(motion):
    """
    Check an update just after the first samples (one row's worth): found within 5 s.

    The first batch's post-fit residual is the noise's first estimate; a
    batch of one row leaves the payload's torque in it, and the estimate
    counted as uncertain for its forgetting time (not trusted in 8 s). It
    waits for ``FIRST_ROWS``.
    """
    robot = RobotModel.default()
    load = Payload.of(1.5, (0.03, -0.02, 0.05), [0.01, 0.012, 0.015])
    tau = torques(robot, load, motion[1])
    q = robot.solve_batch(PlatformState.from_array(motion[1]), parts=False).q
    stream = Stream(motion, PayloadEstimator(robot, NONE, 10.0, 1.0))
    stream.run((RATE_DELAY + 1) / RATE, tau, q)
    assert stream.estimator.update() is False and stream.estimator.used == 0
    since = first_within(stream.run(8.0, tau, q), load)
    assert since is not None and since <= 5.0


def test_reset_restarts_from_the_declared_payload(motion):
    """Check ~/payload/reset: the estimate starts again from what is declared."""
    robot = RobotModel.default()
    load = Payload.of(1.5, (0.03, -0.02, 0.05), [0.01, 0.012, 0.015])
    declared = Payload.of(1.0, (0.0, 0.0, 0.04), [0.005, 0.005, 0.005])
    estimator = PayloadEstimator(robot, declared, 10.0, 1.0)
    Stream(motion, estimator).run(4.0, torques(robot, load, motion[1]))
    assert estimator.state == 'trusted'
    estimator.reset()
    assert estimator.state == 'estimating' and estimator.estimate is None
    assert math.isnan(estimator.summary()[0]) and estimator.declared == declared


def test_the_torque_of_the_drives_own_ringing_is_not_taken_for_the_payload(motion):
    """
    Check the rows at the measured rates: a platform ringing about its setpoint is explained.

    The drives hold the platform on an oscillation about each setpoint
    (0.15 mm of height at 5 Hz: the torque of its acceleration is a few
    times the noise, as a soft position loop's transient after a load is
    put on) and report the torque that motion needs, and their positions. With
    the positions, the estimator moves each row's twist and acceleration by
    the tracking error's (filtered, differentiated) and finds the payload
    within the noise; without them the same torques leave several times
    the noise unexplained. Every sample is used, a ``RATE_DELAY`` later.
    """
    robot = RobotModel.default()
    load = Payload.of(1.5, (0.03, -0.02, 0.05), [0.01, 0.012, 0.015])
    t, data, period = motion
    w = 2.0 * math.pi * 5.0
    ringing = data.copy()                      # z + a sin(w t): its rate and acceleration too
    ringing[:, Column.Z] += 1.5e-4 * np.sin(w * t)
    ringing[:, Column.VZ] += 1.5e-4 * w * np.cos(w * t)
    ringing[:, Column.AZ] -= 1.5e-4 * w * w * np.sin(w * t)
    tau = torques(robot, load, ringing)
    positions = robot.solve_batch(PlatformState.from_array(ringing), parts=False).q
    measured = Stream(motion, PayloadEstimator(robot, NONE, 10.0, 1.0))
    since = first_within(measured.run(8.0, tau, positions), load)
    assert since is not None and since <= 5.0
    assert measured.estimator.residual_rms <= 1.5 * EFFORT_NOISE
    assert measured.estimator.used == 8000 - RATE_DELAY
    at_setpoint = Stream(motion, PayloadEstimator(robot, NONE, 10.0, 1.0))
    at_setpoint.run(8.0, tau)
    assert at_setpoint.estimator.residual_rms >= 2.0 * EFFORT_NOISE


def test_an_empty_platform_is_trusted(motion):
    """Check an estimate of nothing carried: trusted within 5 s, about 0 kg (its COM undefined)."""
    robot = RobotModel.default()
    stream = Stream(motion, PayloadEstimator(robot, NONE, 10.0, 1.0))
    log = stream.run(8.0, torques(robot, NONE, motion[1]))
    trusted = [now for now, state, _ in log if state == 'trusted']
    assert trusted and trusted[0] <= 5.0, log[-1]
    assert all(state == 'trusted' for now, state, _ in log if now >= trusted[0]), log[-1]
    assert abs(stream.estimator.summary()[0]) < 0.02


@pytest.mark.parametrize('load', [NONE, Payload.of(1.5, (0.03, -0.02, 0.05),
                                                   [0.01, 0.012, 0.015])],
                         ids=['empty', '1.5kg'])
def test_the_feed_follows_the_estimate_not_its_wander_in_the_noise(motion, load):
    """
    Check what ``adapt`` feeds forward over 15 s of the motion (the supervisor, no ROS).

    After the first 5 s a change starts at most once in 2.5 s (each change's
    ramp, 0.5 s, solves every setpoint twice; adopting every wander of the
    estimate kept it ramping 40 % of the time), and what is fed forward (the
    ramp's target) stays within a tenth of the noise of the trusted estimate,
    as torque along the motion (the loaded robots solved on their own).
    """
    robot = RobotModel.default()
    supervisor = PayloadSupervisor(robot, dict(CONTROLLER, **{'payload.estimate': True,
                                                              'payload.adapt': True}))
    stream = Stream(motion, supervisor.estimator)
    tau = torques(robot, load, motion[1])
    gaps, changes = [], None
    states = PlatformState.from_array(motion[1][::20])
    for k in range(150):
        stream.run(0.1, tau)
        supervisor.update()
        if k == 49:
            changes = supervisor.feed.changes
        if k >= 50 and k % 10 == 0 and supervisor.state == 'applied':
            fed = robot.with_payload(supervisor.feed.payload).solve_batch(states, parts=False)
            est = robot.with_payload(supervisor.estimator.trusted).solve_batch(states,
                                                                               parts=False)
            gaps.append(np.sqrt(np.mean((fed.tau - est.tau) ** 2, axis=0)).max())
    assert supervisor.state == 'applied'
    assert supervisor.feed.changes - changes <= 4, supervisor.feed.changes - changes
    assert gaps and max(gaps) <= 0.15 * EFFORT_NOISE, gaps


def test_the_supervisor_updates_in_stages_and_a_reset_or_a_change_ends_them(motion):
    """
    Check the supervisor's updates in stages, as dynamics_node runs them.

    Begun every 100 joint states, one stage after each: the payload is
    applied (fed forward when a staged update ends). A reset in the
    middle of one closes it (its samples forgotten with the rest); new
    parameters in the middle of one finish it first (its samples used).
    """
    robot = RobotModel.default()
    values = dict(CONTROLLER, **{'payload.estimate': True, 'payload.adapt': True})
    supervisor = PayloadSupervisor(robot, values)
    load = Payload.of(1.5, (0.03, -0.02, 0.05), [0.01, 0.012, 0.015])
    t, data, _ = motion
    tau = torques(robot, load, data)
    q = robot.solve_batch(PlatformState.from_array(data), parts=False).q
    rng = np.random.default_rng(0)
    ended = 0

    def play(first, count):
        nonlocal ended
        for k in range(first, first + count):
            i = k % t.shape[0]
            supervisor.served(k * 1_000_000, data[i])
            supervisor.measured(k * 1_000_000, list(tau[i] + rng.normal(0, EFFORT_NOISE, 4)),
                                list(q[i]))
            if supervisor.updating and supervisor.advance():
                ended += 1
            if k % BATCH == BATCH - 1:
                supervisor.begin_update()

    play(0, 5000)
    assert supervisor.state == 'applied' and ended == 49
    assert supervisor.feed.payload.mass == pytest.approx(1.5, rel=0.02)
    supervisor.advance()                          # the samples taken, the update running
    assert supervisor.updating and supervisor.estimator.pending == []
    supervisor.reset()
    assert not supervisor.updating and supervisor.state == 'estimating'
    assert supervisor.estimator.pending == [] and supervisor.estimator.estimate is None
    play(5000, 2000)
    supervisor.advance()
    used = supervisor.estimator.used
    supervisor.configure(dict(values, **{'payload.transition_time': 0.25}))
    assert not supervisor.updating and supervisor.estimator.used > used


def _fed(estimator, data, tau, q, k, far=False):
    """Serve and measure sample ``k`` (its position 20 mm off on actuator 2 when ``far``)."""
    position = q[k].copy()
    if far:
        position[2] += 0.02
    estimator.served(k * 1_000_000, data[k])
    estimator.measured(k * 1_000_000, list(tau[k]), list(position))


def _staged(estimator, feed):
    """Run ``update_steps`` to its end, calling ``feed()`` after each stage (a command)."""
    steps = estimator.update_steps()
    while True:
        try:
            next(steps)
        except StopIteration as done:
            return done.value
        feed()


def test_joint_states_measured_during_stages_after_a_fall_are_settling(motion):
    """
    Check samples 250-255 20 mm off, the update at 300 in stages, joint states 300- meanwhile.

    As with the update at once, those measured during its stages are within
    a second of the fall: settling (the far samples move the settling on at
    the first stage, before any joint state arrives).
    """
    robot = RobotModel.default()
    load = Payload.of(1.5, (0.03, -0.02, 0.05), [0.01, 0.012, 0.015])
    _, data, _ = motion
    tau = torques(robot, load, data)
    q = robot.solve_batch(PlatformState.from_array(data), parts=False).q
    flags = {}
    for staged in (False, True):
        estimator = PayloadEstimator(robot, NONE, 10.0, 1.0)
        for k in range(300):
            _fed(estimator, data, tau, q, k, far=250 <= k < 256)
            if k == 199:
                estimator.update()
        later = iter(range(300, 400))
        if staged:
            _staged(estimator, lambda: _fed(estimator, data, tau, q, next(later)))
        else:
            estimator.update()
        for k in later:
            _fed(estimator, data, tau, q, k)
        flags[staged] = [p[4] for p in estimator.pending if p[0] >= 300_000_000]
        assert flags[staged] == [False] * 100, staged
    assert flags[True] == flags[False]


def test_an_unsolvable_batch_in_stages_counts_every_sample_once(motion, monkeypatch):
    """
    Check a solve that raises mid-update: every sample used, excluded or still pending, once.

    The rows learned before the failure stay used; the samples held back for
    the filter are dropped and counted ``unsolved``; joint states measured
    during the stages stay pending. The state says what happened.
    """
    import upspru_dynamics.logic.payload_estimate as payload_estimate
    robot = RobotModel.default()
    load = Payload.of(1.5, (0.03, -0.02, 0.05), [0.01, 0.012, 0.015])
    _, data, _ = motion
    tau = torques(robot, load, data)
    q = robot.solve_batch(PlatformState.from_array(data), parts=False).q
    estimator = PayloadEstimator(robot, NONE, 10.0, 1.0)
    for k in range(300):
        _fed(estimator, data, tau, q, k)
        if k == 199:
            estimator.update()

    def singular(*args):
        raise np.linalg.LinAlgError('singular (a test)')

    monkeypatch.setattr(payload_estimate, 'consistent_payload', singular)
    later = iter(range(300, 400))
    assert _staged(estimator, lambda: _fed(estimator, data, tau, q, next(later))) is True
    fed = 300 + sum(1 for p in estimator.pending if p[0] >= 300_000_000)
    assert fed > 300
    assert estimator.used + estimator.excluded_total + len(estimator.pending) == fed
    assert estimator.used == 200 and estimator.excluded['unsolved'] == 100
    assert 'its rows learned' in estimator.reason, estimator.reason


def _yaw_ringing(helpers, data, t, amplitude, frequency, decay):
    """Return the rows with a decaying yaw oscillation about {B}'s z added, exactly (N, WIDTH)."""
    w = 2.0 * math.pi * frequency
    envelope = np.exp(-t / decay)
    psi = amplitude * envelope * np.sin(w * t)
    dpsi = amplitude * envelope * (w * np.cos(w * t) - np.sin(w * t) / decay)
    ddpsi = amplitude * envelope * ((1.0 / decay ** 2 - w * w) * np.sin(w * t)
                                    - 2.0 * w / decay * np.cos(w * t))
    c, s = np.cos(psi), np.sin(psi)
    rot = np.zeros((t.shape[0], 3, 3))
    rot[:, 0, 0], rot[:, 0, 1], rot[:, 1, 0], rot[:, 1, 1], rot[:, 2, 2] = c, -s, s, c, 1.0
    out = data.copy()
    z = np.array([0.0, 0.0, 1.0])
    out[:, Column.QX:Column.QW + 1] = [helpers.quat_mul(helpers.axis_angle_quat(z, a), q)
                                       for a, q in zip(psi, data[:, Column.QX:Column.QW + 1])]
    omega = np.einsum('nij,nj->ni', rot, data[:, Column.ANGULAR_VELOCITY])
    alpha = np.einsum('nij,nj->ni', rot, data[:, Column.ANGULAR_ACCELERATION])
    out[:, Column.ANGULAR_VELOCITY] = omega + dpsi[:, None] * z
    out[:, Column.ANGULAR_ACCELERATION] = alpha + np.cross(dpsi[:, None] * z, omega) \
        + ddpsi[:, None] * z
    return out


@pytest.mark.parametrize('gate', [True, False])
def test_a_yaw_ringing_after_a_fall_is_excluded_not_learned(motion, gate, monkeypatch, helpers):
    """
    Check the platform's yaw ringing about its setpoints (after a fall): excluded, not learned.

    The drives hold the yaw weakly and the actuators see it weakly: after a
    fall it rings (offline: ~3 Hz, up to 47 rad/s^2), and rows moved to the
    measured positions, first order in the actuators' errors, miss its
    acceleration. Here the first 3 s ring (3 Hz, 0.1 rad decaying in 1 s),
    then the motion is clean: those rows are ``tracking`` (their moved
    angular acceleration over ``MOVED_ANGULAR_LIMIT`` beyond the setpoint's),
    the second after them ``settling``, and the payload is found from the
    clean motion, never trusted wrong (5 % of the mass, 20 mm of the COM).
    Without the gate the same run trusts a wrong payload (1.36 kg, the COM
    28 mm high, measured).
    """
    import upspru_dynamics.logic.payload_estimate as estimate
    if not gate:
        monkeypatch.setattr(estimate, 'MOVED_ANGULAR_LIMIT', math.inf)
    robot = RobotModel.default()
    load = Payload.of(1.5, (0.03, -0.02, 0.05), [0.01, 0.012, 0.015])
    t, data, _ = motion
    ringing = data.copy()
    first = t < 3.0
    ringing[first] = _yaw_ringing(helpers, data[first], t[first], 0.1, 3.0, 1.0)
    solve = (lambda rows: robot.solve_batch(PlatformState.from_array(rows), parts=False).q)
    estimator = PayloadEstimator(robot, NONE, 10.0, 1.0)
    stream = Stream(motion, estimator)
    log = stream.run(3.0, torques(robot, load, ringing), solve(ringing))
    log += stream.run(6.0, torques(robot, load, data), solve(data))
    wrong = [(now, mass, com) for now, state, (mass, _, com) in log if state == 'trusted' and (
        abs(mass - load.mass) > 0.05 * load.mass or np.abs(np.array(com) - load.com).max() > 0.02)]
    if not gate:
        assert wrong, log[-1]
        return
    assert not wrong, wrong[:3]
    assert estimator.excluded['tracking'] > 0 and estimator.excluded['settling'] > 0, \
        estimator.excluded
    since = first_within(log, load)
    assert since is not None and since <= 3.0 + 5.0, log[-1]
    mass, mass_std, _ = estimator.summary()
    assert math.isfinite(mass_std)
