"""
Synchronisation of pose, twist and accel: the node's two ``sync_policy`` (no ROS).

Both take ``add(slot, stamp, msg)`` (slot POSE, TWIST or ACCEL; stamps
integer nanoseconds of header.stamp) and return the set to serve,
``[pose, twist, accel]``, or None; ``notes`` are the WARN reasons of the
set just returned, ``dropped`` / ``take_dropped()`` count partial sets
dropped, ``partial_sets`` the sets waiting.

- ``ExactSync``: a set completes when all three slots of one stamp are
  filled. A partial set older than ``max_age`` behind the newest stamp
  seen, or not newer than the last served stamp, is dropped and counted;
  at most ``capacity`` partial sets are kept (the oldest goes first).
- ``LatestSync``: each pose completes at once with the twist and accel
  received last; one missing, or stamped more than ``max_age`` before the
  pose, is None (counted as zero) with a note. Nothing is dropped.
"""

from ..core.units import S_PER_NS

POSE, TWIST, ACCEL = 0, 1, 2


#: Partial sets the exact sync keeps per second of ``max_setpoint_age`` (at least
#: ``MIN_PARTIAL_SETS``): 32 at the default 0.1 s; a longer age, for a link whose one
#: topic can lag the others (a reliable repair, a backlog), keeps what it waits for.
PARTIAL_SETS_PER_SECOND = 320
MIN_PARTIAL_SETS = 32


def partial_set_bound(max_age_ns):
    """Most partial sets ``ExactSync`` keeps for ``max_age_ns`` [ns] (bounded memory)."""
    return max(MIN_PARTIAL_SETS, int(round(PARTIAL_SETS_PER_SECOND * max_age_ns * S_PER_NS)))


class ExactSync:
    """Matches messages by stamp; ``add`` returns the completed [pose, twist, accel] or None."""

    notes = ()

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

    @property
    def partial_sets(self):
        """Return how many partial sets wait for their other messages."""
        return len(self.pending)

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


_ZERO_NOTES = ('twist missing or older than max_setpoint_age: counted as zero',
               'accel missing or older than max_setpoint_age: counted as zero')


class LatestSync:
    """Each pose with the newest twist and accel; ``add`` returns [pose, twist, accel] or None."""

    dropped = 0
    partial_sets = 0

    def __init__(self, max_age_ns):
        self.max_age = int(max_age_ns)
        self.held = [None, None, None]      # per slot: (stamp, msg) of the newest twist / accel
        self.notes = ()

    def add(self, slot, stamp, msg):
        """Hold a twist or accel; complete a pose with what is held (too old / none: None)."""
        if slot != POSE:
            self.held[slot] = (stamp, msg)
            return None
        entry = [msg, None, None]
        notes = ()
        max_age = self.max_age
        for k in (TWIST, ACCEL):
            held = self.held[k]
            if held is None or stamp - held[0] > max_age:
                notes += (_ZERO_NOTES[k - 1],)
            else:
                entry[k] = held[1]
        self.notes = notes
        return entry

    def take_dropped(self):
        """Return 0: the latest policy drops nothing."""
        return 0

    def reset(self):
        """Forget the held twist and accel."""
        self.held = [None, None, None]
        self.notes = ()


def configured_sync(sync, policy, max_age_ns):
    """
    Return the sync of ``policy`` ('exact' or 'latest') for ``max_age_ns`` [ns].

    ``sync`` (the one in use, or None) is kept, with what it holds, when it
    is of that policy; else a new one. The exact sync's capacity follows
    ``partial_set_bound``.
    """
    kind = ExactSync if policy == 'exact' else LatestSync
    if type(sync) is not kind:
        sync = kind(max_age_ns)
    sync.max_age = int(max_age_ns)
    if kind is ExactSync:
        sync.capacity = partial_set_bound(max_age_ns)
    return sync
