"""
The lean loop with its stages timed, for the profile modes of the benches.

``TimedSpinner`` is ``LeanSpinner`` itself (one wait set, the round robin,
the housekeeping poll), given timed stand-ins through its public
``instrument`` hook: the poll is timed as 'housekeeping', every take as
``take_stage(subscription)`` (one that found nothing as 'take empty'),
every info callback as 'sequence gaps'; ``callback(subscription,
callback)`` (optional) returns what serves each subscription in place of
its callback. The first message taken clears the times and starts the
count (``StageTimer.start``). The untimed ``LeanSpinner`` pays nothing
for it. Both profile benches (``bench_node profile``, ``bench_closed_loop
--profile``) spin their node with it.

``StageTimer`` holds the times [ns] per stage (``wrap`` times a callable,
``rest`` times it less the stages timed inside it) and the count: from
``start`` (``started``: the monotonic time, ``cpu0``: the process CPU time)
to the last call ``counted`` wraps (``count`` calls, ``cpu1``).

The stages of a node are timed from outside, by public names only:
``time_stages(timer, stages)`` replaces the functions of a module or the
methods of a class that a bench's table of stages names (every instance's
calls, from then on; done before the node is built, it also times what the
node captures when it configures, e.g. its readers), ``time_publishes(timer)``
every rclpy publish as 'publish <topic's last name>'.
"""

import importlib
import time

from rclpy.publisher import Publisher
from upspru_dynamics.nodes.lean_spin import LeanSpinner


class StageTimer:
    """Times [ns] per stage (``clock``: 'thread' CPU or 'wall'); ``wrap`` times a callable."""

    def __init__(self, clock='thread'):
        self.times = {}         # cleared in place, never replaced: the wrappers hold it
        self.clock = time.thread_time_ns if clock == 'thread' else time.perf_counter_ns
        self.started = self.cpu0 = self.cpu1 = None
        self.count = 0

    def start(self):
        """Start the count, once: clear the times, note the monotonic and process CPU time."""
        if self.started is None:
            self.times.clear()
            self.started, self.cpu0 = time.monotonic(), time.process_time()

    def counted(self, fn):
        """Return ``fn`` counted: ``count`` calls, ``cpu1`` the process CPU time after the last."""
        def wrapper(*a):
            result = fn(*a)
            self.count += 1
            self.cpu1 = time.process_time()
            return result
        return wrapper

    def add(self, name, ns):
        """Add one time [ns] to stage ``name``."""
        self.times.setdefault(name, []).append(ns)

    def wrap(self, name, fn):
        """Return ``fn`` timed as stage ``name``."""
        clock, times = self.clock, self.times

        def wrapper(*a, **k):
            t0 = clock()
            try:
                return fn(*a, **k)
            finally:
                times.setdefault(name, []).append(clock() - t0)
        return wrapper

    def rest(self, name, fn, inside):
        """Return ``fn`` timed as stage ``name``, less the time of the ``inside`` stages in it."""
        clock, times, add = self.clock, self.times, self.add

        def wrapper(*a):
            before = {k: len(times.get(k, ())) for k in inside}
            t0 = clock()
            result = fn(*a)
            total = clock() - t0
            for k in inside:
                total -= sum(times.get(k, [])[before[k]:])
            add(name, total)
            return result
        return wrapper


class TimedSpinner(LeanSpinner):
    """A ``LeanSpinner`` of ``realtime`` whose housekeeping, takes and info callbacks are timed."""

    def __init__(self, node, timer, realtime, take_stage=lambda subscription: 'take',
                 callback=None, **options):
        self.timer, self.take_stage, self.callback = timer, take_stage, callback
        super().__init__(node, realtime, instrument=self._timed, **options)
        self.executor.spin_once = timer.wrap('housekeeping', self.executor.spin_once)

    def _timed(self, subscription, take, callback, info):
        """Time the take, callback and info callback (the lean loop's ``instrument``)."""
        return (self._timed_take(take, self.take_stage(subscription)),
                callback if self.callback is None else self.callback(subscription, callback),
                None if info is None else self.timer.wrap('sequence gaps', info))

    def _timed_take(self, take, stage):
        """Return ``take`` timed as ``stage`` ('take empty' when it finds nothing)."""
        timer = self.timer
        clock, times = timer.clock, timer.times

        def timed(msg_type, raw):
            t0 = clock()
            taken = take(msg_type, raw)
            dt = clock() - t0
            if taken is None:
                times.setdefault('take empty', []).append(dt)
                return None
            if timer.started is None:           # the first message starts the count
                timer.start()
            times.setdefault(stage, []).append(dt)
            return taken
        return timed


def time_stages(timer, stages):
    """
    Time each stage of ``stages``, (stage, description, timed), that names what it times.

    ``timed``: 'module:function' or 'module:Class.method' (a tuple: several, one
    stage), replaced by its timed self (every instance's calls, from then on);
    None: timed otherwise (the lean loop, ``time_publishes``, a rest). A name
    that does not exist is an error: each revision is profiled by its own bench.
    """
    for stage, _, timed in stages:
        for path in (timed,) if isinstance(timed, str) else timed or ():
            module, _, name = path.partition(':')
            owner = importlib.import_module(module)
            *outer, attribute = name.split('.')
            for part in outer:
                owner = getattr(owner, part)
            setattr(owner, attribute, timer.wrap(stage, getattr(owner, attribute)))


def time_publishes(timer):
    """Time every rclpy publish of this process as stage 'publish <last part of its topic>'."""
    publish, stages = Publisher.publish, {}
    clock, times = timer.clock, timer.times

    def timed(pub, msg):
        stage = stages.get(pub)
        if stage is None:
            stage = stages[pub] = 'publish ' + pub.topic_name.rsplit('/', 1)[-1]
        t0 = clock()
        try:
            return publish(pub, msg)
        finally:
            times.setdefault(stage, []).append(clock() - t0)
    Publisher.publish = timed
