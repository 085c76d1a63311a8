"""The fault injector: what it does to frames, and that it counts exactly that."""

import numpy as np
import pytest

from firmware_protocol import (
    Command,
    DropReason,
    Heartbeat,
    RobotState,
    SensorReport,
    SerialDecoder,
    encode_frame,
)
from firmware_protocol.mock import FaultInjector, FaultPlan, OutgoingFrame

RANGES = np.arange(7, dtype=np.float32) * 100


def serial_frames(count, robot_id=1):
    frames = []
    for seq in range(count):
        message = SensorReport(robot_id, seq, RANGES) if seq % 2 else Heartbeat(robot_id, RobotState.IDLE)
        frames.append(OutgoingFrame(message, encode_frame(message, frame_seq=seq)))
    return frames


def run(plan, frames, serial=True, now=0.0):
    injector = FaultInjector(plan, serial=serial, bus_error=lambda: b"\x55" * 7 + b"\x00")
    injector.submit(frames, now)
    return injector, [wire for _, wire in injector.due(now + 10)]


def test_no_faults_passes_every_frame_through_in_order():
    frames = serial_frames(20)
    injector, out = run(FaultPlan(), frames)
    assert out == [f.wire for f in frames]
    assert injector.counters.frames == 20 and injector.counters.dropped == 0


@pytest.mark.parametrize("plan", [FaultPlan(corrupt_serial=0.3, seed=4), FaultPlan(truncate_serial=0.3, seed=5),
                                  FaultPlan(bus_error_every=7)])
def test_every_damaged_serial_frame_is_exactly_one_decoder_drop(plan):
    frames = serial_frames(400)
    injector, out = run(plan, frames)
    decoder = SerialDecoder()
    delivered = decoder.feed(b"".join(out))
    counts = injector.counters
    damaged = counts.corrupted + counts.truncated + counts.bus_errors
    assert damaged > 10 and sum(decoder.dropped.values()) == damaged
    assert len(delivered) == 400 - counts.corrupted - counts.truncated
    originals = {(type(f.message), getattr(f.message, "seq", None)): f.message for f in frames}
    assert all(originals[(type(m), getattr(m, "seq", None))] == m for m in delivered)


def test_drops_are_counted_and_damaged_reports_are_distinct_robot_seq_pairs():
    report = SensorReport(2, 7, RANGES)
    low, high = report.halves()
    frames = [OutgoingFrame(low, "low"), OutgoingFrame(high, "high")] * 50
    injector, out = run(FaultPlan(drop=1.0), frames, serial=False)
    assert out == [] and injector.counters.dropped == 100 and injector.counters.damaged_reports == 1


def test_duplicates_are_extra_copies_right_after_the_original():
    frames = serial_frames(200)
    injector, out = run(FaultPlan(duplicate=0.2, seed=3), frames)
    counts = injector.counters
    assert len(out) == 200 + counts.duplicated and counts.duplicated > 10
    assert counts.duplicated_sensor_frames == sum(
        1 for a, b in zip(out, out[1:]) if a == b and SerialDecoder().feed(a)[0].kind == 4
    )


def test_reordering_swaps_neighbours_and_keeps_every_frame():
    frames = serial_frames(100)
    injector, out = run(FaultPlan(reorder=0.3, seed=2), frames)
    assert sorted(out) == sorted(f.wire for f in frames)
    swaps = sum(1 for i, f in enumerate(frames) if out[i] != f.wire) // 2
    assert swaps == injector.counters.reordered > 5


def test_delays_hold_frames_until_due():
    frames = serial_frames(50)
    injector = FaultInjector(FaultPlan(delay_s=(0.01, 0.02), seed=1), serial=True, bus_error=bytes)
    injector.submit(frames, 1.0)
    assert injector.due(1.0099) == [] and 1.01 <= injector.next_due_s() <= 1.02
    assert len(injector.due(1.02)) == 50 and injector.counters.delayed == 50


def test_the_same_seed_injects_the_same_faults():
    plan = FaultPlan(drop=0.1, corrupt_serial=0.1, duplicate=0.1, reorder=0.1, seed=9)
    assert run(plan, serial_frames(300))[1] == run(plan, serial_frames(300))[1]


@pytest.mark.parametrize(
    ("field", "value"),
    [("drop", 1.5), ("duplicate", -0.1), ("reorder", True), ("delay_s", (0.2, 0.1)), ("delay_s", "x"),
     ("bus_error_every", 0), ("seed", -1), ("corrupt_serial", float("nan")), ("unplug", 3), ("unplug", ((3, 1.0),)),
     ("unplug", ((0, 1.0, 1.0),)), ("unplug", ((3, -1.0, 1.0),)), ("unplug", ((3, 1.0, 0.0),)),
     ("unplug", ((3, 1.0, float("inf")),)), ("unplug", ((True, 1.0, 1.0),)),
     ("health", 3), ("health", ((3, 1.0),)), ("health", ((0, 1.0, 2),)), ("health", ((3, -1.0, 2),)),
     ("health", ((3, 1.0, 1),)), ("health", ((3, 1.0, 0x40),)), ("health", ((3, 1.0, True),)),
     ("health", ((3, float("nan"), 2),))],
)
def test_bad_plans_are_refused(field, value):
    with pytest.raises(ValueError, match=f"FaultPlan.{field}"):
        FaultPlan(**{field: value})


def test_an_unplugged_robot_is_off_the_wire_for_its_duration_and_its_lost_reports_count_as_damaged():
    injector = FaultInjector(FaultPlan(unplug=[(3, 1.0, 0.5)]), serial=False, bus_error=lambda: None)
    injector.start(100.0)
    assert not injector.unplugged(3, 100.99) and injector.next_due_s() == 101.0
    assert injector.unplugged(3, 101.0) and not injector.unplugged(2, 101.0)
    assert injector.unplugged(3, 101.49) and not injector.unplugged(3, 101.5)
    injector.unplug(2, 200.0, 1.0)
    injector.lose_incoming(Command(2, 7, (0, 0)))  # no report of seq 7 will come
    injector.lose_outgoing(SensorReport(2, 8, RANGES))
    injector.lose_outgoing(Heartbeat(2, RobotState.RUNNING))
    counters = injector.counters
    assert (counters.unplugs, counters.unplugged_commands, counters.unplugged_messages) == (2, 1, 2)
    assert counters.damaged_reports == 2


def test_decoder_drop_reasons_for_noise():
    decoder = SerialDecoder()
    decoder.feed(b"\x55" * 7 + b"\x00")
    assert decoder.dropped == {DropReason.FRAMING: 1}


def test_a_health_plan_keeps_its_entries_as_health_flags():
    from firmware_protocol import HealthFlags

    plan = FaultPlan(health=[(3, 1, 0x0A), (3, 2.5, HealthFlags(0))])
    assert plan.health == ((3, 1.0, HealthFlags.MOTOR_FAULT | HealthFlags.LOW_BATTERY), (3, 2.5, HealthFlags(0)))
    assert all(type(flags) is HealthFlags for _, _, flags in plan.health)
