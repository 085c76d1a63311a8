"""The mock firmware as a pure state machine: boot latch, enable, reports, watchdog latch, emergency stop."""

import numpy as np
import pytest

from firmware_protocol import (
    SCHEMA_HASH,
    Command,
    CommandFlags,
    EmergencyStop,
    HealthFlags,
    Heartbeat,
    Odometry,
    RobotState,
    SensorReport,
    SensorStatus,
)
from firmware_protocol.mock import MockRobotFirmware

RANGES = np.array([100, 200, 300, 400, 500, 600, 700], np.float32)
TRAVEL = np.array([1000.0, 2000.0])
ENABLE = CommandFlags.ENABLE
CLEAR = CommandFlags.ENABLE | CommandFlags.CLEAR_FAULTS


def booted(**kw):
    firmware = MockRobotFirmware(3, seed=1, **kw)
    out = firmware.boot(0.0, TRAVEL)
    return firmware, out


def command(firmware, seq, now, flags=ENABLE, speed=(100.0, -50.0), travel=TRAVEL, ranges=RANGES):
    return firmware.receive(Command(3, seq, speed, flags), now, ranges, travel)


def of(kind, messages):
    return [m for m in messages if type(m) is kind]


def test_boot_sends_a_boot_heartbeat_then_latches_with_motors_off():
    firmware, out = booted()
    assert [type(m) for m in out] == [Heartbeat] and out[0].state is RobotState.BOOT
    assert out[0].schema_hash == SCHEMA_HASH and out[0].boot_id == firmware.boot_id
    assert firmware.state is RobotState.STOPPED and firmware.latched and not firmware.speed_mm_s.any()
    assert firmware.heartbeat().errors == HealthFlags(0)  # latched, but no watchdog trip to report


def test_a_booted_robot_is_driven_only_by_a_command_with_clear_faults():
    firmware, _ = booted()
    out = command(firmware, 1, 0.01)  # plain ENABLE: ignored, still answered
    assert not firmware.speed_mm_s.any() and firmware.state is RobotState.STOPPED
    assert of(SensorReport, out)[0].seq == 1 and of(SensorReport, out)[0].status == SensorStatus(0)
    command(firmware, 2, 0.02, flags=CLEAR)
    assert firmware.speed_mm_s.tolist() == [100.0, -50.0] and firmware.state is RobotState.RUNNING


def test_after_a_reboot_a_plain_enable_leaves_the_wheels_at_zero():
    firmware, _ = booted()
    command(firmware, 1, 0.01, flags=CLEAR)
    command(firmware, 2, 0.02)
    assert firmware.speed_mm_s.any()
    firmware.reboot(0.03, TRAVEL)
    for seq in range(3, 8):  # a host that missed the BOOT heartbeat keeps sending ENABLE
        out = command(firmware, seq, 0.01 * seq)
        assert not firmware.speed_mm_s.any() and firmware.state is RobotState.STOPPED
        assert SensorStatus.MOTORS_ENABLED not in of(SensorReport, out)[0].status
    command(firmware, 8, 0.08, flags=CLEAR)
    assert firmware.speed_mm_s.any() and firmware.last_command_seq == 8


def test_a_reboot_draws_a_new_boot_id_and_restarts_odometry():
    firmware, out = booted()
    command(firmware, 1, 0.01)
    again = firmware.reboot(0.02, TRAVEL + 50)
    assert again[0].boot_id != out[0].boot_id and again[0].state is RobotState.BOOT
    assert not firmware.speed_mm_s.any() and firmware.last_command_seq == 0
    assert firmware.odometry(3, TRAVEL + 60).travel_mm.tolist() == [10.0, 10.0]


def test_motors_stay_off_without_enable_and_every_command_is_answered_with_its_seq():
    firmware, _ = booted()
    out = command(firmware, 9, 0.01, flags=CommandFlags.CLEAR_FAULTS)
    assert not firmware.speed_mm_s.any() and firmware.state is RobotState.IDLE
    (report,) = of(SensorReport, out)
    assert report.seq == 9 and np.array_equal(report.range_mm, RANGES) and report.status == SensorStatus(0)
    out = command(firmware, 10, 0.02)
    assert firmware.speed_mm_s.tolist() == [100.0, -50.0] and firmware.state is RobotState.RUNNING
    assert of(SensorReport, out)[0].status == SensorStatus.MOTORS_ENABLED
    assert firmware.last_command_seq == 10


def test_stop_flag_brakes_and_disables_without_latching():
    firmware, _ = booted()
    command(firmware, 1, 0.01, flags=CLEAR)
    command(firmware, 2, 0.02, flags=CommandFlags.STOP | ENABLE)
    assert not firmware.speed_mm_s.any() and firmware.state is RobotState.IDLE
    command(firmware, 3, 0.03)
    assert firmware.speed_mm_s.any()


def test_odometry_follows_every_nth_command_counted_from_boot():
    firmware, _ = booted(odometry_every=2)
    counts = [len(of(Odometry, command(firmware, seq, 0.01 * seq, travel=TRAVEL + seq))) for seq in range(1, 5)]
    assert counts == [0, 1, 0, 1]
    command(firmware, 5, 0.05)
    assert of(Odometry, command(firmware, 6, 0.06, travel=TRAVEL + 7))[0].travel_mm.tolist() == [7.0, 7.0]


def test_the_watchdog_trips_latches_and_only_clear_faults_re_enables():
    firmware, _ = booted(watchdog_s=0.1)
    command(firmware, 1, 1.0, flags=CLEAR)
    assert firmware.poll(1.09, TRAVEL) == []
    (trip,) = firmware.poll(1.11, TRAVEL)
    assert trip.state is RobotState.STOPPED and HealthFlags.WATCHDOG_TRIPPED in trip.errors
    assert not firmware.speed_mm_s.any()
    out = command(firmware, 2, 1.2)  # ENABLE alone is ignored while latched, but still answered
    assert not firmware.speed_mm_s.any() and firmware.last_command_seq == 1
    assert of(SensorReport, out)[0].seq == 2 and of(SensorReport, out)[0].status == SensorStatus(0)
    command(firmware, 3, 1.3, flags=CLEAR)
    assert firmware.speed_mm_s.any() and not firmware.watchdog_tripped and firmware.last_command_seq == 3
    assert firmware.heartbeat().errors == HealthFlags(0)


def test_the_watchdog_is_not_armed_while_motors_are_off():
    firmware, _ = booted(watchdog_s=0.1)
    command(firmware, 1, 1.0, flags=CommandFlags.CLEAR_FAULTS)
    assert not firmware.watchdog_tripped and all(not m.errors for m in firmware.poll(5.0, TRAVEL))


def test_emergency_stop_latches_until_clear_faults():
    firmware, _ = booted()
    command(firmware, 1, 0.01, flags=CLEAR)
    (beat,) = firmware.receive(EmergencyStop(), 0.02, RANGES, TRAVEL)
    assert beat.state is RobotState.STOPPED and not firmware.speed_mm_s.any()
    command(firmware, 2, 0.03)
    assert not firmware.speed_mm_s.any()
    command(firmware, 3, 0.04, flags=CLEAR)
    assert firmware.state is RobotState.RUNNING


def test_heartbeats_come_every_heartbeat_s():
    firmware, _ = booted(heartbeat_s=0.1)
    beats = [len(firmware.poll(t / 100, TRAVEL)) for t in range(1, 32)]
    assert sum(beats) == 3 and firmware.next_event_s() == pytest.approx(0.4)


def test_commands_for_other_robots_are_ignored():
    firmware, _ = booted()
    assert firmware.receive(Command(4, 1, (1.0, 1.0)), 0.01, RANGES, TRAVEL) == []
    assert firmware.commands_received == 0


def test_out_of_range_readings_become_sentinels():
    firmware, _ = booted()
    ranges = np.array([np.nan, -1.0, 5000.0, np.inf, 0.0, 4093.0, 12.4], np.float32)
    (report,) = of(SensorReport, command(firmware, 1, 0.01, ranges=ranges))
    assert report.blocked == 0b11 and report.no_echo == 0b1100
    assert report.range_mm.tolist() == [0.0, 0.0, 4093.0, 4093.0, 0.0, 4093.0, pytest.approx(12.4)]


@pytest.mark.parametrize(("field", "value"), [("watchdog_s", 0), ("heartbeat_s", -1.0), ("odometry_every", 0)])
def test_bad_settings_are_refused(field, value):
    with pytest.raises(ValueError, match=field):
        MockRobotFirmware(1, **{field: value})


def test_the_default_watchdog_is_the_documented_one_and_stops_a_robot_within_it():
    import inspect
    import re
    from pathlib import Path

    from firmware_protocol.mock import MockColony

    docs = (Path(__file__).resolve().parents[3] / "docs" / "bridge.md").read_text()
    documented = float(re.search(r"\*\*The default watchdog is ([0-9.]+) s\*\*", docs).group(1))
    assert inspect.signature(MockColony).parameters["watchdog_s"].default == documented
    assert inspect.signature(MockRobotFirmware).parameters["watchdog_s"].default == documented
    firmware, _ = booted()
    command(firmware, 1, 1.0, flags=CLEAR)
    assert firmware.poll(1.0 + documented * 0.99, TRAVEL) == [] and firmware.speed_mm_s.any()
    tripped = firmware.poll(1.0 + documented * 1.01, TRAVEL)
    assert firmware.watchdog_tripped and not firmware.speed_mm_s.any() and of(Heartbeat, tripped)
