"""
The lateness bound of dynamics_node, parameter ``max_latency`` (no ROS).

A setpoint set whose stamp is older than the node clock's now minus
``max_latency`` when it is taken, or again once it is solved (just before
its command would be published), is late: it is not served (no command,
not judged, so not in ``setpoints_received``) and is counted
(``setpoints_late``). Status: WARN at once if it was OK
(``Watchdog.late``), and the next setpoint served carries the count as a
WARN note (``take_notes``), as a sync drop does.
``max_latency`` 0 is off: every set is served. Times are integer
nanoseconds (stamps and the node clock).
"""

from ..core.units import NS_PER_S, S_PER_NS


class LatenessBound:
    """Decides whether a set is late; counts the late ones."""

    def __init__(self, max_latency=0.0):
        """Bound of ``max_latency`` [s] (0: off); no set late yet."""
        self.max_ns = 0
        self.late = 0               # sets not served for being late, since the start
        self.pending = 0            # late since the last note taken
        self.configure(max_latency)

    def configure(self, max_latency):
        """Take a (new) ``max_latency`` [s], >= 0 (0: off); the counts stay."""
        self.max_ns = int(round(float(max_latency) * NS_PER_S))

    def check(self, stamp_ns, now_ns):
        """
        None if the set stamped ``stamp_ns`` may be served at ``now_ns``, else why not.

        A late set is counted here; off (0), nothing is late.
        """
        max_ns = self.max_ns
        if not max_ns or stamp_ns >= now_ns - max_ns:
            return None
        self.late += 1
        self.pending += 1
        return (f'setpoint {(now_ns - stamp_ns) * S_PER_NS:.6f} s old, older than '
                f'max_latency {max_ns * S_PER_NS:g} s: not served')

    def take_notes(self):
        """WARN notes for the next setpoint served: () or the late count since the last call."""
        if not self.pending:
            return ()
        count, self.pending = self.pending, 0
        return (f'{count} setpoint(s) late (older than max_latency): not served',)


__all__ = ['LatenessBound']
