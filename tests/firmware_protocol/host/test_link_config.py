"""LinkConfig: defaults, validation naming the field, and the bus-load refusal."""

import dataclasses
import math

import pytest

from firmware_protocol import LinkConfig, MessageKind
from firmware_protocol.host.link_config import SERIAL_BITS_PER_BYTE, WORST_CASE_FRAME_BITS, positive_number
from firmware_protocol.mock import MockRobotFirmware
from firmware_protocol.wire.serial_frame import frame_wire_length


def test_defaults_drive_eight_robots_at_50_hz_within_half_the_bus():
    config = LinkConfig()
    assert config.robot_ids == tuple(range(1, 9)) and config.period_s == 0.02
    assert config.deadline_s == pytest.approx(0.016)
    assert 0 < config.bus_load <= 0.5


def test_unthrottled_default_deadline_is_5_ms_and_skips_the_bus_check():
    config = LinkConfig(period_s=None)
    assert config.deadline_s == 0.005 and config.bus_load == 0.0


def test_a_cycle_waits_at_most_twice_its_deadline_unless_told_and_never_less_than_the_deadline():
    assert LinkConfig().wait_limit_s == pytest.approx(0.032)
    assert LinkConfig(period_s=None, deadline_s=0.05).wait_limit_s == pytest.approx(0.1)
    assert LinkConfig(wait_limit_s=0.06).wait_limit_s == 0.06  # past the next slot: the schedule skips it
    with pytest.raises(ValueError, match=r"wait_limit_s = 0.061 s is longer than stale_after x period_s = 0.06 s"):
        LinkConfig(wait_limit_s=0.061)
    assert LinkConfig(wait_limit_s=0.1, stale_after=5).wait_limit_s == 0.1
    assert LinkConfig(period_s=None, deadline_s=0.05, wait_limit_s=0.05).wait_limit_s == 0.05  # no wait past it
    with pytest.raises(ValueError, match=r"LinkConfig.wait_limit_s = 0.01 s is shorter than deadline_s = 0.016 s"):
        LinkConfig(wait_limit_s=0.01)
    with pytest.raises(ValueError, match=r"LinkConfig.wait_limit_s must be a finite number > 0, got -1"):
        LinkConfig(wait_limit_s=-1)


def test_bus_load_counts_four_worst_case_frames_per_robot_and_heartbeats():
    config = LinkConfig(robot_ids=(1, 2), period_s=0.01, bitrate=1_000_000)
    expected = (4 * 2 * WORST_CASE_FRAME_BITS / 0.01 + 2 * WORST_CASE_FRAME_BITS / 0.1) / 1_000_000
    assert config.bus_load == pytest.approx(expected)


def test_a_rate_over_the_bus_budget_is_refused_with_the_numbers_and_the_lowest_period():
    lowest = LinkConfig().min_period_s
    with pytest.raises(ValueError) as excinfo:
        LinkConfig(period_s=0.005)
    text = str(excinfo.value)
    assert "5 ms" in text and "200 Hz" in text and "1000000 bit/s" in text and "max_bus_load = 50%" in text
    assert f"{lowest * 1e3:.3g} ms" in text
    assert math.isclose(LinkConfig(period_s=lowest * 1.0001).bus_load, 0.5, rel_tol=1e-3)


def test_serial_at_115200_baud_refuses_8_robots_at_50_hz_on_one_port_naming_the_numbers():
    with pytest.raises(ValueError) as excinfo:
        LinkConfig(period_s=0.02, serial_baudrate=115_200)
    text = str(excinfo.value)
    lowest = LinkConfig(period_s=None, serial_baudrate=115_200).min_period_s
    assert "20 ms" in text and "50 Hz" in text and "8 robots" in text and "115200 baud" in text
    assert "robots-to-host" in text and "max_bus_load = 50%" in text and f"{lowest * 1e3:.3g} ms" in text
    LinkConfig(period_s=lowest * 1.0001, serial_baudrate=115_200)
    with pytest.raises(ValueError, match="lowest allowed period"):
        LinkConfig(period_s=lowest * 0.999, serial_baudrate=115_200)


def test_serial_at_1_mbaud_accepts_50_hz_and_counts_the_largest_frames_each_way():
    config = LinkConfig(period_s=0.02, serial_baudrate=1_000_000, bitrate=125_000)  # bitrate unused on serial
    report, odometry = frame_wire_length(MessageKind.SENSOR_REPORT), frame_wire_length(MessageKind.ODOMETRY)
    heartbeat, command = frame_wire_length(MessageKind.HEARTBEAT), frame_wire_length(MessageKind.COMMAND)
    assert (report, odometry, heartbeat, command) == (25, 17, 17, 17)  # COBS byte and delimiter included
    to_host = (8 * (report + odometry) * SERIAL_BITS_PER_BYTE / 0.02 + 8 * heartbeat * SERIAL_BITS_PER_BYTE / 0.1)
    assert config.bus_load == pytest.approx(to_host / 1_000_000)
    assert config.cycle_bits == 8 * (report + odometry) * SERIAL_BITS_PER_BYTE
    to_robots = 8 * command * SERIAL_BITS_PER_BYTE / (0.5 * 1_000_000)
    assert config.min_period_s >= to_robots  # each direction within its own budget


def test_heartbeats_alone_over_the_budget_leave_no_allowed_period():
    with pytest.raises(ValueError, match="the heartbeats alone exceed it"):
        LinkConfig(serial_baudrate=9600)


def test_one_port_per_robot_carries_one_robots_traffic():
    per_robot = LinkConfig(period_s=0.02, serial_baudrate=115_200, serial_per_robot=True)
    one_robot = LinkConfig(robot_ids=(1,), period_s=0.02, serial_baudrate=115_200)
    assert per_robot.bus_load == pytest.approx(one_robot.bus_load) and per_robot.bus_load < 0.5
    with pytest.raises(ValueError, match="each robot's own serial port") as excinfo:
        LinkConfig(period_s=0.002, serial_baudrate=115_200, serial_per_robot=True)
    assert f"{one_robot.min_period_s * 1e3:.3g} ms" in str(excinfo.value)


def test_the_serial_fields_come_after_the_existing_fields():
    names = [item.name for item in dataclasses.fields(LinkConfig)]
    assert names == [
        "robot_ids", "period_s", "deadline_s", "stale_after", "offline_after_s", "hello_timeout_s", "bitrate",
        "max_bus_load", "heartbeat_s", "first_seq", "serial_baudrate", "serial_per_robot",
        "max_speed_mm_s", "ramp_mm_s_per_ms", "stop_timeout_s", "auth_key", "wait_limit_s",
    ]


def test_a_slower_bus_refuses_50_hz():
    with pytest.raises(ValueError, match="lowest allowed period"):
        LinkConfig(bitrate=125_000)


@pytest.mark.parametrize(
    ("field", "value"),
    [
        ("robot_ids", ()), ("robot_ids", (1, 1)), ("robot_ids", (0,)), ("robot_ids", (32,)),
        ("period_s", 0.0), ("period_s", float("nan")), ("deadline_s", -1.0), ("deadline_s", 0.5),
        ("stale_after", 0), ("offline_after_s", 0), ("hello_timeout_s", -2), ("bitrate", 0),
        ("max_bus_load", 1.5), ("first_seq", 65536), ("serial_baudrate", 0), ("serial_baudrate", 9600.0),
        ("serial_baudrate", True), ("serial_per_robot", 1),
    ],
)
def test_invalid_fields_are_named(field, value):
    with pytest.raises(ValueError, match=f"LinkConfig.{field}|period_s"):
        LinkConfig(**{field: value})


@pytest.mark.parametrize("value", [0, -1.0, float("nan"), float("inf"), True, "1", None])
def test_the_link_and_the_mock_robots_check_positive_settings_alike(value):
    with pytest.raises(ValueError, match=r"^LinkConfig\.heartbeat_s must be a finite number > 0, got "):
        LinkConfig(heartbeat_s=value)
    with pytest.raises(ValueError, match=r"^MockRobotFirmware\.heartbeat_s must be a finite number > 0, got "):
        MockRobotFirmware(1, heartbeat_s=value)
    with pytest.raises(ValueError, match=r"^owner\.name must"):
        positive_number("owner", "name", value)


def test_positive_number_returns_a_float():
    assert positive_number("owner", "name", 2) == 2.0 and type(positive_number("owner", "name", 2)) is float


def test_with_a_key_the_serial_budget_counts_signed_commands():
    plain = LinkConfig(serial_baudrate=115_200, serial_per_robot=True, period_s=0.05)
    signed = LinkConfig(serial_baudrate=115_200, serial_per_robot=True, period_s=0.05, auth_key=bytes(16))
    assert signed._traffic()[0].cycle_bits > plain._traffic()[0].cycle_bits


@pytest.mark.parametrize(("field", "value"), [("max_speed_mm_s", 0), ("max_speed_mm_s", 40000.0),
                                               ("ramp_mm_s_per_ms", -1), ("stop_timeout_s", float("nan"))])
def test_limits_are_checked_naming_the_field(field, value):
    with pytest.raises(ValueError, match=f"LinkConfig.{field}"):
        LinkConfig(**{field: value})
