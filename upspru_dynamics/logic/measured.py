"""
Measured actuator positions -> the platform's measured state, and the tracking error (no ROS).

``CommandHistory`` keeps the last commands (stamp [ns], q) in a ring;
``nearest`` gives the q of the command whose stamp is nearest a time.
``MeasuredState`` runs forward kinematics on measured q (and q_dot), each
solution continued from the last one (doc/interface.md "Closing the loop"),
with the rate limit of ``measured_state.max_rate`` and the measures the
watchdog reports: the measured pose's inverse condition and the tracking
error max_i |q_i measured - q_i commanded|.
"""

import math

import numpy as np


class CommandHistory:
    """The last ``capacity`` commands: stamps [ns] and positions q (4,) [m]."""

    def __init__(self, capacity=1024):
        self.stamps = np.zeros(capacity, dtype=np.int64)
        self.q = np.zeros((capacity, 4))
        self.count = 0
        self._next = 0
        self._capacity = capacity

    def add(self, stamp_ns, q):
        """Record a published command."""
        k = self._next
        self.stamps[k] = stamp_ns
        self.q[k] = q
        k += 1
        self._next = 0 if k == self._capacity else k
        if self.count < self._capacity:
            self.count += 1

    def nearest(self, stamp_ns):
        """(stamp, q) of the command whose stamp is nearest ``stamp_ns``, or None if none yet."""
        if not self.count:
            return None
        k = int(np.argmin(np.abs(self.stamps[:self.count] - stamp_ns)))
        return int(self.stamps[k]), self.q[k]


class MeasuredState:
    """
    Forward kinematics of measured joint states, rate-limited, and the measures on them.

    ``max_rate`` [Hz]: at most this many measured states per second (0: every
    one); ``due(now)`` tells whether one arriving at ``now`` [s] is taken.
    """

    def __init__(self, model, max_rate=100.0):
        self.model = model
        self.max_rate = float(max_rate)
        self.guess = None                # orientation of the last measured pose
        self.history = CommandHistory()
        self.received = 0                # joint states received
        self.taken = 0                   # ... of them taken (not skipped by the rate limit)
        self._last = -math.inf

    def configure(self, model, max_rate):
        """Take a parameter change; a new model forgets the last pose."""
        if model is not self.model:
            self.guess = None
        self.model = model
        self.max_rate = float(max_rate)

    def due(self, now):
        """Count an arrival at ``now`` [s]; True if it is to be taken (the rate limit)."""
        self.received += 1
        if self.max_rate > 0.0 and now - self._last < 1.0 / self.max_rate:
            return False
        self._last = now
        self.taken += 1
        return True

    def solve(self, q, qd=None):
        """
        (PlatformState, inverse condition) of measured q (4,) [m] and optional qd (4,) [m/s].

        Continued from the last measured pose; ValueError from forward
        kinematics saying why no pose was found.
        """
        state = self.model.forward_kinematics(q, qd, guess=self.guess)
        self.guess = state.orientation.copy()
        # The one-state solve (Python floats) gives the inverse condition in ~1/4 of the
        # time singularity() takes on arrays of one.
        return state, self.model.solve(state, parts=False).inverse_condition

    def tracking_error(self, stamp_ns, q):
        """max_i |q_i - q_i commanded| for the command nearest ``stamp_ns``; NaN if none yet."""
        found = self.history.nearest(stamp_ns)
        if found is None:
            return math.nan
        return float(np.max(np.abs(np.asarray(q) - found[1])))


__all__ = ['CommandHistory', 'MeasuredState']
