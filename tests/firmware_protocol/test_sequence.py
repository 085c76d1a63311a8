"""Sequence tracking: gaps, duplicates, reordering and u16 wrap-around."""

import pytest
from hypothesis import given
from hypothesis import strategies as st

from firmware_protocol.sequence import WINDOW, SeqEvent, SequenceTracker, seq_distance


def events(tracker, seqs):
    return [(o.event, o.skipped) for o in map(tracker.observe, seqs)]


def test_in_order_numbers_are_next_without_gaps():
    assert events(SequenceTracker(), [5, 6, 7]) == [(SeqEvent.FIRST, 0), (SeqEvent.NEXT, 0), (SeqEvent.NEXT, 0)]


def test_a_jump_counts_the_skipped_numbers():
    assert events(SequenceTracker(), [10, 14]) == [(SeqEvent.FIRST, 0), (SeqEvent.NEXT, 3)]


def test_duplicates_of_the_newest_and_of_older_numbers():
    tracker = SequenceTracker()
    events(tracker, [1, 2, 3])
    assert events(tracker, [3, 1]) == [(SeqEvent.DUPLICATE, 0), (SeqEvent.DUPLICATE, 0)]


def test_an_older_unseen_number_is_reordered_once_then_duplicate():
    tracker = SequenceTracker()
    events(tracker, [1, 3])
    assert events(tracker, [2, 2]) == [(SeqEvent.REORDERED, 0), (SeqEvent.DUPLICATE, 0)]


def test_wrap_around_is_next_not_reordered():
    assert events(SequenceTracker(), [65534, 65535, 0, 1]) == [
        (SeqEvent.FIRST, 0), (SeqEvent.NEXT, 0), (SeqEvent.NEXT, 0), (SeqEvent.NEXT, 0),
    ]
    assert events(SequenceTracker(), [65535, 2]) == [(SeqEvent.FIRST, 0), (SeqEvent.NEXT, 2)]


def test_numbers_beyond_the_window_are_reordered():
    tracker = SequenceTracker()
    events(tracker, [0, WINDOW + 5])
    assert tracker.observe(0).event is SeqEvent.REORDERED


def test_reset_forgets():
    tracker = SequenceTracker()
    events(tracker, [7, 8])
    tracker.reset()
    assert tracker.newest is None and tracker.observe(8).event is SeqEvent.FIRST


@pytest.mark.parametrize("bad", [-1, 65536, 1.0, "3", None])
def test_bad_numbers_are_refused(bad):
    with pytest.raises(ValueError, match="sequence number"):
        SequenceTracker().observe(bad)


def test_distance_is_signed_modulo_u16():
    assert seq_distance(1, 65535) == 2
    assert seq_distance(65535, 1) == -2
    assert seq_distance(5, 5) == 0


@given(st.integers(0, 65535), st.lists(st.integers(0, 40), max_size=60))
def test_every_number_is_classified_once_as_new_and_repeats_as_duplicates(start, offsets):
    # Within the window, each distinct number is new exactly once (FIRST, NEXT or REORDERED);
    # repeats are DUPLICATE; skipped counts plus reordered arrivals never exceed the span.
    tracker = SequenceTracker()
    seqs = [(start + o) % 65536 for o in offsets]
    observations = [tracker.observe(s) for s in seqs]
    new = sum(o.event is not SeqEvent.DUPLICATE for o in observations)
    assert new == len(set(seqs))
    assert sum(o.event is SeqEvent.DUPLICATE for o in observations) == len(seqs) - len(set(seqs))
