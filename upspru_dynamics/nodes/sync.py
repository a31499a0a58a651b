"""
Exact-stamp synchronisation of pose, twist and accel (pure Python, no ROS).

Stamps are integer nanoseconds (header.stamp). A set completes when all
three slots of one stamp are filled. A partial set older than ``max_age``
behind the newest stamp seen, or not newer than the last served stamp, is
dropped and counted; at most ``capacity`` partial sets are kept (the oldest
goes first).
"""

POSE, TWIST, ACCEL = 0, 1, 2


class ExactSync:
    """Matches messages by stamp; ``add`` returns the completed [pose, twist, accel] or None."""

    def __init__(self, max_age_ns, capacity=32):
        self.max_age = int(max_age_ns)
        self.capacity = int(capacity)
        self.pending = {}
        self.newest = None
        self.last_served = None
        self.dropped = 0          # partial sets dropped since the last take_dropped()

    def add(self, slot, stamp, msg):
        """Offer one message for ``slot`` (POSE, TWIST, ACCEL) with ``stamp`` [ns]."""
        if self.last_served is not None and stamp <= self.last_served:
            self.dropped += 1
            return None
        pending = self.pending
        entry = pending.get(stamp)
        if entry is None:
            if self.newest is None or stamp > self.newest:
                self.newest = stamp
                if pending:
                    self._prune(stamp - self.max_age)
            elif stamp < self.newest - self.max_age:
                self.dropped += 1
                return None
            entry = [None, None, None]
            pending[stamp] = entry
            if len(pending) > self.capacity:
                del pending[min(pending)]
                self.dropped += 1
        entry[slot] = msg
        if entry[0] is None or entry[1] is None or entry[2] is None:
            return None
        del pending[stamp]
        self.last_served = stamp
        if pending:
            self._prune(stamp + 1)
        return entry

    def take_dropped(self):
        """Return the number of partial sets dropped since the last call, and reset it."""
        count, self.dropped = self.dropped, 0
        return count

    def reset(self):
        """Forget every partial set and the stamps seen (e.g. after a policy change)."""
        self.pending.clear()
        self.newest = self.last_served = None
        self.dropped = 0

    def _prune(self, oldest_kept):
        stale = [s for s in self.pending if s < oldest_kept]
        for s in stale:
            del self.pending[s]
        self.dropped += len(stale)
