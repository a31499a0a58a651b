"""
How often a node publishes its status on a change of level, without ROS.

A status goes out at ``diagnostics_rate`` and, between two of those, at
once on a change of level, but at most ``MAX_CHANGES_PER_SECOND`` times a
second: a level that flips with every setpoint (a joint at its margin, a
threshold crossed back and forth) must not flood ``/diagnostics``.
``ChangeLimiter.allow(now)`` says whether a change may go out now.
``StatusGate`` is both nodes' rule: a change held back is still seen,
since every status carries the worst level since the last one published,
with its texts (a WARN of one command between two OKs, inside the
limiter's window, is in the next status, periodic or not; the status after
it shows the level then).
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


class StatusGate:
    """
    When a node's status goes out on a change of level, and which level it shows.

    ``changed(now, level, texts)`` takes a change of level (the new level and
    its texts, e.g. the status message and reason) and says whether the
    status may go out now (``ChangeLimiter``). ``shown(level, texts)`` is what
    a status published now shows, given the current level and texts: the
    worst level taken since the last status shown, with its texts, if it is
    worse than the current one, else the current; then it starts over.
    """

    def __init__(self, per_second=MAX_CHANGES_PER_SECOND):
        self.limiter = ChangeLimiter(per_second)
        self.worst = None           # (level, texts): the worst change since the last shown

    def changed(self, now, level, texts):
        """Take a change to ``level`` (its ``texts``); True if the status may go out now."""
        worst = self.worst
        if worst is None or level > worst[0]:
            self.worst = (level, texts)
        return self.limiter.allow(now)

    def shown(self, level, texts):
        """Return (level, texts) for a status published now (the current: ``level``, ``texts``)."""
        worst, self.worst = self.worst, None
        if worst is not None and worst[0] > level:
            return worst
        return level, texts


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


__all__ = ['ChangeLimiter', 'MAX_CHANGES_PER_SECOND', 'RateGate', 'StatusGate']
