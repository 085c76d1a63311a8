"""LinkConfig: defaults, validation naming the field, and the bus-load refusal."""

import math

import pytest

from firmware_protocol import LinkConfig
from firmware_protocol.link_config import WORST_CASE_FRAME_BITS


def test_defaults_drive_eight_robots_at_50_hz_within_half_the_bus():
    config = LinkConfig()
    assert config.robot_ids == tuple(range(1, 9)) and config.period_s == 0.02
    assert config.deadline_s == pytest.approx(0.016)
    assert 0 < config.bus_load <= 0.5


def test_unthrottled_default_deadline_is_5_ms_and_skips_the_bus_check():
    config = LinkConfig(period_s=None)
    assert config.deadline_s == 0.005 and config.bus_load == 0.0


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


def test_a_slower_bus_refuses_50_hz():
    with pytest.raises(ValueError, match="lowest allowed period"):
        LinkConfig(bitrate=125_000)


@pytest.mark.parametrize(
    ("field", "value"),
    [
        ("robot_ids", ()), ("robot_ids", (1, 1)), ("robot_ids", (0,)), ("robot_ids", (32,)),
        ("period_s", 0.0), ("period_s", float("nan")), ("deadline_s", -1.0), ("deadline_s", 0.5),
        ("stale_after", 0), ("offline_after_s", 0), ("hello_timeout_s", -2), ("bitrate", 0),
        ("max_bus_load", 1.5), ("first_seq", 65536),
    ],
)
def test_invalid_fields_are_named(field, value):
    with pytest.raises(ValueError, match=f"LinkConfig.{field}|period_s"):
        LinkConfig(**{field: value})
