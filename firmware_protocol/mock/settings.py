"""A mock robot's firmware settings: one table of names, bounds and defaults that both firmwares use.

The C firmware keeps most of them in its config struct (``colony_fw_config_t``) in whole
milliseconds and 16-bit fields, so the bounds here are the C firmware's: a setting the Python
firmware takes, the C one takes too, and the other way round. :class:`FirmwareSettings` is the
checked value object; :func:`firmware_settings` builds one with errors naming the caller.

=====================  ==========================  ===========  =============================
setting                bounds                      default      meaning
=====================  ==========================  ===========  =============================
watchdog_s             0.001..65.535 s, whole ms   0.1          command watchdog
heartbeat_s            0.001..65.535 s, whole ms   0.1          heartbeat period
odometry_every         1..65535                    1            an Odometry every n commands
status_every           1..255                      10           Status/Identity/counters every n heartbeats
max_speed_mm_s         1..32767                    300          wheel speed limit, mm/s
ramp_mm_s_per_ms       1..32767                    20           largest change per ms, mm/s
poll_budget_ms         1..65535                    5            a poll longer than this is not kicked
build_id               0..2**24-1                  0            the firmware build (Identity)
protocol_version       0..255                      3            what its heartbeats claim
schema_hash            0..65535                    SCHEMA_HASH  what its heartbeats claim
auth_key               None or 16 bytes, not 0s    None         the key of SecureCommand/SecureRelease
require_auth           bool                        False        ignore unauthenticated commands
=====================  ==========================  ===========  =============================
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields, replace
from collections.abc import Mapping
from typing import Any

import numpy as np

from firmware_protocol.errors import SettingError
from firmware_protocol.host.link_config import positive_number
from firmware_protocol.wire.auth import KEY_BYTES
from firmware_protocol.wire.schema import PROTOCOL_VERSION, SCHEMA_HASH

__all__ = ["FirmwareSettings", "SETTING_BOUNDS", "firmware_settings", "milliseconds"]

SETTING_BOUNDS: dict[str, tuple[int, int]] = {
    "watchdog_s": (1, 0xFFFF),  # ms
    "heartbeat_s": (1, 0xFFFF),  # ms
    "odometry_every": (1, 0xFFFF),
    "status_every": (1, 0xFF),
    "max_speed_mm_s": (1, 0x7FFF),
    "ramp_mm_s_per_ms": (1, 0x7FFF),
    "poll_budget_ms": (1, 0xFFFF),
    "build_id": (0, (1 << 24) - 1),
    "protocol_version": (0, 0xFF),
    "schema_hash": (0, 0xFFFF),
}
"""Inclusive bounds of every numeric setting; the ``_SECONDS`` ones in whole milliseconds."""
_SECONDS = frozenset({"watchdog_s", "heartbeat_s"})


def milliseconds(seconds: float) -> int:
    """Seconds as the firmware's whole milliseconds (rounded to nearest)."""
    return int(math.floor(seconds * 1000.0 + 0.5))


def _check(owner: str, name: str, value: Any) -> Any:
    low, high = SETTING_BOUNDS[name]
    if name in _SECONDS:
        seconds = positive_number(owner, name, value)
        if not low <= milliseconds(seconds) <= high:
            raise SettingError(
                f"{owner}.{name} must be {low / 1000:g}..{high / 1000:g} s (the firmware counts whole ms), got {value!r}"
            )
        return seconds
    if type(value) is not int or not low <= value <= high:
        raise SettingError(f"{owner}.{name} must be an int in {low}..{high}, got {value!r}")
    return value


@dataclass(frozen=True, slots=True)
class FirmwareSettings:
    """What a robot's firmware is built with; every robot of a mock colony shares one."""

    watchdog_s: float = 0.1
    heartbeat_s: float = 0.1
    odometry_every: int = 1
    status_every: int = 10
    max_speed_mm_s: int = 300
    ramp_mm_s_per_ms: int = 20
    poll_budget_ms: int = 5
    build_id: int = 0
    protocol_version: int = PROTOCOL_VERSION
    schema_hash: int = SCHEMA_HASH
    auth_key: bytes | None = None
    require_auth: bool = False

    def __post_init__(self) -> None:
        _validate(self, "FirmwareSettings")

    @property
    def watchdog_ms(self) -> int:
        return milliseconds(self.watchdog_s)

    @property
    def heartbeat_ms(self) -> int:
        return milliseconds(self.heartbeat_s)

    def check_wire(self, owner: str, wire: str) -> None:
        """Refuse what ``wire`` ("can", "can_fd", "serial") cannot carry: authentication on classic CAN."""
        if wire not in ("can", "can_fd", "serial"):
            raise SettingError(f"{owner} wire must be 'can', 'can_fd' or 'serial', got {wire!r}")
        if self.require_auth and wire == "can":
            raise SettingError(
                f"{owner}: require_auth needs CAN FD or serial (SecureCommand is 16 bytes; classic CAN carries 8)"
            )


def _validate(settings: FirmwareSettings, owner: str) -> None:
    for name in SETTING_BOUNDS:
        object.__setattr__(settings, name, _check(owner, name, getattr(settings, name)))
    key = settings.auth_key
    if key is not None:
        if not isinstance(key, (bytes, bytearray)) or len(key) != KEY_BYTES:
            raise SettingError(f"{owner}.auth_key must be None or {KEY_BYTES} bytes, got {key!r:.40}")
        if not any(key):
            raise SettingError(f"{owner}.auth_key of all zeros is no key (the C firmware's default); pass None")
        object.__setattr__(settings, "auth_key", bytes(key))
    if type(settings.require_auth) is not bool:
        raise SettingError(f"{owner}.require_auth must be a bool, got {settings.require_auth!r}")
    if settings.require_auth and key is None:
        raise SettingError(f"{owner}.require_auth needs an auth_key ({KEY_BYTES} bytes)")


_NAMES = frozenset(item.name for item in fields(FirmwareSettings))


def firmware_settings(owner: str, settings: FirmwareSettings | None = None, **overrides: Any) -> FirmwareSettings:
    """Return ``settings`` (default: the defaults) with ``overrides``, checked with errors naming ``owner``."""
    unknown = sorted(set(overrides) - _NAMES)
    if unknown:
        raise SettingError(f"{owner} has no setting {', '.join(unknown)}; the settings are {sorted(_NAMES)}")
    if settings is not None and not isinstance(settings, FirmwareSettings):
        raise SettingError(f"{owner}.settings must be FirmwareSettings or None, got {type(settings).__name__}")
    values = {item.name: getattr(settings, item.name) if settings is not None else item.default
              for item in fields(FirmwareSettings)}
    values.update(overrides)
    probe = FirmwareSettings.__new__(FirmwareSettings)
    for name, value in values.items():
        object.__setattr__(probe, name, value)
    _validate(probe, owner)  # errors name the caller
    return replace(probe)


def robot_settings(
    settings: FirmwareSettings,
    robot_ids: tuple[int, ...],
    seed: np.random.SeedSequence,
    unique_ids: Mapping[int, int] | None,
    schema_hashes: Mapping[int, int] | None,
) -> dict[int, tuple[FirmwareSettings, int]]:
    """Each robot's settings (its schema hash) and unique id; unique ids not given are distinct draws from ``seed``."""
    uniques, hashes = dict(unique_ids or {}), dict(schema_hashes or {})
    for name, table in (("schema_hashes", hashes), ("unique_ids", uniques)):
        if not set(table) <= set(robot_ids):
            raise SettingError(f"MockColony.{name} names robots {sorted(set(table) - set(robot_ids))} not in {robot_ids}")
    for robot, unique in uniques.items():
        if type(unique) is not int or not 0 <= unique < 1 << 32:
            raise SettingError(f"MockColony.unique_ids[{robot}] must be an int in 0..2**32-1, got {unique!r}")
    drawn = np.random.default_rng(seed).choice(1 << 32, size=len(robot_ids), replace=False)
    return {
        robot: (
            firmware_settings(f"MockColony.schema_hashes[{robot}]", settings, schema_hash=hashes[robot])
            if robot in hashes else settings,
            uniques.get(robot, int(drawn[row])),
        )
        for row, robot in enumerate(robot_ids)
    }
