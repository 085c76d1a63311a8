"""Messages validate themselves, normalise sentinels and compare by value."""

import math

import numpy as np
import pytest

from firmware_protocol import (
    BLOCKED_RANGE_MM,
    NO_ECHO_RANGE_MM,
    PROTOCOL_VERSION,
    SCHEMA_HASH,
    Command,
    CommandFlags,
    EmergencyStop,
    EncodeError,
    Heartbeat,
    Odometry,
    RobotState,
    SensorHigh,
    SensorLow,
    SensorReport,
    SensorStatus,
    VersionMismatchError,
)


def test_command_holds_a_read_only_float32_speed_vector():
    command = Command(3, 7, [120, -80])
    assert command.speed_mm_s.dtype == np.float32 and command.speed_mm_s.shape == (2,)
    assert command.speed_mm_s.tolist() == [120.0, -80.0]
    with pytest.raises(ValueError):
        command.speed_mm_s[0] = 1.0


@pytest.mark.parametrize(
    ("arguments", "message"),
    [
        ((0, 1, (0, 0)), "robot_id"),
        ((32, 1, (0, 0)), "robot_id"),
        ((True, 1, (0, 0)), "robot_id"),
        ((1, -1, (0, 0)), "seq"),
        ((1, 65536, (0, 0)), "seq"),
        ((1, 1, (0, 0, 0)), "shape"),
        ((1, 1, (math.nan, 0)), "finite"),
        ((1, 1, (math.inf, 0)), "finite"),
        ((1, 1, (1e39, 0)), "finite"),
        ((1, 1, ("fast", 0)), "numbers"),
        ((1, 1, (0, 0), 0x80), "bits"),
        ((1, 1, (0, 0), "ENABLE"), "CommandFlags"),
    ],
)
def test_command_refuses_invalid_fields_by_name(arguments, message):
    with pytest.raises(EncodeError, match=message):
        Command(*arguments)


def test_sensor_report_writes_sentinel_values_and_flags_them():
    report = SensorReport(2, 9, [1, 2, 3, 4, 5, 6, 7], no_echo=0b0000001, blocked=0b1000000)
    assert report.range_mm.dtype == np.float32
    assert report.range_mm.tolist() == [NO_ECHO_RANGE_MM, 2, 3, 4, 5, 6, BLOCKED_RANGE_MM]
    assert report.is_distance.tolist() == [False, True, True, True, True, True, False]
    assert report == SensorReport(2, 9, [99, 2, 3, 4, 5, 6, 42], no_echo=1, blocked=64)


def test_sensor_report_refuses_a_range_both_blocked_and_without_echo():
    with pytest.raises(EncodeError, match="both"):
        SensorReport(2, 9, np.zeros(7), no_echo=0b10, blocked=0b11)


def test_sensor_report_splits_into_halves_and_joins_back():
    report = SensorReport(4, 300, np.arange(7) * 10.0, SensorStatus.BUMPER, no_echo=0b0100100, blocked=0b1000010)
    low, high = report.halves()
    assert (low.seq, high.seq, low.robot_id, high.robot_id) == (300, 300, 4, 4)
    assert (low.no_echo, low.blocked, high.no_echo, high.blocked) == (0b0100, 0b0010, 0b010, 0b100)
    assert high.status == SensorStatus.BUMPER
    assert SensorReport.from_halves(low, high) == report


def test_halves_of_different_cycles_refuse_to_join():
    low = SensorLow(1, 5, (1, 2, 3, 4))
    high = SensorHigh(1, 6, (5, 6, 7))
    with pytest.raises(EncodeError, match="different reports"):
        SensorReport.from_halves(low, high)


def test_equal_messages_hash_equal_and_differ_when_a_field_differs():
    a, b = Command(1, 2, (3, 4)), Command(1, 2, (3.0, 4.0))
    assert a == b and hash(a) == hash(b)
    assert a != Command(1, 2, (3, 5)) and a != Command(1, 2, (3, 4), CommandFlags.STOP)
    assert Odometry(1, 2, (1, 2)) != Command(1, 2, (1, 2))


def test_emergency_stop_is_a_broadcast():
    assert EmergencyStop().robot_id == 0


def test_heartbeat_compatibility_check_names_the_mismatch():
    good = Heartbeat(1, RobotState.IDLE)
    assert good.compatible and good.protocol_version == PROTOCOL_VERSION and good.schema_hash == SCHEMA_HASH
    good.check_compatible()
    with pytest.raises(VersionMismatchError, match="protocol version 9") as info:
        Heartbeat(1, RobotState.IDLE, protocol_version=9).check_compatible()
    assert (info.value.expected, info.value.actual) == (PROTOCOL_VERSION, 9)
    wrong_hash = (SCHEMA_HASH + 1) & 0xFFFF
    with pytest.raises(VersionMismatchError, match="schema hash"):
        Heartbeat(1, RobotState.IDLE, schema_hash=wrong_hash).check_compatible()
    assert not Heartbeat(1, RobotState.IDLE, schema_hash=wrong_hash).compatible


def test_heartbeat_refuses_an_unknown_state():
    with pytest.raises(EncodeError, match="RobotState"):
        Heartbeat(1, 7)


def test_messages_are_frozen():
    with pytest.raises(AttributeError):
        Command(1, 2, (3, 4)).seq = 3  # type: ignore[misc]


def test_range_bits_are_the_mask_bit_of_each_range_and_read_only():
    from firmware_protocol.wire.messages import RANGE_BITS

    assert RANGE_BITS.tolist() == [1, 2, 4, 8, 16, 32, 64] and not RANGE_BITS.flags.writeable
    report = SensorReport(1, 0, np.full(7, 100.0), no_echo=0b1000001, blocked=0b10)
    assert ((report.no_echo & RANGE_BITS) != 0).tolist() == [True, False, False, False, False, False, True]
