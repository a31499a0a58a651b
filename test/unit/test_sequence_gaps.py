"""
SequenceGaps (publication sequence numbers -> lost messages): in-order messages are no gap.

Every expected count here is worked by hand from the sequence numbers sent:
a number exactly one past the last is in order (nothing lost, no callback,
the publisher count not asked), a number further on loses the ones between,
a number not past the last starts afresh.
"""

from upspru_dynamics.logic.losses import SequenceGaps


class Recorder:
    """A ``publishers()`` that counts its calls, and an ``on_gap`` that records its counts."""

    def __init__(self, publishers=1):
        self.matched = publishers
        self.asked = 0
        self.gaps = []

    def publishers(self):
        """Return the matched publisher count; count the call."""
        self.asked += 1
        return self.matched

    def on_gap(self, count):
        """Record one gap reported."""
        self.gaps.append(count)


def _follow(publishers=1):
    """Return a SequenceGaps and the Recorder behind its callbacks."""
    rec = Recorder(publishers)
    return SequenceGaps(rec.publishers, on_gap=rec.on_gap), rec


def test_in_order_messages_report_no_gap_at_all():
    """1, 2, ..., 50 in order: each take is 0, no callback, nothing lost, count never asked."""
    gaps, rec = _follow()
    results = [gaps.take(seq) for seq in range(1, 51)]
    assert results == [0] * 50
    assert rec.gaps == []
    assert gaps.lost == 0 and gaps.unattributed == 0
    assert rec.asked == 0
    assert gaps.last == 50


def test_in_order_with_several_publishers_is_not_an_unattributed_gap():
    """With two publishers matched, in-order numbers are still no gap, not 'unattributed'."""
    gaps, rec = _follow(publishers=2)
    for seq in range(1, 21):
        assert gaps.take(seq) == 0
    assert gaps.unattributed == 0 and gaps.lost == 0 and rec.gaps == [] and rec.asked == 0


def test_gaps_are_counted_once_each_and_in_order_ones_between_are_not():
    """1 2 3 7 8 9 10 15 16: gaps of 3 (4..6) and 4 (11..14); nothing else reported."""
    gaps, rec = _follow()
    seqs = [1, 2, 3, 7, 8, 9, 10, 15, 16]
    results = [gaps.take(seq) for seq in seqs]
    assert results == [0, 0, 0, 3, 0, 0, 0, 4, 0]
    assert rec.gaps == [3, 4]
    assert gaps.lost == 7
    assert rec.asked == 2                  # asked on each of the two gaps only
    assert gaps.unattributed == 0


def test_restart_and_repeat_are_not_gaps():
    """A number not past the last (restart, repeat) starts afresh; the next in order is fine."""
    gaps, rec = _follow()
    for seq in (5, 6, 6, 1, 2, 3):
        assert gaps.take(seq) == 0
    assert gaps.take(5) == 1               # 4 lost after the restart at 1
    assert rec.gaps == [1] and gaps.lost == 1 and rec.asked == 1


def test_gap_with_several_publishers_is_unattributed():
    """Two publishers: a jump is counted as unattributed, not lost; in-order ones are neither."""
    gaps, rec = _follow(publishers=2)
    results = [gaps.take(seq) for seq in (1, 2, 9, 10, 11)]
    assert results == [0, 0, 0, 0, 0]
    assert gaps.unattributed == 1 and gaps.lost == 0 and rec.gaps == [] and rec.asked == 1


def test_take_info_in_order_and_with_a_gap():
    """The message-info form: same counts as ``take``."""
    gaps, rec = _follow()
    infos = [{'publication_sequence_number': n} for n in (10, 11, 12, 14, 15)]
    assert [gaps.take_info(info) for info in infos] == [0, 0, 0, 1, 0]
    assert rec.gaps == [1] and gaps.lost == 1 and rec.asked == 1


def test_without_callback_in_order_is_zero_and_not_none():
    """No ``on_gap``: in-order takes return 0 (an int), the count stays 0."""
    gaps = SequenceGaps(lambda: 1)
    out = [gaps.take(seq) for seq in range(1, 6)]
    assert out == [0] * 5 and all(type(v) is int for v in out)
    assert gaps.lost == 0
