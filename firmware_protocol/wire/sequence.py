"""Sequence-number bookkeeping for one robot's reports: gaps, duplicates, reordering, u16 wrap.

Sequence numbers are u16 and wrap from 65535 to 0. A number 1 to 32767 ahead of the newest seen
is newer (the ones in between are a gap); anything else, 32768 ahead included, is older. The last
:data:`WINDOW` numbers are remembered, so an old number that was already seen is a duplicate
and one that was not is reordered (it arrived after a newer one). Pure: no clocks, no I/O.
"""

from __future__ import annotations

import enum
from dataclasses import dataclass

__all__ = ["SEQ_MODULUS", "WINDOW", "GapCounter", "SeqEvent", "SeqObservation", "SequenceTracker", "seq_distance"]

SEQ_MODULUS = 1 << 16
WINDOW = 64
"""How many of the newest sequence numbers the tracker remembers."""
_HALF = SEQ_MODULUS // 2
_MASK = (1 << WINDOW) - 1


def seq_distance(newer: int, older: int) -> int:
    """Return how far ``newer`` is ahead of ``older`` modulo 2**16, in -32768..32767."""
    step = (newer - older) % SEQ_MODULUS
    return step - SEQ_MODULUS if step >= _HALF else step


class SeqEvent(enum.Enum):
    """What one received sequence number was."""

    FIRST = "first number seen"
    NEXT = "newer than every number seen"
    DUPLICATE = "already seen"
    REORDERED = "older than the newest, not seen before"


@dataclass(frozen=True, slots=True)
class SeqObservation:
    """The verdict on one sequence number: its event and, for NEXT, how many numbers it skipped."""

    event: SeqEvent
    skipped: int = 0

    def __post_init__(self) -> None:
        if type(self.skipped) is not int or not 0 <= self.skipped < _HALF:
            raise ValueError(f"SeqObservation.skipped must be an int in 0..{_HALF - 1}, got {self.skipped!r}")
        if self.skipped and self.event is not SeqEvent.NEXT:
            raise ValueError(f"only a NEXT observation skips numbers, got {self.event.name} skipping {self.skipped}")


_FIRST = SeqObservation(SeqEvent.FIRST)
_NEXT = SeqObservation(SeqEvent.NEXT)
_DUPLICATE = SeqObservation(SeqEvent.DUPLICATE)
_REORDERED = SeqObservation(SeqEvent.REORDERED)


class SequenceTracker:
    """Classifies the sequence numbers of one stream as they arrive."""

    __slots__ = ("_newest", "_seen")

    def __init__(self) -> None:
        self._newest: int | None = None
        self._seen = 0

    @property
    def newest(self) -> int | None:
        """The newest sequence number seen, or None before the first."""
        return self._newest

    def reset(self) -> None:
        """Forget everything, as after the sender restarted."""
        self._newest = None
        self._seen = 0

    def observe(self, seq: int) -> SeqObservation:
        """Record ``seq`` (0..65535) and return what it was."""
        if type(seq) is not int or not 0 <= seq < SEQ_MODULUS:
            raise ValueError(f"a sequence number must be an int in 0..{SEQ_MODULUS - 1}, got {seq!r}")
        if self._newest is None:
            self._newest, self._seen = seq, 1
            return _FIRST
        ahead = seq_distance(seq, self._newest)
        if ahead > 0:
            self._newest = seq
            self._seen = (self._seen << ahead | 1) & _MASK
            return SeqObservation(SeqEvent.NEXT, ahead - 1) if ahead > 1 else _NEXT
        back = -ahead
        if back < WINDOW:
            bit = 1 << back
            if self._seen & bit:
                return _DUPLICATE
            self._seen |= bit
        return _REORDERED


class GapCounter:
    """Counts the numbers still missing from one stream: a late arrival takes back the gap it left.

    Exact under duplication and reordering within :data:`WINDOW`; a number :data:`WINDOW` or more
    behind the newest is taken as the sender restarting its count.
    """

    __slots__ = ("_tracker", "_first", "missing")

    def __init__(self) -> None:
        self._tracker = SequenceTracker()
        self._first = 0
        self.missing = 0

    def observe(self, seq: int) -> None:
        """Record ``seq`` (0..65535)."""
        newest = self._tracker.newest
        if newest is not None and -seq_distance(seq, newest) >= WINDOW:
            self._tracker.reset()
        seen = self._tracker.observe(seq)
        if seen.event is SeqEvent.FIRST:
            self._first = seq
        elif seen.event is SeqEvent.NEXT:
            self.missing += seen.skipped
        elif seen.event is SeqEvent.REORDERED and seq_distance(seq, self._first) > 0:
            self.missing -= 1  # it was counted missing when a newer number overtook it
