"""What a robot says of itself beside its heartbeat: its safety state, its counters and who it is.

Counters count since the robot's boot and wrap at their width (``Status.watchdog_trips`` modulo
16, ``ReceiveCounters.frames`` modulo 65536, ...); the host adds up the differences between two
reports of one boot (:mod:`firmware_protocol.host.robot_diagnostics`).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

from firmware_protocol.wire.field_checks import check_robot_id, checked_count, checked_member
from firmware_protocol.wire.value_object import ValueObject, store
from firmware_protocol.wire.vocabulary import LatchReason, MessageKind

__all__ = ["Status", "ReceiveCounters", "SafetyCounters", "Identity", "COUNTER_BITS"]


def _check_counts(message: ValueObject, bits: dict[str, int]) -> None:
    owner = type(message).__name__
    check_robot_id(owner, getattr(message, "robot_id"))
    for name, width in bits.items():
        checked_count(owner, name, getattr(message, name), width)


_STATUS_BITS = {"boot_id": 16, "session": 16, "watchdog_trips": 4, "unknown_stops": 8, "bus_off_count": 8}
_RECEIVE_BITS = {"frames": 16, "crc_failures": 16, "length_failures": 16, "overruns": 16}
_SAFETY_BITS = {"speed_clamps": 16, "ramp_clamps": 16, "stale_commands": 16, "stale_releases": 8, "unauthenticated": 8}
_IDENTITY_BITS = {"unique_id": 32, "build_id": 24, "protocol_version": 8}
COUNTER_BITS = {**{k: v for k, v in _STATUS_BITS.items() if k not in ("boot_id", "session")}, **_RECEIVE_BITS, **_SAFETY_BITS}
"""Width in bits of every counter a robot reports, by field name: each wraps modulo 2**bits."""


@dataclass(frozen=True, slots=True, eq=False)
class Status(ValueObject):
    """A robot's safety state: the boot id and session a Release must carry, and why it is latched."""

    kind: ClassVar[MessageKind] = MessageKind.STATUS
    robot_id: int
    boot_id: int
    session: int
    latch_reason: LatchReason = LatchReason.NONE
    watchdog_trips: int = 0
    unknown_stops: int = 0
    bus_off_count: int = 0

    def __post_init__(self) -> None:
        _check_counts(self, _STATUS_BITS)
        store(self, latch_reason=checked_member("Status", "latch_reason", self.latch_reason, LatchReason))

    @property
    def latched(self) -> bool:
        """True when the robot says it is latched (wheels held at zero until a fresh Release)."""
        return self.latch_reason is not LatchReason.NONE

    def _values(self) -> tuple:
        return (self.boot_id, self.session, self.latch_reason, self.watchdog_trips, self.unknown_stops, self.bus_off_count)

    @classmethod
    def _from_values(cls, robot_id: int, values: tuple) -> Status:
        return cls(robot_id, *values)


@dataclass(frozen=True, slots=True, eq=False)
class ReceiveCounters(ValueObject):
    """What a robot received and refused since boot, each modulo 65536."""

    kind: ClassVar[MessageKind] = MessageKind.RECEIVE_COUNTERS
    robot_id: int
    frames: int = 0
    crc_failures: int = 0
    length_failures: int = 0
    overruns: int = 0

    def __post_init__(self) -> None:
        _check_counts(self, _RECEIVE_BITS)

    def _values(self) -> tuple:
        return (self.frames, self.crc_failures, self.length_failures, self.overruns)

    @classmethod
    def _from_values(cls, robot_id: int, values: tuple) -> ReceiveCounters:
        return cls(robot_id, *values)


@dataclass(frozen=True, slots=True, eq=False)
class SafetyCounters(ValueObject):
    """What a robot's limits and freshness rules cut or refused since boot."""

    kind: ClassVar[MessageKind] = MessageKind.SAFETY_COUNTERS
    robot_id: int
    speed_clamps: int = 0
    ramp_clamps: int = 0
    stale_commands: int = 0
    stale_releases: int = 0
    unauthenticated: int = 0

    def __post_init__(self) -> None:
        _check_counts(self, _SAFETY_BITS)

    def _values(self) -> tuple:
        return (self.speed_clamps, self.ramp_clamps, self.stale_commands, self.stale_releases, self.unauthenticated)

    @classmethod
    def _from_values(cls, robot_id: int, values: tuple) -> SafetyCounters:
        return cls(robot_id, *values)


@dataclass(frozen=True, slots=True, eq=False)
class Identity(ValueObject):
    """Who answers on a robot id: its hardware's unique id, its firmware build and protocol version."""

    kind: ClassVar[MessageKind] = MessageKind.IDENTITY
    robot_id: int
    unique_id: int
    build_id: int = 0
    protocol_version: int = 0

    def __post_init__(self) -> None:
        _check_counts(self, _IDENTITY_BITS)

    def _values(self) -> tuple:
        return (self.unique_id, self.build_id, self.protocol_version)

    @classmethod
    def _from_values(cls, robot_id: int, values: tuple) -> Identity:
        return cls(robot_id, *values)
