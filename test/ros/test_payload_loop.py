"""
The payload in the closed loop over DDS: declared, estimated online, fed forward, changed.

The plant (plant_node) carries a payload (its ``payload.*`` parameters); the
controller (dynamics_node) declares it, ignores it, or estimates it from the
plant's joint states (with a drive's noise: 2e-7 m on q, 2e-4 N m on the
efforts) and feeds its estimate forward. Tracking: the plant's joint state
against the command of the same stamp (a third process records both),
after the demo's rest phase. The estimate: the controller's status keys.
"""

import math
import time

from devkit import harness
from devkit.loop_harness import ClosedLoop
import numpy as np
import pytest
from rclpy.parameter import Parameter
from std_srvs.srv import Trigger

DOMAIN = 'payload_loop'
HOLD = 2.0                          # [s] the demo's rest phase
#: 1.5 kg off-centre, and what is put on mid-run.
LOAD = {'payload.mass': 1.5, 'payload.com': [0.03, -0.02, 0.05],
        'payload.inertia': [0.01, 0.012, 0.015]}
MORE = {'payload.mass': 2.3, 'payload.com': [0.01, 0.0, 0.06],
        'payload.inertia': [0.015, 0.016, 0.018]}
NOISE = ['noise.position:=2e-7', 'noise.effort:=2e-4', 'noise.seed:=3']
ESTIMATE = ['payload.estimate:=true', 'payload.adapt:=true']


def overrides(values):
    """Return ``-p`` overrides of a payload dict."""
    return [f'{k}:={v}' for k, v in values.items()]


@pytest.fixture(scope='module')
def prefix():
    return harness.install_prefix()


class Run:
    """One closed loop: the recorder, its statuses polled by wall time, its tracking."""

    def __init__(self, loop):
        self.loop, self.recorder = loop, loop.recorder
        self.polls = []                       # (wall time [s], controller status dict)
        self.start = None                     # wall time the motion started (after HOLD)

    def run(self, seconds, until=None):
        """Poll for ``seconds`` of motion (after the rest phase); stop early when ``until``."""
        recorder = self.recorder
        assert harness.wait_for(lambda: len(recorder.commands) > 10, 30.0), self.loop.output()
        first = min(recorder.commands)
        called = time.monotonic()
        end = None if self.start is None else called + seconds
        while True:
            now = time.monotonic()
            if self.start is None and max(recorder.commands) >= first + HOLD * 1e9:
                self.start = now
                end = now + seconds
            self.polls.append((now, recorder.last_controller_status()))
            if end is not None and (now >= end or (until is not None and until(self))):
                return self
            assert now - called < seconds + 60.0, self.recorder.diagnosis()
            time.sleep(0.1)

    def tracking_rms(self, since=0.0, until=math.inf):
        """Return the RMS of q - q_cmd (4,) [m] from ``since`` to ``until`` s of the motion."""
        harness.wait_for(self.recorder.plant_caught_up, 30.0)   # the recorder may lag
        stamps, errors = self.recorder.errors()
        motion = (stamps - stamps.min()) * 1e-9 - HOLD
        keep = (motion >= since) & (motion < until)
        assert keep.sum() > 500, (keep.sum(), self.recorder.diagnosis())
        return np.sqrt(np.mean(errors[keep] ** 2, axis=0))

    def efforts(self):
        """Return what the commands carried as effort (M, 4), in stamp order."""
        with self.recorder.lock:
            return np.array([self.recorder.efforts[k] for k in sorted(self.recorder.efforts)])


def loop_of(prefix, name, plant=(), controller=()):
    """Return the ClosedLoop of a test (its own namespace)."""
    return ClosedLoop(prefix, DOMAIN, f'/test_payload_{name}', plant_params=list(plant),
                      controller_params=list(controller), hold=HOLD)


def estimate_of(status):
    """Return (state, mass [kg], COM (3,) [m]) of a controller status dict."""
    com = status.get('payload_com', '[nan, nan, nan]').strip('[]').split(',')
    return (status.get('payload_state'), float(status.get('payload_mass', 'nan')),
            np.array([float(v) for v in com]))


def within(status, load, mass_rel=0.02, com_m=0.002):
    """Whether a status's estimate is applied and within the bounds of ``load``."""
    state, mass, com = estimate_of(status)
    return state == 'applied' and abs(mass - load['payload.mass']) <= \
        mass_rel * load['payload.mass'] and np.abs(com - load['payload.com']).max() <= com_m


def history(run):
    """Return the estimate's states over the run, one line per half second (for failures)."""
    lines, last = [], -1.0
    for now, status in run.polls:
        if now - last >= 0.5:
            last = now
            state, mass, com = estimate_of(status)
            lines.append(f'{now - run.start:6.2f} {state} {mass:.4f} {np.round(com, 4)} '
                         f"{status.get('payload_reason', '')[:90]}")
    return '\n'.join(lines)


def settled_after(run, load, since):
    """Return the time [s] after ``since`` (wall) from which every poll is within bounds."""
    start = None
    for now, status in run.polls:
        if now < since:
            continue
        ok = within(status, load)
        start = (start if start is not None else now) if ok else None
    return None if start is None else start - since


def check_estimate_message(recorder, load):
    """Check the last ``payload/estimate``: within 2 % and 2 mm of ``load``, rigid, in {P}."""
    with recorder.lock:
        assert recorder.estimates, 'no payload/estimate received'
        msg = recorder.estimates[-1]
    inertia = msg.inertia
    assert msg.header.frame_id == 'platform'
    assert abs(inertia.m - load['payload.mass']) <= 0.02 * load['payload.mass'], inertia
    com = np.array([inertia.com.x, inertia.com.y, inertia.com.z])
    assert np.abs(com - load['payload.com']).max() <= 0.002, com
    tensor = np.array([[inertia.ixx, inertia.ixy, inertia.ixz],
                       [inertia.ixy, inertia.iyy, inertia.iyz],
                       [inertia.ixz, inertia.iyz, inertia.izz]])
    moments = np.linalg.eigvalsh(tensor)
    assert np.all(np.isfinite(moments)) and moments.min() >= -1e-12, moments
    assert moments.max() <= moments.sum() - moments.max() + 1e-12, moments  # triangle


@pytest.fixture(scope='module')
def bare(prefix):
    """Return the RMS tracking of the loop with no payload anywhere (the reference)."""
    with loop_of(prefix, 'bare') as loop:
        return Run(loop).run(6.0).tracking_rms()


def test_a_declared_payload_tracks_as_well_as_none(prefix, bare):
    """
    Check 1.5 kg off-centre, declared exactly, tracks within 4x the loop without any.

    Both are nanometres: what is left is the drives' zero-order hold (the
    torque held over each period while the motion's changes), which grows
    with the torque's rate of change, and the payload raises that (the same
    ratio comes out of ``simulate``: 2.0, 2.6, 1.4, 2.7 per actuator).
    """
    with loop_of(prefix, 'declared', overrides(LOAD), overrides(LOAD)) as loop:
        declared = Run(loop).run(6.0).tracking_rms()
    with loop_of(prefix, 'ignored', overrides(LOAD)) as loop:
        ignored = Run(loop).run(6.0).tracking_rms()
    print(f'tracking RMS [m]: none {bare}, declared {declared}, ignored {ignored}')
    assert np.all(declared <= 4.0 * np.maximum(bare, 1e-9)), (declared, bare)
    assert np.all(ignored >= 1000.0 * declared), (ignored, declared)


def test_the_estimate_is_found_fed_forward_and_follows_a_load_put_on(prefix, bare):
    """
    Check the online estimate: found, fed forward, a second load put on followed.

    Found: applied, the mass within 2 % and the COM within 2 mm, from then to
    the end; measured 1.8-2.1 s after the motion starts (the COM's height
    needs the tilts of the motion). Followed: measured 1.4-2.7 s after the
    load is put on (held at once; taken as a new load once a rigid payload
    explains the unexplained torque, at the measured state: the drives'
    transient included). Both asserted within 5 s.
    """
    with loop_of(prefix, 'online', overrides(LOAD) + NOISE, ESTIMATE) as loop:
        run = Run(loop).run(7.0)
        found = settled_after(run, LOAD, run.start)
        status = run.polls[-1][1]
        assert found is not None and found <= 5.0, history(run)
        adapted = run.tracking_rms(since=4.0, until=7.0)
        ignored = None
        before = run.efforts()
        plant = harness.ParameterClient(run.recorder, loop.namespace, 'plant_node')
        put_on = time.monotonic()
        result = plant.set_atomically(*[Parameter(k, value=v) for k, v in MORE.items()])
        assert result.successful, result.reason
        run.run(13.0)
        followed = settled_after(run, MORE, put_on)
        status = run.polls[-1][1]
        assert followed is not None and followed <= 5.0, history(run)
        efforts = run.efforts()
        check_estimate_message(run.recorder, MORE)
        controller = harness.ParameterClient(run.recorder, loop.namespace)
        response = controller.call(Trigger, 'payload/reset', Trigger.Request())
        assert response.success and 'restarted' in response.message, response.message
        reset = time.monotonic()
        run.run(1.0, until=lambda r: r.polls[-1][1].get('payload_state') == 'estimating')
        assert run.polls[-1][1].get('payload_state') == 'estimating', history(run)
        assert time.monotonic() - reset < 2.0
    print(history(run))                            # shown when a check below fails
    with loop_of(prefix, 'ignored_online', overrides(LOAD) + NOISE) as loop:
        ignored = Run(loop).run(7.0).tracking_rms(since=4.0, until=7.0)
    ratio = np.linalg.norm(ignored) / np.linalg.norm(adapted)      # over the four actuators
    print(f'online: found in {found:.2f} s, the load put on followed in {followed:.2f} s; '
          f'tracking RMS adapted {adapted}, ignored {ignored} ({ratio:.0f}x), '
          f'none {bare}')
    assert ratio >= 30.0, (ratio, ignored / adapted)
    # no command's feedforward steps by more than the motion's own steps allow: a step of
    # the whole 0.8 kg's torque would be several times the largest step before the change
    step_before = np.abs(np.diff(before, axis=0)).max(axis=0)
    step_after = np.abs(np.diff(efforts[len(before):], axis=0)).max(axis=0)
    assert np.all(step_after <= 3.0 * step_before + 1e-6), (step_after, step_before)
    assert math.isfinite(float(status['payload_mass_std']))
