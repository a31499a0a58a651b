"""
demo_setpoints' schedule: the stamp and the row of each setpoint, without ROS.

Stamps are integers [ns] on the node's clock, from ``origin`` (its now when
publishing starts). At rest first: the first row, one ``period_ns`` apart,
until ``loop_closed()`` (the end of the loop has a publisher), and
``hold_ns`` more; then the rows at their ``offsets`` after ``start``, forth
and back, ``cycle_ns`` a cycle (``motion_file.back_and_forth``).

``retime(now_ns)`` is for the first answer of the loop. Before it, the demo
sends at most one flow window every ``flow.START_TIMEOUT`` (the loop may be
still starting: a queue of a node that does not take yet must not overflow),
so if the answers' link is matched late the stamps fall behind the clock as
long as the silence lasts (up to ``flow_timeout``), and a stall over
``STALL`` s is never caught up (the pacing restarts): the run would stay
that far behind (and with ``max_latency`` every setpoint would be
refused). So at the first answer a schedule more than ``START_LAG`` behind
``now_ns`` moves forward to it, but only while it is still at rest: the
rows it skips are the first row repeated, nothing of the motion is lost or
jumps, and the rest hold left is kept (the loop sees one jump of its clock,
at rest: plant_node counts a gap, or a clock restart over its ``max_gap``).
A smaller lag is caught up by the pacing (as a stall's): the usual start,
whose first windows' answers were lost while the links were matched, is
not moved, nor the closed loop's (``flow_timeout`` 0.2 s bounds its
silence's lag): the plant may have those first windows, and a jump of
the stamps is a torque it holds across it.

``catch_up(now_ns)`` is for a loop that answered and then fell silent
(``flow.FlowWindow.silent``): its setpoints were refused as late (a
controller's ``max_latency``), lost, or the loop stalled. Replaying the
stamps behind the clock would have them all refused again, for good, so
the next setpoint goes to the clock: at rest the schedule moves (the rest
pose repeated, as ``retime``); in the motion it skips to the first row
stamped at or after ``now_ns``, the rows between never published (their
number is returned, for the demo to count and log). A motion skipped
ahead stays on its own time axis: the values are those of the motion at
that time, as a robot moving on through the stall would need them.
"""

from bisect import bisect_left

from ..core.units import NS_PER_S

#: [s] the pacing's stall: a schedule behind the clock by less than this is caught up by
#: publishing at once; more restarts the pacing (no burst: the stamps stay behind, then
#: come back to the clock at CATCH_UP_SHARE of the schedule's pace more).
STALL = 0.1
#: After a restart of the pacing, each period is shortened by this share of it until the
#: stamps are back where they were against the clock (100 ms behind: back in 1 s).
CATCH_UP_SHARE = 0.1
#: The same share at rest (the rows are the rest pose repeated: publishing faster loses
#: nothing, and the flow window still bounds what is ahead of the loop): a start's lag of
#: 0.2-0.35 s is back on the clock in 0.4-0.7 s, within the rest hold.
REST_CATCH_UP_SHARE = 0.5
#: [s] the most a start may leave the stamps behind the clock (``Schedule.retime``).
START_LAG = 1.0
START_LAG_NS = int(START_LAG * NS_PER_S)
#: [s] stamps further than this behind the clock: the loop does not keep real time (WARN).
LAG_WARN = 0.1


class Schedule:
    """The stamp [ns] and row index of the next setpoint; ``advance()`` goes to the one after."""

    def __init__(self, offsets, cycle_ns, period_ns, hold_ns, origin):
        """``offsets`` [ns]: of each row in a cycle (the first 0); the rest: see the module."""
        if not offsets or offsets[0] != 0 or period_ns <= 0 or hold_ns < 0:
            raise ValueError('a schedule needs offsets from 0, period_ns > 0 and hold_ns >= 0, '
                             f'got {len(offsets)} offsets, {period_ns!r}, {hold_ns!r}')
        self.offsets, self.cycle_ns = offsets, int(cycle_ns)
        self.period_ns, self.hold_ns = int(period_ns), int(hold_ns)
        self.stamp = int(origin)                # of the next setpoint
        self.start = None                       # when the motion starts (None: not yet known)
        self.index = self.cycle = 0             # the next row in the motion, its cycle

    @property
    def at_rest(self):
        """Tell whether the next setpoint is the first row held (before the motion)."""
        return self.start is None or self.stamp < self.start

    @property
    def row(self):
        """Return the index of the next setpoint's row."""
        return 0 if self.at_rest else self.index

    def loop_closed(self):
        """Start the rest hold now (once): the motion starts ``hold_ns`` after this stamp."""
        if self.start is None:
            self.start = self.stamp + self.hold_ns

    def advance(self):
        """Go to the next setpoint: one period at rest, else the next row at its offset."""
        if self.at_rest:
            self.stamp += self.period_ns
            if self.start is not None and self.stamp > self.start:
                self.stamp = self.start
            return
        self.index += 1
        if self.index == len(self.offsets):
            self.index, self.cycle = 0, self.cycle + 1
        self.stamp = self.start + self.cycle * self.cycle_ns + self.offsets[self.index]

    def retime(self, now_ns, behind_ns=START_LAG_NS):
        """Move a schedule at rest more than ``behind_ns`` behind ``now_ns`` to it; the shift."""
        shift = int(now_ns) - self.stamp
        if not self.at_rest or shift <= behind_ns:
            return 0
        self.stamp += shift
        if self.start is not None:
            self.start += shift
        return shift

    def catch_up(self, now_ns, behind_ns=0):
        """
        Move the next setpoint to ``now_ns`` if more than ``behind_ns`` behind it.

        Returns (shift [ns], rows skipped): at rest the schedule moves by the
        shift and skips nothing; in the motion it goes to the first row
        stamped at or after ``now_ns``. (0, 0): not behind.
        """
        now_ns = int(now_ns)
        if now_ns - self.stamp <= behind_ns:
            return 0, 0
        if self.at_rest:
            return self.retime(now_ns, behind_ns), 0
        cycle, within = divmod(now_ns - self.start, self.cycle_ns)
        index = bisect_left(self.offsets, within)
        if index == len(self.offsets):
            cycle, index = cycle + 1, 0
        skipped = (cycle - self.cycle) * len(self.offsets) + index - self.index
        before, self.cycle, self.index = self.stamp, cycle, index
        self.stamp = self.start + cycle * self.cycle_ns + self.offsets[index]
        return self.stamp - before, skipped


class LagWatch:
    """
    When to say that the stamps run behind the clock: a loop that does not keep real time.

    ``observe(lag)`` [s] returns ('warn', text) once the lag passes ``bound``
    (and again each time it doubles since), ('info', text) when it is back
    under half the bound, else None; ``worst``: the largest lag observed.
    """

    def __init__(self, bound=LAG_WARN):
        self.bound, self.warned, self.worst = float(bound), None, 0.0

    def observe(self, lag):
        """Take the lag [s] of the next stamp behind the clock; what to log, or None."""
        self.worst = max(self.worst, lag)
        if lag > self.bound and (self.warned is None or lag > 2.0 * self.warned):
            self.warned = lag
            return 'warn', (f'setpoint stamps {lag:.3f} s behind the clock (more than '
                            f'{self.bound:g} s): the loop does not keep real time (stalled, '
                            'or slower than the schedule); a controller with max_latency '
                            'refuses stamps that old')
        if self.warned is not None and lag < self.bound / 2:
            self.warned = None
            return 'info', f'setpoint stamps back within {max(lag, 0.0) * 1e3:.1f} ms of the clock'
        return None


__all__ = ['CATCH_UP_SHARE', 'LAG_WARN', 'LagWatch', 'REST_CATCH_UP_SHARE', 'Schedule', 'STALL',
           'START_LAG', 'START_LAG_NS']
