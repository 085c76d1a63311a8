"""A robot's diagnostics as the host accumulates them (robot_diagnostics), fed directly: wrapping deltas, boots, unique ids."""

import pytest

from firmware_protocol.errors import SettingError
from firmware_protocol.host.robot_diagnostics import COUNTER_NAMES, DiagnosticsTracker, RobotDiagnostics
from firmware_protocol.wire.messages import Identity, ReceiveCounters, SafetyCounters, Status
from firmware_protocol.wire.vocabulary import LatchReason


def test_a_fresh_tracker_knows_nothing_and_counts_no_boot():
    snap = DiagnosticsTracker(4).snapshot()
    assert snap == RobotDiagnostics(4)
    assert (snap.boot_id, snap.session, snap.latch_reason, snap.unique_id, snap.boots) == (None, None, None, None, 0)
    assert snap.as_dict()["latch_reason"] is None and snap.as_dict()["other_unique_ids"] == []


def test_boots_count_one_each():
    tracker = DiagnosticsTracker(4)
    for _ in range(3):
        tracker.new_boot()
    assert tracker.snapshot().boots == 3


def test_the_newest_status_and_identity_show_in_the_snapshot_and_its_dict():
    tracker = DiagnosticsTracker(4)
    tracker.take_counts(Status(4, 0xABCD, 12, LatchReason.WATCHDOG, watchdog_trips=2))
    assert tracker.take_identity(Identity(4, 0xDEAD, build_id=9, protocol_version=3)) == 0
    assert tracker.take_identity(Identity(4, 0xDEAD, build_id=10, protocol_version=3)) == 0  # same robot, new build
    snap = tracker.snapshot()
    assert (snap.boot_id, snap.session, snap.latch_reason) == (0xABCD, 12, LatchReason.WATCHDOG)
    assert (snap.unique_id, snap.build_id, snap.protocol_version) == (0xDEAD, 10, 3)
    assert tracker.unique_id == 0xDEAD
    values = snap.as_dict()
    assert values["latch_reason"] == "WATCHDOG" and values["boot_id"] == 0xABCD and values["watchdog_trips"] == 2


def test_counters_add_wrapping_deltas_and_skip_an_older_frame_field_by_field():
    tracker = DiagnosticsTracker(4)
    tracker.take_counts(SafetyCounters(4, speed_clamps=65530, stale_releases=250))
    tracker.take_counts(SafetyCounters(4, speed_clamps=4, stale_releases=2))  # both wrapped: +10, +8
    snap = tracker.snapshot()
    assert (snap.speed_clamps, snap.stale_releases) == (65540, 258)
    # An older frame for speed_clamps (back by 1) but ahead for ramp_clamps: the one skipped, the other taken.
    tracker.take_counts(SafetyCounters(4, speed_clamps=3, ramp_clamps=5, stale_releases=2))
    snap = tracker.snapshot()
    assert (snap.speed_clamps, snap.ramp_clamps, snap.stale_releases) == (65540, 5, 258)


def test_a_move_by_half_the_range_is_taken_for_an_old_frame_and_just_under_it_is_added():
    tracker = DiagnosticsTracker(4)
    tracker.take_counts(ReceiveCounters(4, frames=100))
    tracker.take_counts(ReceiveCounters(4, frames=100 + 32768))  # exactly half: old
    assert tracker.snapshot().frames == 100
    tracker.take_counts(ReceiveCounters(4, frames=100 + 32767))  # just under half: new
    assert tracker.snapshot().frames == 100 + 32767


def test_a_new_boot_counts_its_first_report_in_full():
    tracker = DiagnosticsTracker(4)
    tracker.take_counts(ReceiveCounters(4, crc_failures=7))
    tracker.new_boot()
    tracker.take_counts(ReceiveCounters(4, crc_failures=3))
    assert tracker.snapshot().crc_failures == 10


def test_other_unique_ids_are_counted_each_and_at_most_eight_are_kept():
    tracker = DiagnosticsTracker(4)
    tracker.take_identity(Identity(4, 1))
    assert tracker.take_identity(Identity(4, 2)) == 1
    assert tracker.take_identity(Identity(4, 2)) == 2
    for unique in range(3, 10):  # 2..9: eight others
        assert tracker.take_identity(Identity(4, unique)) == 1
    assert tracker.take_identity(Identity(4, 2)) == 3  # a known other still counts up when the table is full
    assert tracker.take_identity(Identity(4, 10)) == 1  # a ninth is reported but not kept
    assert tracker.snapshot().other_unique_ids == tuple(range(2, 10))
    assert tracker.unique_id == 1 and tracker.snapshot().as_dict()["other_unique_ids"] == list(range(2, 10))
    assert tracker.take_identity(Identity(4, 10)) == 1


@pytest.mark.parametrize("name", ["boots", *COUNTER_NAMES])
@pytest.mark.parametrize("value", [-1, 1.0, True])
def test_a_snapshot_refuses_a_negative_or_non_int_count_by_name(name, value):
    with pytest.raises(SettingError, match=rf"RobotDiagnostics\.{name} must be an int >= 0"):
        RobotDiagnostics(4, **{name: value})
