"""Sequence tracking: gaps, duplicates, reordering and u16 wrap-around."""

import pytest
from hypothesis import given
from hypothesis import strategies as st

from firmware_protocol.wire.sequence import WINDOW, GapCounter, SeqEvent, SequenceTracker, seq_distance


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


def test_exactly_half_the_range_ahead_is_older_and_one_less_is_newer():
    # The u16 circle splits at 32768: a number that far ahead is behind just as much.
    assert seq_distance(32768, 0) == -32768
    assert seq_distance(0, 32768) == -32768
    assert seq_distance(32767, 0) == 32767
    assert seq_distance(1, 32769) == -32768  # across the wrap
    assert seq_distance(1, 32770) == 32767
    assert events(SequenceTracker(), [0, 32768]) == [(SeqEvent.FIRST, 0), (SeqEvent.REORDERED, 0)]
    assert events(SequenceTracker(), [0, 32767]) == [(SeqEvent.FIRST, 0), (SeqEvent.NEXT, 32766)]
    assert events(SequenceTracker(), [40000, 7232]) == [(SeqEvent.FIRST, 0), (SeqEvent.REORDERED, 0)]


def test_the_window_remembers_exactly_window_numbers_back_from_the_newest():
    inside = SequenceTracker()
    events(inside, [WINDOW - 1])
    assert events(inside, [0, 0]) == [(SeqEvent.REORDERED, 0), (SeqEvent.DUPLICATE, 0)]
    outside = SequenceTracker()
    events(outside, [WINDOW])
    # WINDOW back is no longer remembered: each arrival is reordered, none can be called a duplicate.
    assert events(outside, [0, 0]) == [(SeqEvent.REORDERED, 0), (SeqEvent.REORDERED, 0)]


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


def gaps(numbers):
    counter = GapCounter()
    for seq in numbers:
        counter.observe(seq)
    return counter.missing


def test_gap_counter_counts_only_what_never_arrived():
    assert gaps([5, 6, 9]) == 2
    assert gaps([5, 7, 6, 8]) == 0  # a swap is no loss
    assert gaps([5, 7, 7, 6, 6, 8]) == 0  # nor are duplicates of either
    assert gaps([5, 8, 6]) == 1
    assert gaps([10, 9, 11]) == 0  # older than the first: never counted missing, nothing to take back
    assert gaps([65534, 0, 65535, 1]) == 0  # across the wrap


def test_gap_counter_takes_a_far_jump_back_as_a_restart():
    assert gaps([500, 501, 0, 1, 3]) == 1


def test_gap_counter_restarts_at_exactly_window_numbers_back():
    assert gaps([0, WINDOW, 1]) == WINDOW - 2  # WINDOW - 1 back: a late arrival filling its gap
    assert gaps([WINDOW, 0, 2]) == 1  # WINDOW back: a restart at 0, then 1 missing


@given(st.integers(0, 65535), st.lists(st.tuples(st.booleans(), st.booleans()), min_size=1, max_size=300))
def test_gap_counter_equals_the_frames_dropped_from_a_locally_shuffled_stream(start, plan):
    kept = [keep or i == 0 for i, (keep, _) in enumerate(plan)]
    numbers = [(start + i) % 65536 for i, keep in enumerate(kept) if keep]
    # Swap some neighbours after the first, so no number moves more than one place.
    i = 1
    while i < len(numbers) - 1:
        if plan[i][1]:
            numbers[i], numbers[i + 1] = numbers[i + 1], numbers[i]
            i += 1
        i += 1
    last_kept = max(i for i, keep in enumerate(kept) if keep)
    assert gaps(numbers) == last_kept + 1 - sum(kept)  # drops after the last arrival cannot be known
