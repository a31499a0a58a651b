"""
The payload the feedforward carries, and the ramp that changes it (doc/payload.md), no ROS.

A change of the payload fed forward (a declared one set at run time, or the
online estimate adopted) is never a step in the torque: from the first
setpoint served after the change, for ``transition_time`` [s] of setpoint
stamps, the torque goes linearly from the old payload's to the new one's.
The torque is affine in the payload's standard parameters (doc/model.md
§12), so this is exactly the robot carrying the payload whose parameters
go linearly from the old to the new ones (a convex combination of two rigid
bodies is one): during the ramp each setpoint is solved with both models
and the torques blended; outside it, one solve, bit for bit the model's.
"""

from ..core.payload import NONE, Payload
from ..core.solution import SLICE, Solution
from ..core.units import NS_PER_S

#: The parts of a solution's flat layout that depend on the payload (the rest is kinematics).
_BLENDED = (SLICE['tau'], SLICE['tau_cells'])


class PayloadFeed:
    """
    The robot model whose payload the feedforward uses, ramped on change.

    ``robot``: the ``RobotModel`` without payload; ``payload`` the one fed
    forward at the start; ``transition_time`` [s] of each change's ramp.
    """

    def __init__(self, robot, payload=NONE, transition_time=0.5):
        self.robot = robot
        self.transition_time = float(transition_time)
        self.payload = payload
        self.model = robot.with_payload(payload)
        self._from = None               # the model ramped from, during a ramp
        self._start_ns = None           # the ramp's first stamp (None: at the next solve)
        self._last_ns = None            # the last stamp solved
        self._changes = 0

    @property
    def ramping(self):
        """Whether a change is still being ramped in."""
        return self._from is not None

    @property
    def changes(self):
        """Return how many changes of the payload were started."""
        return self._changes

    def change(self, payload, transition_time=None):
        """
        Feed ``payload`` forward from the next setpoint on, ramped over ``transition_time``.

        A change while a ramp runs starts from where that ramp is (the payload
        then carried). Setting the payload already fed forward (or ramped to)
        does nothing.
        """
        if transition_time is not None:
            self.transition_time = float(transition_time)
        if payload == self.payload:
            return
        start = self.carried(self._last_ns) if self.ramping else self.payload
        self._from = self.robot.with_payload(start) if start else self.robot
        self.payload = payload
        self.model = self.robot.with_payload(payload)
        self._start_ns = None
        self._changes += 1
        if self.transition_time <= 0.0:
            self._from = None

    def share(self, stamp_ns):
        """Return the new payload's share in [0, 1] at ``stamp_ns`` (1: no ramp)."""
        if not self.ramping:
            return 1.0
        start = self._start_ns if self._start_ns is not None else stamp_ns
        return min(max((stamp_ns - start) / (self.transition_time * NS_PER_S), 0.0), 1.0)

    def carried(self, stamp_ns):
        """Return the ``Payload`` fed forward at ``stamp_ns`` (the ramp's blend)."""
        s = self.share(stamp_ns if stamp_ns is not None else 0)
        if s >= 1.0:
            return self.payload
        old = self._from.payload.standard()
        return Payload.from_standard(old + s * (self.payload.standard() - old))

    def solve(self, state, stamp_ns, parts):
        """
        Solve ``state`` (setpoint stamped ``stamp_ns``) with the payload fed forward then.

        Outside a ramp: ``model.solve`` itself. During one: both models' and
        the torque (and its split) blended; the kinematics are the new
        model's (they do not depend on the payload). Raises as ``solve``.
        """
        self._last_ns = stamp_ns
        if self._from is None:
            return self.model.solve(state, parts=parts)
        if self._start_ns is None:
            self._start_ns = stamp_ns
        s = self.share(stamp_ns)
        new = self.model.solve(state, parts=parts)
        if s >= 1.0:
            self._from = None
            return new
        old = self._from.solve(state, parts=parts).flat
        flat = new.flat.copy()
        for part in _BLENDED:
            if part.stop <= flat.shape[0]:
                flat[part] = old[part] + s * (flat[part] - old[part])
        return Solution(flat, new.transmission, parts, new.joint_limits, new.friction)
