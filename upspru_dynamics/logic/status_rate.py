"""
How often a node publishes its status on a change of level, without ROS.

A status goes out at ``diagnostics_rate`` and, between two of those, at
once on a change of level, but at most ``MAX_CHANGES_PER_SECOND`` times a
second: a level that flips with every setpoint (a joint at its margin, a
threshold crossed back and forth) must not flood ``/diagnostics``. A change
held back is in the next periodic status (the level is always the current
one). ``ChangeLimiter.allow(now)`` says whether a change may go out now.
"""

#: Most statuses per second published on a change of level (besides the periodic ones).
MAX_CHANGES_PER_SECOND = 4.0


class ChangeLimiter:
    """At most ``per_second`` changes a second go out at once; ``now``: a monotonic clock [s]."""

    def __init__(self, per_second=MAX_CHANGES_PER_SECOND):
        if not per_second > 0:
            raise ValueError(f'per_second must be > 0, got {per_second!r}')
        self.interval = 1.0 / per_second
        self.last = None
        self.held = 0               # changes held back (in the next periodic status)

    def allow(self, now):
        """Return True (and count it) if a status may go out now for a change of level."""
        if self.last is not None and now - self.last < self.interval:
            self.held += 1
            return False
        self.last = now
        return True


class RateGate:
    """
    At most ``rate`` Hz of something published when it changed (the robot markers).

    ``changed()`` marks it pending; ``take(now)`` says whether to publish it
    now: pending and at least 1 / ``rate`` s since the last time taken. A
    rate of 0 takes nothing. The node asks on each input and at its
    periodic status, so the last change goes out too (a little later).
    """

    def __init__(self, rate=0.0):
        self.interval = None
        self.pending = False
        self.last = None
        self.configure(rate)

    def configure(self, rate):
        """Set the rate [Hz] (0: off)."""
        self.interval = 1.0 / rate if rate > 0 else None

    def changed(self):
        """Mark the thing changed: to be published."""
        self.pending = True

    def take(self, now):
        """Return True (no longer pending) if it is to be published at ``now`` [s]."""
        if self.interval is None or not self.pending:
            return False
        if self.last is not None and now - self.last < self.interval:
            return False
        self.last, self.pending = now, False
        return True


__all__ = ['ChangeLimiter', 'MAX_CHANGES_PER_SECOND', 'RateGate']
