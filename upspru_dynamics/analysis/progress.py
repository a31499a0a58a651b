"""
A progress bar on stderr for long runs, silent when the stream is not a terminal.

It draws nothing during the first ``delay`` seconds (short runs stay quiet)
and redraws at most every 0.1 s.
"""

import sys
import time


class Progress:
    """Bar: ``with Progress('solving', total) as bar: bar.update(done)``, done up to total."""

    def __init__(self, label, total, stream=None, delay=1.0, width=30):
        self.label = label
        self.total = max(int(total), 1)
        self.stream = sys.stderr if stream is None else stream
        self.delay = delay
        self.width = width
        self.start = time.monotonic()
        self.last = 0.0
        self.drawn = False
        isatty = getattr(self.stream, 'isatty', None)
        self.enabled = bool(isatty and isatty())

    def update(self, done):
        """Record progress (``done`` of ``total``); draws when enabled and due."""
        if not self.enabled:
            return
        now = time.monotonic()
        if now - self.start < self.delay or (now - self.last < 0.1 and done < self.total):
            return
        self.last = now
        frac = min(max(done / self.total, 0.0), 1.0)
        fill = int(round(frac * self.width))
        bar = '#' * fill + '-' * (self.width - fill)
        self.stream.write(f'\r{self.label} [{bar}] {100 * frac:5.1f}% {now - self.start:6.1f} s')
        self.stream.flush()
        self.drawn = True

    def close(self):
        """End the bar's line (only if something was drawn)."""
        if self.drawn:
            self.update(self.total)
            self.stream.write('\n')
            self.stream.flush()
            self.drawn = False

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
        return False
