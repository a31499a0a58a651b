"""
Messages lost between a publisher and the node, from publication sequence numbers (no ROS).

Every DDS writer numbers its samples 1, 2, 3, ...; a take's message info
carries that number (``publication_sequence_number``). ``SequenceGaps``
follows one topic: a number more than one past the last means the
samples between were lost on the way (a KEEP_LAST queue that overflowed,
a best-effort drop), which DDS's ``message_lost`` event does not always
report. The info carries no writer id, so with more than one publisher
matched a gap cannot be told from interleaving: such gaps are not
counted and ``unattributed`` says so. A number not past the last (a
publisher restarted, or another one) starts the count afresh.
"""


class SequenceGaps:
    """Lost-sample count of one topic; ``take(seq)`` per message, in take order."""

    def __init__(self, publishers, on_gap=None):
        """
        Follow one topic; ``publishers()`` says how many are matched (asked on a gap).

        ``on_gap(count)``: called with each gap counted.
        """
        self.publishers = publishers
        self.on_gap = on_gap
        self.last = None
        self.lost = 0               # samples lost, since the start
        self.unattributed = 0       # gaps not counted: more than one publisher matched

    def take(self, seq):
        """Take one message's sequence number; return how many were lost just before it."""
        last = self.last
        self.last = seq
        if last is None or seq <= last + 1:
            return 0
        if self.publishers() > 1:
            self.unattributed += 1
            return 0
        gap = seq - last - 1
        self.lost += gap
        if self.on_gap is not None:
            self.on_gap(gap)
        return gap

    def take_info(self, info):
        """Take a message info dict (``publication_sequence_number``), as ``take``."""
        return self.take(info['publication_sequence_number'])


__all__ = ['SequenceGaps']
