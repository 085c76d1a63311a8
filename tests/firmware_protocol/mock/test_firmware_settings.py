"""The mock firmwares' one settings table (mock.settings): bounds, whole milliseconds, overrides, the wire check, unique ids."""

import numpy as np
import pytest

from firmware_protocol.errors import SettingError
from firmware_protocol.mock.settings import (
    SETTING_BOUNDS, FirmwareSettings, firmware_settings, milliseconds, robot_settings,
)
from firmware_protocol.wire.schema import PROTOCOL_VERSION, SCHEMA_HASH

KEY = bytes(range(1, 17))
INTEGERS = [name for name in SETTING_BOUNDS if not name.endswith("_s")]


def test_the_defaults_are_the_design_s():
    s = FirmwareSettings()
    assert (s.watchdog_s, s.heartbeat_s, s.odometry_every, s.status_every) == (0.1, 0.1, 1, 10)
    assert (s.max_speed_mm_s, s.ramp_mm_s_per_ms, s.poll_budget_ms, s.build_id) == (300, 20, 5, 0)
    assert (s.protocol_version, s.schema_hash, s.auth_key, s.require_auth) == (PROTOCOL_VERSION, SCHEMA_HASH, None, False)
    assert (s.watchdog_ms, s.heartbeat_ms) == (100, 100)


def test_settings_built_directly_name_the_class_in_their_errors():
    with pytest.raises(SettingError, match=r"^FirmwareSettings\.max_speed_mm_s must be an int in 1\.\.32767"):
        FirmwareSettings(max_speed_mm_s=0)


def test_seconds_become_whole_milliseconds_rounded_to_nearest():
    assert [milliseconds(s) for s in (0.0014, 0.0015, 0.0025, 0.1, 65.535)] == [1, 2, 3, 100, 65535]
    s = FirmwareSettings(watchdog_s=0.0506, heartbeat_s=0.0494)
    assert (s.watchdog_ms, s.heartbeat_ms) == (51, 49)


@pytest.mark.parametrize("name", INTEGERS)
def test_every_integer_setting_takes_both_its_bounds_and_refuses_one_beyond_either(name):
    low, high = SETTING_BOUNDS[name]
    assert getattr(FirmwareSettings(**{name: low}), name) == low
    assert getattr(FirmwareSettings(**{name: high}), name) == high
    for value in (low - 1, high + 1, float(low + 1), str(low + 1)):
        with pytest.raises(SettingError, match=rf"^Owner\.{name} must be an int in {low}\.\.{high}, got"):
            firmware_settings("Owner", **{name: value})


@pytest.mark.parametrize("name", ["watchdog_s", "heartbeat_s"])
def test_periods_take_1_ms_to_65_535_s_and_refuse_what_rounds_outside(name):
    assert getattr(FirmwareSettings(**{name: 0.001}), name) == 0.001
    assert getattr(FirmwareSettings(**{name: 65.535}), name) == 65.535
    assert getattr(FirmwareSettings(**{name: 0.0005}), name) == 0.0005  # rounds to 1 ms
    for value in (0.0004, 65.5356):
        with pytest.raises(SettingError, match=rf"^Owner\.{name} must be 0\.001\.\.65\.535 s"):
            firmware_settings("Owner", **{name: value})
    with pytest.raises(SettingError, match=rf"^Owner\.{name} must be a finite number > 0"):
        firmware_settings("Owner", **{name: 0})


def test_the_key_is_16_bytes_not_all_zeros_and_require_auth_needs_it():
    assert FirmwareSettings(auth_key=bytearray(KEY)).auth_key == KEY
    assert type(FirmwareSettings(auth_key=bytearray(KEY)).auth_key) is bytes
    for key in (KEY[:15], KEY + b"\x01", "0123456789abcdef"):
        with pytest.raises(SettingError, match=r"^Owner\.auth_key must be None or 16 bytes"):
            firmware_settings("Owner", auth_key=key)
    with pytest.raises(SettingError, match="all zeros is no key"):
        firmware_settings("Owner", auth_key=bytes(16))
    with pytest.raises(SettingError, match=r"^Owner\.require_auth needs an auth_key"):
        firmware_settings("Owner", require_auth=True)
    with pytest.raises(SettingError, match=r"^Owner\.require_auth must be a bool"):
        firmware_settings("Owner", auth_key=KEY, require_auth=1)
    assert FirmwareSettings(auth_key=KEY, require_auth=True).require_auth is True


def test_only_classic_can_refuses_require_auth_and_an_unknown_wire_is_refused():
    secure = FirmwareSettings(auth_key=KEY, require_auth=True)
    secure.check_wire("Owner", "can_fd")
    secure.check_wire("Owner", "serial")
    FirmwareSettings(auth_key=KEY).check_wire("Owner", "can")  # a key without require_auth is fine on classic CAN
    with pytest.raises(SettingError, match=r"^Owner: require_auth needs CAN FD or serial"):
        secure.check_wire("Owner", "can")
    with pytest.raises(SettingError, match=r"^Owner wire must be"):
        FirmwareSettings().check_wire("Owner", "ethernet")


def test_overrides_apply_over_given_settings_and_unknown_names_or_types_are_refused():
    base = FirmwareSettings(max_speed_mm_s=120, status_every=2)
    merged = firmware_settings("Owner", base, status_every=5)
    assert (merged.max_speed_mm_s, merged.status_every, merged.ramp_mm_s_per_ms) == (120, 5, 20)
    assert base.status_every == 2 and firmware_settings("Owner") == FirmwareSettings()
    with pytest.raises(SettingError, match=r"^Owner has no setting bogus, speed;"):
        firmware_settings("Owner", speed=1, bogus=2)
    with pytest.raises(SettingError, match=r"^Owner\.settings must be FirmwareSettings or None, got dict"):
        firmware_settings("Owner", {"max_speed_mm_s": 1})


def test_robot_settings_draw_distinct_unique_ids_keep_given_ones_and_set_schema_hashes_per_robot():
    settings = FirmwareSettings(build_id=3)
    out = robot_settings(settings, (1, 2, 5), np.random.SeedSequence(9), {2: 0xFFFFFFFF}, {5: 0x1234})
    again = robot_settings(settings, (1, 2, 5), np.random.SeedSequence(9), {2: 0xFFFFFFFF}, {5: 0x1234})
    assert out == again and set(out) == {1, 2, 5}
    assert out[2][1] == 0xFFFFFFFF and len({unique for _, unique in out.values()}) == 3
    assert out[1][0] is settings and out[2][0] is settings
    assert out[5][0].schema_hash == 0x1234 and out[5][0].build_id == 3
    drawn = robot_settings(settings, tuple(range(1, 31)), np.random.SeedSequence(1), None, None)
    assert len({unique for _, unique in drawn.values()}) == 30
    assert all(0 <= unique < 1 << 32 for _, unique in drawn.values())
    # A table may name every robot, and 0 is a unique id like any other.
    every = robot_settings(settings, (1, 2), np.random.SeedSequence(9), {1: 0, 2: 5}, {1: 7, 2: 8})
    assert [every[r][1] for r in (1, 2)] == [0, 5] and [every[r][0].schema_hash for r in (1, 2)] == [7, 8]


@pytest.mark.parametrize("uniques, hashes, match", [
    ({7: 1}, None, r"MockColony\.unique_ids names robots \[7\] not in"),
    (None, {7: 1}, r"MockColony\.schema_hashes names robots \[7\] not in"),
    ({1: -1}, None, r"MockColony\.unique_ids\[1\] must be an int in 0\.\.2\*\*32-1"),
    ({1: 1 << 32}, None, r"MockColony\.unique_ids\[1\] must be"),
    ({1: 1.0}, None, r"MockColony\.unique_ids\[1\] must be"),
    (None, {1: 1 << 16}, r"MockColony\.schema_hashes\[1\]\.schema_hash must be an int"),
])
def test_robot_settings_refuse_robots_not_in_the_colony_and_bad_values(uniques, hashes, match):
    with pytest.raises(SettingError, match=match):
        robot_settings(FirmwareSettings(), (1, 2), np.random.SeedSequence(0), uniques, hashes)
