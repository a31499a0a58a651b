"""
Flow control of a setpoint publisher by the loop's answers, without ROS (demo_setpoints).

Every setpoint of the closed loop is answered by messages with its stamp:
the controller's command (``actuator/command``), then the plant's joint
state (``joint_states``). ``FlowWindow`` lets at most ``window`` setpoints
go ahead of the answers, so that a loop slower than real time slows the
publisher down instead of overflowing a queue on the way. The answers of
the first topic (in priority order, the end of the loop first) that
answered within ``timeout`` s count; a topic that stopped answering hands
over to the next. No answer on any topic for ``timeout`` s: ``open`` (the
publisher goes on without waiting) until answers come back. Before the
first answer ever, the loop is still being discovered (a setpoint sent
while a link further on is not matched yet is never answered): every
``start_timeout`` s (default ``START_TIMEOUT``, never more than
``timeout``) without an answer, the unanswered setpoints are taken as lost
and another ``window`` may go, so a start whose first answers were lost
costs 0.1 s, not ``timeout``, and the queues on the way still see at most
``window`` setpoints at a time. Once the loop has answered, a silence
of ``silent_timeout`` s (default ``SILENT_TIMEOUT``, never more than
``timeout``) with setpoints out that no topic answered is ``silent``:
they were refused (a controller's ``max_latency`` refuses a stamp too far
behind the clock, and answers nothing), lost, or the loop stalled.
Waiting for those answers would wait for good, so every
``silent_timeout`` s of it the window is taken as unanswered (counted in
``unanswered``) and another may go; the publisher puts its stamps back on
the clock meanwhile (``schedule.Schedule.catch_up``). Setpoints answered
by the controller and not yet by the plant are a slow loop, not a silent
one: waited for, as is a shorter silence (a loop that hiccups for a few
hundred milliseconds on a busy machine answers its backlog afterwards:
giving up on it would skip motion and overflow the queues). Stamps are
integers [ns], times a monotonic clock [s].
"""

from bisect import bisect_right
from collections import deque

#: Stamps of published setpoints remembered (the oldest are forgotten).
MEMORY = 4096
#: [s] longest wait for answers before the first answer ever came.
START_TIMEOUT = 0.1
#: [s] once answered, the longest silence waited for before the loop counts as silent.
SILENT_TIMEOUT = 0.5


class FlowWindow:
    """At most ``window`` setpoints unanswered; ``topics`` answer topics, the end first."""

    def __init__(self, window, timeout, topics=1, start_timeout=START_TIMEOUT,
                 silent_timeout=SILENT_TIMEOUT):
        if window < 1 or not timeout > 0 or not start_timeout > 0 or not silent_timeout > 0:
            raise ValueError(f'window must be >= 1, timeout, start_timeout and silent_timeout '
                             f'> 0, got {window!r}, {timeout!r}, {start_timeout!r}, '
                             f'{silent_timeout!r}')
        self.window, self.timeout = int(window), float(timeout)
        self.start_timeout = min(float(start_timeout), self.timeout)
        self.silent_timeout = min(float(silent_timeout), self.timeout)
        self.answered = [None] * topics       # newest stamp answered per topic
        self.progress = [None] * topics       # when each topic last answered a new stamp
        self.published = deque(maxlen=MEMORY)
        self.since = None                     # when waiting for answers began
        self._probe = None                    # when the last window went out unanswered
        self.open = False
        self.unanswered = 0                   # setpoints given up on after the loop answered

    def answer(self, topic, stamp, now):
        """Take one answered stamp [ns] from the topic numbered ``topic``, at time ``now``."""
        last = self.answered[topic]
        if last is None or stamp > last:
            self.answered[topic] = stamp
            self.progress[topic] = now

    def answered_stamp(self, now):
        """Return the newest stamp answered by the first topic answering lately, or None."""
        for stamp, when in zip(self.answered, self.progress):
            if when is not None and now - when <= self.timeout:
                return stamp
        return None

    def outstanding(self, now):
        """Return the number of published setpoints not answered (as ``answered_stamp``)."""
        stamp = self.answered_stamp(now)
        if stamp is None:
            return len(self.published)
        return len(self.published) - bisect_right(self.published, stamp)

    def may_publish(self, now):
        """Tell whether the next setpoint may go out now (else wait for answers, ask again)."""
        if self.since is None:
            self.since = self._probe = now
        if self.outstanding(now) < self.window:
            self.open = False
            return True
        if (now - self._probe > self.start_timeout and now - self.since <= self.timeout
                and not self.answered_ever):
            # no answer ever: those went out before the loop was matched; another window may go
            self.published.clear()
            self._probe = now
            return True
        # nothing answered for the timeout: go on without waiting, until answers come back
        self.open = self.silence(now) > self.timeout
        if not self.open and self.silent(now) and now - self._probe > self.silent_timeout:
            # answered before, silent since: that window is not answered; another may go
            self.unanswered += self.outstanding(now)
            self.published.clear()
            self._probe = now
            return True
        return self.open

    def silence(self, now):
        """Return the seconds since the last answer or since waiting began (the later)."""
        times = [p for p in (*self.progress, self.since) if p is not None]
        return now - max(times) if times else 0.0

    def silent(self, now):
        """
        Tell whether the loop answered once, then nothing for ``silent_timeout`` s.

        With setpoints out that no topic answered: a window answered by one
        link (the controller's commands) and not yet by the end of the loop
        (a slow plant) is a slow loop, not a silent one.
        """
        if not (self.answered_ever and self.published
                and self.silence(now) > self.silent_timeout):
            return False
        return self.published[-1] > max(a for a in self.answered if a is not None)

    @property
    def answered_ever(self):
        """Tell whether any topic has answered yet (the loop was closed at least once)."""
        return any(p is not None for p in self.progress)

    def sent(self, stamp):
        """Record a published setpoint (stamps increasing)."""
        self.published.append(stamp)


__all__ = ['FlowWindow', 'SILENT_TIMEOUT', 'START_TIMEOUT']
