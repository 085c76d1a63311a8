"""SensorAssembler: publishes only whole cycles, in either order, never mixing halves."""

import numpy as np
import pytest
from hypothesis import given, strategies as st
from protocol_strategies import PROPERTY, sensor_reports

from firmware_protocol import Command, DecodeError, DropReason, SensorAssembler, SensorReport
from firmware_protocol.host.assembler import PAIRING_WINDOW


def _report(seq: int, robot: int = 1) -> SensorReport:
    return SensorReport(robot, seq, np.arange(7) * 10.0 + seq)


@pytest.mark.parametrize("order", [(0, 1), (1, 0)])
def test_both_halves_of_a_cycle_publish_the_report_in_either_order(order):
    assembler = SensorAssembler()
    halves = _report(5).halves()
    assert assembler.push(halves[order[0]]) is None
    assert assembler.push(halves[order[1]]) == _report(5)
    assert assembler.published == 1 and not assembler.dropped


def test_halves_of_different_cycles_are_never_mixed_and_late_halves_still_pair():
    assembler = SensorAssembler()
    low5, high5 = _report(5).halves()
    low6, high6 = _report(6).halves()
    low7, high7 = _report(7).halves()
    assert assembler.push(low5) is None
    assert assembler.push(high7) is None  # overtakes low5, which keeps waiting
    assert assembler.push(low6) is None
    assert assembler.waiting(1) == (low5, low6, high7)
    assert assembler.push(high6) == _report(6)
    assert assembler.push(low7) == _report(7)
    assert assembler.push(high5) == _report(5)  # late, not lost
    assert not assembler.dropped and assembler.waiting(1) == ()


@pytest.mark.parametrize(("old", "new"), [(5, 6), (65535, 0)])
def test_halves_of_consecutive_cycles_interleaved_by_delay_all_pair(old, new):
    # A delay over a period on classic CAN: the halves of two cycles arrive interleaved.
    assembler = SensorAssembler()
    low_old, high_old = _report(old).halves()
    low_new, high_new = _report(new).halves()
    arrivals = [assembler.push(m) for m in (low_old, low_new, high_old, high_new)]
    assert arrivals == [None, None, _report(old), _report(new)]
    assert not assembler.dropped


def test_a_half_whose_partner_never_comes_is_dropped_once_a_window_of_newer_cycles_passed():
    assembler = SensorAssembler()
    low0, _ = _report(0).halves()
    assembler.push(low0)
    for seq in range(1, PAIRING_WINDOW):
        assembler.push(_report(seq).halves()[1])  # only high halves: nothing pairs
    assert not assembler.dropped and len(assembler.waiting(1)) == PAIRING_WINDOW
    assembler.push(_report(PAIRING_WINDOW).halves()[1])
    assert assembler.dropped == {DropReason.UNPAIRED: 1}
    assert low0 not in assembler.waiting(1) and len(assembler.waiting(1)) == PAIRING_WINDOW


def test_a_half_far_behind_every_other_is_taken_as_a_restarted_sequence():
    assembler = SensorAssembler()
    assembler.push(_report(40000).halves()[0])
    low, high = _report(3).halves()  # 40000 - 3 is beyond half the range: 3 is newer, 40000's half is dropped
    assert assembler.push(low) is None
    assert assembler.push(high) == _report(3)
    assert assembler.dropped == {DropReason.UNPAIRED: 1}
    restart = SensorAssembler()
    restart.push(_report(1000).halves()[0])
    low, high = _report(1000 - PAIRING_WINDOW).halves()  # a window behind: the sender restarted its count
    assert restart.push(low) is None and restart.push(high) == _report(1000 - PAIRING_WINDOW)
    assert restart.dropped == {DropReason.UNPAIRED: 1}


def test_duplicates_of_a_waiting_half_or_a_published_cycle_are_dropped():
    assembler = SensorAssembler()
    low, high = _report(5).halves()
    assembler.push(low)
    assert assembler.push(low) is None
    assert assembler.push(high) == _report(5)
    assert assembler.push(high) is None and assembler.push(low) is None
    assert assembler.dropped == {DropReason.DUPLICATE: 3}
    assert assembler.published == 1


def test_robots_are_paired_separately_and_foreign_robots_counted():
    assembler = SensorAssembler(robot_ids=[1, 2])
    low1, high1 = _report(5, robot=1).halves()
    low2, high2 = _report(5, robot=2).halves()
    low9, _ = _report(5, robot=9).halves()
    assert [assembler.push(m) for m in (low1, low2, low9, high2, high1)] == [
        None, None, None, _report(5, robot=2), _report(5, robot=1),
    ]
    assert assembler.dropped == {DropReason.FOREIGN_ROBOT: 1}


def test_forget_clears_a_rebooted_robot():
    assembler = SensorAssembler()
    low, high = _report(0).halves()
    assembler.push(low)
    assembler.push(high)
    assembler.forget(1)
    assert assembler.waiting(1) == ()
    assembler.push(low)
    assert assembler.push(high) == _report(0)


def test_whole_reports_pass_through_and_other_messages_are_refused():
    assembler = SensorAssembler()
    assert assembler.push(_report(3)) == _report(3)
    with pytest.raises(DecodeError):
        assembler.push(Command(1, 0, (0, 0)))  # type: ignore[arg-type]


_DISTINCT_CYCLES = st.lists(sensor_reports, min_size=1, max_size=12, unique_by=lambda r: (r.robot_id, r.seq))


@PROPERTY
@given(_DISTINCT_CYCLES, st.randoms(use_true_random=False))
def test_any_arrival_order_publishes_only_reports_that_were_sent(reports, rng):
    halves = [half for report in reports for half in report.halves()]
    rng.shuffle(halves)
    assembler = SensorAssembler()
    sent = {(r.robot_id, r.seq): r for r in reports}
    for half in halves:
        published = assembler.push(half)
        if published is not None:
            assert published == sent[(published.robot_id, published.seq)]
    waiting = sum(len(assembler.waiting(robot)) for robot in range(1, 9))
    assert 2 * assembler.published + sum(assembler.dropped.values()) + waiting == len(halves)


@PROPERTY
@given(_DISTINCT_CYCLES)
def test_halves_arriving_together_publish_every_report(reports):
    assembler = SensorAssembler()
    published = [assembler.push(half) for report in reports for half in report.halves()]
    assert [p for p in published if p is not None] == reports


@st.composite
def _interleaved_cycles(draw):
    """Consecutive cycles (u16 wrap included) of one robot, and an arrival order of their halves."""
    first, count = draw(st.integers(0, 0xFFFF)), draw(st.integers(1, 6))
    reports = [_report((first + k) & 0xFFFF) for k in range(count)]
    halves = [(k, half) for k, report in enumerate(reports) for half in report.halves()]
    return reports, draw(st.permutations(halves))


@PROPERTY
@given(_interleaved_cycles())
def test_every_cycle_is_published_whatever_the_order_of_its_halves(cycles):
    reports, arrivals = cycles
    assembler = SensorAssembler()
    published = [report for _, half in arrivals if (report := assembler.push(half)) is not None]
    assert sorted(published, key=reports.index) == reports  # each once, never a mix of two cycles
    assert not assembler.dropped and assembler.waiting(1) == ()
