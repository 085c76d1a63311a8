"""SensorAssembler: publishes only whole cycles, in either order, never mixing halves."""

import numpy as np
import pytest
from hypothesis import given, strategies as st
from protocol_strategies import PROPERTY, sensor_reports

from firmware_protocol import Command, DecodeError, DropReason, SensorAssembler, SensorReport


def _report(seq: int, robot: int = 1) -> SensorReport:
    return SensorReport(robot, seq, np.arange(7) * 10.0 + seq)


@pytest.mark.parametrize("order", [(0, 1), (1, 0)])
def test_both_halves_of_a_cycle_publish_the_report_in_either_order(order):
    assembler = SensorAssembler()
    halves = _report(5).halves()
    assert assembler.push(halves[order[0]]) is None
    assert assembler.push(halves[order[1]]) == _report(5)
    assert assembler.published == 1 and not assembler.dropped


def test_halves_of_different_cycles_are_never_mixed():
    assembler = SensorAssembler()
    low5, _ = _report(5).halves()
    low6, high6 = _report(6).halves()
    low7, high7 = _report(7).halves()
    assert assembler.push(low5) is None
    assert assembler.push(high7) is None  # overtakes low5
    assert assembler.push(low6) is None  # older than high7: dropped, high7 keeps waiting
    assert assembler.push(high6) is None
    assert assembler.waiting(1) == high7
    assert assembler.push(low7) == _report(7)
    assert assembler.dropped == {DropReason.UNPAIRED: 3}


@pytest.mark.parametrize(("old", "new"), [(5, 6), (65535, 0)])
def test_a_late_half_of_an_old_cycle_does_not_displace_the_current_cycles_half(old, new):
    assembler = SensorAssembler()
    low_old, high_old = _report(old).halves()
    low_new, high_new = _report(new).halves()
    assert [assembler.push(m) for m in (low_old, high_new, high_old, low_new)] == [None, None, None, _report(new)]
    assert assembler.dropped == {DropReason.UNPAIRED: 2}  # low_old overtaken, high_old stale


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
    assert assembler.waiting(1) is None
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
    waiting = sum(assembler.waiting(robot) is not None for robot in range(1, 9))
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
def test_a_cycle_no_newer_half_overtook_is_published_whatever_older_halves_do(cycles):
    reports, arrivals = cycles
    assembler = SensorAssembler()
    published = []
    for _, half in arrivals:
        report = assembler.push(half)
        if report is not None:
            published.append(report)
    assert all(report in reports for report in published)  # never a mix of two cycles
    assert len(set(r.seq for r in published)) == len(published)
    position = {}
    for index, (k, _) in enumerate(arrivals):
        position.setdefault(k, []).append(index)
    for k, report in enumerate(reports):
        complete_at = max(position[k])
        if all(min(position[newer]) > complete_at for newer in range(k + 1, len(reports))):
            assert report in published, f"cycle {report.seq} lost, arrivals {[(h.seq, type(h).__name__) for _, h in arrivals]}"
    waiting = assembler.waiting(1) is not None
    assert 2 * len(published) + assembler.dropped[DropReason.UNPAIRED] + waiting == len(arrivals)
