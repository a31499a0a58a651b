"""
dynamics_node's payload, without ROS: what is declared, estimated and fed forward (doc/payload.md).

``PayloadSupervisor`` joins the three parts the node's ``payload.*``
parameters drive:

- the **declared** payload: the model file's ``payload:`` plus the one of
  ``payload.mass``, ``payload.com``, ``payload.inertia`` (``declared_of``);
- the **estimate** (``payload.estimate``; ``payload_estimate.PayloadEstimator``),
  restarted from the declared payload when that changes or on reset;
- the **feed** (``payload_feed.PayloadFeed``): what the feedforward carries,
  the declared payload, or with ``payload.adapt`` the trusted estimate, each
  change ramped over ``payload.transition_time``. A trusted estimate is
  adopted when feeding it forward would change some actuator's torque by
  more than ``ADOPT_NOISE`` of the noise the estimate saw when trusted (RMS
  over the motion it remembers, ``PayloadEstimator.torque_change``): the
  ramp runs on real changes, not on the estimate's wander in the noise.

States (``state``): ``declared`` (no estimate), ``estimating``, ``trusted``
(not fed forward: ``adapt`` off), ``applied`` (fed forward), ``held``
(not trusted now: the last trusted payload stays); ``level`` is WARN when
held for an unexplained torque (a fault), else OK.
"""

import math

import numpy as np

from .payload_estimate import finish, PayloadEstimator
from .payload_feed import PayloadFeed
from .watchdog import OK, WARN
from ..core.payload import Payload

#: A trusted estimate is fed forward when it changes an actuator's RMS torque by more than
#: this fraction of the noise seen at trust [N m / N m].
ADOPT_NOISE = 0.1


def declared_of(values, model_payload):
    """
    Return the declared ``Payload``: the model file's plus the ``payload.*`` parameters'.

    ``ValueError`` naming the parameter when they are not a rigid body.
    """
    extra = Payload.of(values['payload.mass'], values['payload.com'],
                       values['payload.inertia'], name='payload')
    return model_payload + extra


class PayloadSupervisor:
    """
    The declared payload, its estimate and the feed; see the module docstring.

    ``model``: the node's model (its ``payload`` is the file's), ``values``
    the node's parameters.
    """

    def __init__(self, model, values):
        self.model = model
        self.robot = model.with_payload(0.0)
        self.file_payload = model.payload
        self.declared = declared_of(values, self.file_payload)
        self.feed = PayloadFeed(self.robot, self.declared, values['payload.transition_time'])
        self.estimator = None
        self.adapt = False
        self.effort_limit = values['effort_limit']
        self._steps = None              # the update begun (``begin_update``), or None
        self.configure(values)

    def configure(self, values):
        """Take the ``payload.*`` parameters (validated); a new declaration restarts."""
        self.finish_update()            # an update begun belongs to the estimate as it was
        declared = declared_of(values, self.file_payload)
        self.feed.transition_time = float(values['payload.transition_time'])
        self.adapt = bool(values['payload.adapt'])
        changed = declared != self.declared
        self.declared = declared
        if values['payload.estimate']:
            if self.estimator is None or values['effort_limit'] != self.effort_limit or \
                    float(values['payload.memory']) != self.estimator.memory:
                self.estimator = PayloadEstimator(self.robot, declared, values['payload.memory'],
                                                  values['effort_limit'])
            elif changed:
                self.estimator.reset(declared)
        else:
            self.estimator = None
        self.effort_limit = values['effort_limit']
        if changed or not self.applied:
            self.feed.change(self.declared)

    @property
    def applied(self):
        """Whether the estimate is what the feedforward carries."""
        return self.adapt and self.estimator is not None and self.estimator.trusted is not None

    @property
    def state(self):
        """Return ``declared``, ``estimating``, ``trusted``, ``applied`` or ``held``."""
        if self.estimator is None:
            return 'declared'
        state = self.estimator.state
        if state == 'trusted' and self.adapt:
            return 'applied'
        return state

    @property
    def level(self):
        """WARN while an unexplained torque holds the estimate, else OK."""
        est = self.estimator
        return WARN if est is not None and est.state == 'held' and est.fault_since is not None \
            else OK

    def worst(self, level, reason):
        """Return (level, (reason,)): the payload's, if worse than ``level`` (the watchdog's)."""
        return (self.level, (self.reason,)) if self.level > level else (level, (reason,))

    @property
    def reason(self):
        """Return why the estimate is in its state ('' without an estimate)."""
        return '' if self.estimator is None else f'payload {self.state}: {self.estimator.reason}'

    def reset(self):
        """Restart the estimate from the declared payload (``~/payload/reset``)."""
        if self._steps is not None:     # its samples are forgotten with the rest
            self._steps.close()
            self._steps = None
        if self.estimator is not None:
            self.estimator.reset(self.declared)
        self.feed.change(self.declared)

    # ------------------------------------------------------------------ the flow
    def served(self, stamp_ns, row):
        """Remember that a command was published for setpoint state ``row`` at ``stamp_ns``."""
        if self.estimator is not None:
            self.estimator.served(stamp_ns, row)

    def measured(self, stamp_ns, effort, position=None):
        """Offer a joint state to the estimate: stamp, efforts, positions (None when missing)."""
        if self.estimator is not None:
            self.estimator.measured(stamp_ns, effort, position)

    def update(self):
        """Update the estimate at once; with ``adapt``, feed a trusted one forward that moved."""
        self.finish_update()
        return finish(self.update_steps())

    def update_steps(self):
        """``update`` in stages (``PayloadEstimator.update_steps``), the feed's at the end."""
        est = self.estimator
        if est is None:
            return False
        changed = yield from est.update_steps()
        if self.adapt and est.trusted is not None and est.state == 'trusted':
            if np.any(est.torque_change(self.feed.payload, est.trusted)
                      > ADOPT_NOISE * est.reference):
                self.feed.change(est.trusted)
        return changed

    # ------------------------------------------------------------------ in stages
    @property
    def updating(self):
        """Whether an update begun (``begin_update``) has stages left."""
        return self._steps is not None

    def begin_update(self):
        """Begin an update in stages (``advance`` runs them); one still running ends first."""
        self.finish_update()
        self._steps = self.update_steps()

    def advance(self):
        """Run the next stage of the update begun; True when that ended it."""
        if self._steps is None:
            return False
        try:
            next(self._steps)
        except StopIteration:
            self._steps = None
            return True
        return False

    def finish_update(self):
        """Run what is left of the update begun, at once; True when one was running."""
        if self._steps is None:
            return False
        steps, self._steps = self._steps, None
        finish(steps)
        return True

    def status_values(self):
        """Return the status keys of the payload (doc/interface.md), in order."""
        est = self.estimator
        if est is None:
            load = self.feed.payload
            return [('payload_state', 'declared'), ('payload_mass', f'{load.mass:.6g}'),
                    ('payload_com', _vector(load.com))]
        mass, mass_std, com = est.summary()
        return [('payload_state', self.state), ('payload_reason', est.reason),
                ('payload_mass', f'{mass:.6g}'), ('payload_mass_std', f'{mass_std:.3g}'),
                ('payload_com', _vector(com)),
                ('payload_fed_forward_mass', f'{self.feed.payload.mass:.6g}'),
                ('payload_samples_used', str(est.used)),
                ('payload_samples_excluded', str(est.excluded_total)),
                ('payload_excluded', ', '.join(f'{k} {v}' for k, v in est.excluded.items())),
                ('payload_residual_rms', f'{est.residual_rms:.3g}')]

    def estimate_message_values(self):
        """Return (mass, com (3,), inertia about the COM (3, 3)) of the estimate, or None."""
        est = self.estimator
        if est is None or est.estimate is None:
            return None
        load = est.estimate.payload
        return load.mass, load.com, load.inertia


def _vector(values):
    return '[' + ', '.join('nan' if not math.isfinite(v) else f'{v:.6g}' for v in values) + ']'
