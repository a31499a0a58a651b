"""
Whether commands still arrive at plant_node, without ROS (its ``stale_timeout``).

A plant that was being commanded and hears nothing for ``timeout`` s
starves: the loop upstream stopped (a controller refusing late setpoints,
a stalled or inactive node, a broken link). Its status must not say OK
then. ``CommandSilence`` watches the arrival times (a monotonic clock [s]:
not the stamps, which a stall upstream may keep continuous):
``check(now)`` tells whether the silence is longer than the timeout now
(the node asks before each status); ``arrived(now)`` takes a command and
returns the length of the silence it ends if that was longer than the
timeout (so one shorter than the status period is reported too), else
None. ``silences`` counts them (each once), ``longest`` [s] is the
longest; ``forget()`` starts over (not commanded: the node was inactive).
"""


class CommandSilence:
    """The silences of more than ``timeout`` s between commands; see the module docstring."""

    def __init__(self, timeout):
        self.timeout = float(timeout)
        self.last = None                # arrival of the last command [s]
        self.stale = False              # silent for more than the timeout now
        self.silences = 0
        self.longest = 0.0

    def arrived(self, now):
        """Take a command arriving at ``now``; the silence it ends [s] if over the timeout."""
        last, self.last = self.last, now
        if last is None or now - last <= self.timeout:
            self.stale = False
            return None
        self._count(now - last)
        self.stale = False
        return now - last

    def check(self, now):
        """Tell whether no command came for more than the timeout, up to ``now``."""
        if self.last is None or now - self.last <= self.timeout:
            return False
        self._count(now - self.last)
        self.stale = True
        return True

    def _count(self, silence):
        if not self.stale:
            self.silences += 1
        self.longest = max(self.longest, silence)

    def forget(self):
        """Start over: no command yet (the silence before is nobody's)."""
        self.last, self.stale = None, False


__all__ = ['CommandSilence']
