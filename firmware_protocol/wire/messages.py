"""The messages of the protocol as frozen value objects that validate themselves.

Vectors are read-only numpy arrays in physical units, as the simulator uses them:
``speed_mm_s`` (2,) float32 mm/s (left, right), ``range_mm`` (7,) float32 mm (sensor 0 looks
right-forward, sensor 6 left-forward), ``travel_mm`` (2,) float64 mm (left, right).

A range flagged in ``no_echo`` (nothing within range) reads ``RANGE_MAX_MM``; one flagged in
``blocked`` (sensor covered or saturated) reads 0.0. Bit ``i`` of a mask is range ``i``. The
constructor writes those values into ``range_mm``, so equal messages have equal arrays.
Constructors raise :class:`EncodeError` naming the field, the rule and the value.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar, Union

import numpy as np
import numpy.typing as npt

from firmware_protocol.errors import EncodeError, VersionMismatchError
from firmware_protocol.wire.field_checks import (
    check_robot_id,
    checked_count,
    checked_masks,
    checked_member,
    checked_ranges,
    checked_vector,
    frozen,
)
from firmware_protocol.wire.robot_status import Identity, ReceiveCounters, SafetyCounters, Status
from firmware_protocol.wire.host_messages import Command, EmergencyStop, Release, SecureCommand, SecureRelease
from firmware_protocol.wire.value_object import ValueObject as _ValueObject, store as _set, trusted as _trusted
from firmware_protocol.wire.schema import PROTOCOL_VERSION, RANGE_COUNT, RANGE_MAX_MM, SCHEMA_HASH
from firmware_protocol.wire.vocabulary import (
    HealthFlags,
    MessageKind,
    RangeSentinel,
    RobotState,
    SensorStatus,
)

__all__ = [
    "EmergencyStop",
    "Command",
    "Release",
    "SecureCommand",
    "SecureRelease",
    "Status",
    "ReceiveCounters",
    "SafetyCounters",
    "Identity",
    "SensorLow",
    "SensorHigh",
    "SensorReport",
    "Odometry",
    "Heartbeat",
    "Message",
    "message_type",
    "NO_ECHO_RANGE_MM",
    "BLOCKED_RANGE_MM",
    "SENTINEL_READING_MM",
    "RANGE_BITS",
]

NO_ECHO_RANGE_MM = float(RANGE_MAX_MM)
"""What a range flagged NO_ECHO reads: nothing closer than the longest distance the wire carries."""
BLOCKED_RANGE_MM = 0.0
"""What a range flagged BLOCKED reads."""
SENTINEL_READING_MM = {RangeSentinel.NO_ECHO: NO_ECHO_RANGE_MM, RangeSentinel.BLOCKED: BLOCKED_RANGE_MM}
"""What each sentinel code reads in ``range_mm``; the C decoder's conversions return the same."""
RANGE_BITS = 1 << np.arange(RANGE_COUNT)
"""(7,) int64 read-only, ``RANGE_BITS[i]`` is range ``i``'s bit in a ``no_echo`` or ``blocked`` mask."""
RANGE_BITS.flags.writeable = False
_LOW_COUNT = 4


def _flagged_ranges(values: tuple[float, ...], no_echo: int, blocked: int) -> tuple[float, ...]:
    return tuple(
        NO_ECHO_RANGE_MM if no_echo >> i & 1 else BLOCKED_RANGE_MM if blocked >> i & 1 else float(v)
        for i, v in enumerate(values)
    )


def _range_values(range_mm: tuple[float, ...] | np.ndarray, no_echo: int, blocked: int) -> tuple:
    return tuple(
        RangeSentinel.NO_ECHO if no_echo >> i & 1 else RangeSentinel.BLOCKED if blocked >> i & 1 else float(v)
        for i, v in enumerate(range_mm)
    )


def _split_range_values(values: tuple) -> tuple[tuple[float, ...], int, int]:
    if RangeSentinel.NO_ECHO not in values and RangeSentinel.BLOCKED not in values:
        return values, 0, 0
    ranges, no_echo, blocked = [], 0, 0
    for i, value in enumerate(values):
        if value is RangeSentinel.NO_ECHO:
            ranges.append(NO_ECHO_RANGE_MM)
            no_echo |= 1 << i
        elif value is RangeSentinel.BLOCKED:
            ranges.append(BLOCKED_RANGE_MM)
            blocked |= 1 << i
        else:
            ranges.append(value)
    return tuple(ranges), no_echo, blocked


@dataclass(frozen=True, slots=True, eq=False)
class SensorLow(_ValueObject):
    """First half of a classic-CAN sensor report: ``range_mm`` 4 floats in mm, ranges 0 to 3."""

    kind: ClassVar[MessageKind] = MessageKind.SENSOR_LOW
    robot_id: int
    seq: int
    range_mm: tuple[float, ...]
    no_echo: int = 0
    blocked: int = 0

    def __post_init__(self) -> None:
        check_robot_id("SensorLow", self.robot_id)
        checked_count("SensorLow", "seq", self.seq, 16)
        no_echo, blocked = checked_masks("SensorLow", self.no_echo, self.blocked, _LOW_COUNT)
        ranges = checked_ranges("SensorLow", self.range_mm, _LOW_COUNT)
        _set(self, range_mm=_flagged_ranges(ranges, no_echo, blocked) if no_echo or blocked else ranges)

    def _values(self) -> tuple:
        return (self.seq, *_range_values(self.range_mm, self.no_echo, self.blocked))

    @classmethod
    def _from_values(cls, robot_id: int, values: tuple) -> SensorLow:
        ranges, no_echo, blocked = _split_range_values(values[1:])
        return _trusted(cls, robot_id, values[0], ranges, no_echo, blocked)


@dataclass(frozen=True, slots=True, eq=False)
class SensorHigh(_ValueObject):
    """Second half of a classic-CAN sensor report: ranges 4 to 6 (bit 0 of a mask is range 4) and status."""

    kind: ClassVar[MessageKind] = MessageKind.SENSOR_HIGH
    robot_id: int
    seq: int
    range_mm: tuple[float, ...]
    status: SensorStatus = SensorStatus(0)
    no_echo: int = 0
    blocked: int = 0

    def __post_init__(self) -> None:
        check_robot_id("SensorHigh", self.robot_id)
        checked_count("SensorHigh", "seq", self.seq, 16)
        no_echo, blocked = checked_masks("SensorHigh", self.no_echo, self.blocked, RANGE_COUNT - _LOW_COUNT)
        ranges = checked_ranges("SensorHigh", self.range_mm, RANGE_COUNT - _LOW_COUNT)
        _set(
            self, range_mm=_flagged_ranges(ranges, no_echo, blocked) if no_echo or blocked else ranges,
            status=checked_member("SensorHigh", "status", self.status, SensorStatus),
        )

    def _values(self) -> tuple:
        return (self.seq, *_range_values(self.range_mm, self.no_echo, self.blocked), self.status)

    @classmethod
    def _from_values(cls, robot_id: int, values: tuple) -> SensorHigh:
        ranges, no_echo, blocked = _split_range_values(values[1:-1])
        return _trusted(cls, robot_id, values[0], ranges, values[-1], no_echo, blocked)


@dataclass(frozen=True, slots=True, eq=False, init=False)
class SensorReport(_ValueObject):
    """Sensor vector of one robot and one cycle: ``range_mm`` (7,) float32 mm, ``status`` flags."""

    kind: ClassVar[MessageKind] = MessageKind.SENSOR_REPORT
    robot_id: int
    seq: int
    range_mm: npt.NDArray[np.float32]
    status: SensorStatus
    no_echo: int
    blocked: int

    def __init__(
        self,
        robot_id: int,
        seq: int,
        range_mm: npt.ArrayLike,
        status: SensorStatus = SensorStatus(0),
        no_echo: int = 0,
        blocked: int = 0,
    ):
        check_robot_id("SensorReport", robot_id)
        no_echo, blocked = checked_masks("SensorReport", no_echo, blocked, RANGE_COUNT)
        ranges = checked_vector("SensorReport", "range_mm", range_mm, RANGE_COUNT, np.float32)
        if no_echo or blocked:
            ranges = frozen(_flagged_ranges(tuple(ranges.tolist()), no_echo, blocked), np.float32)
        _set(
            self, robot_id=robot_id, seq=checked_count("SensorReport", "seq", seq, 16), range_mm=ranges,
            status=checked_member("SensorReport", "status", status, SensorStatus), no_echo=no_echo, blocked=blocked,
        )

    @property
    def is_distance(self) -> npt.NDArray[np.bool_]:
        """(7,) bool: True where ``range_mm`` is a measured distance, False where a sentinel stands."""
        flagged = self.no_echo | self.blocked
        return np.array([not flagged >> i & 1 for i in range(RANGE_COUNT)])

    def halves(self) -> tuple[SensorLow, SensorHigh]:
        """Return the two classic-CAN frames' messages that carry this report."""
        ranges = tuple(self.range_mm.tolist())
        low_mask = (1 << _LOW_COUNT) - 1
        return (
            SensorLow(self.robot_id, self.seq, ranges[:_LOW_COUNT], self.no_echo & low_mask, self.blocked & low_mask),
            SensorHigh(
                self.robot_id, self.seq, ranges[_LOW_COUNT:], self.status,
                self.no_echo >> _LOW_COUNT, self.blocked >> _LOW_COUNT,
            ),
        )

    @classmethod
    def from_halves(cls, low: SensorLow, high: SensorHigh) -> SensorReport:
        """Join the two halves of one robot's cycle; raises :class:`EncodeError` if they differ in robot or seq."""
        if (low.robot_id, low.seq) != (high.robot_id, high.seq):
            raise EncodeError(
                f"sensor halves of robot {low.robot_id} seq {low.seq} and robot {high.robot_id} seq {high.seq} "
                "belong to different reports"
            )
        # Both halves validated themselves; their union is valid by construction.
        return _trusted(
            cls, low.robot_id, low.seq, frozen(low.range_mm + high.range_mm, np.float32), high.status,
            low.no_echo | high.no_echo << _LOW_COUNT, low.blocked | high.blocked << _LOW_COUNT,
        )

    def _values(self) -> tuple:
        return (self.seq, *_range_values(self.range_mm.tolist(), self.no_echo, self.blocked), self.status)

    @classmethod
    def _from_values(cls, robot_id: int, values: tuple) -> SensorReport:
        ranges, no_echo, blocked = _split_range_values(values[1:-1])
        return _trusted(cls, robot_id, values[0], frozen(ranges, np.float32), values[-1], no_echo, blocked)


@dataclass(frozen=True, slots=True, eq=False, init=False)
class Odometry(_ValueObject):
    """Net wheel travel since boot: ``travel_mm`` (2,) float64 mm, left then right, forward positive.

    ``seq`` is the sequence number of the command it answers, so a host can tell an older
    odometry that arrives late from a newer one.
    """

    kind: ClassVar[MessageKind] = MessageKind.ODOMETRY
    robot_id: int
    seq: int
    travel_mm: npt.NDArray[np.float64]

    def __init__(self, robot_id: int, seq: int, travel_mm: npt.ArrayLike):
        check_robot_id("Odometry", robot_id)
        _set(
            self, robot_id=robot_id, seq=checked_count("Odometry", "seq", seq, 16),
            travel_mm=checked_vector("Odometry", "travel_mm", travel_mm, 2, np.float64),
        )

    def _values(self) -> tuple:
        return (self.seq, *self.travel_mm.tolist())

    @classmethod
    def _from_values(cls, robot_id: int, values: tuple) -> Odometry:
        return cls(robot_id, values[0], values[1:])


@dataclass(frozen=True, slots=True, eq=False)
class Heartbeat(_ValueObject):
    """Boot-up and periodic health of one robot; the first after a reset has state BOOT."""

    kind: ClassVar[MessageKind] = MessageKind.HEARTBEAT
    robot_id: int
    state: RobotState
    errors: HealthFlags = HealthFlags(0)
    last_command_seq: int = 0
    boot_id: int = 0
    protocol_version: int = PROTOCOL_VERSION
    schema_hash: int = SCHEMA_HASH

    def __post_init__(self) -> None:
        check_robot_id("Heartbeat", self.robot_id)
        _set(
            self, state=checked_member("Heartbeat", "state", self.state, RobotState),
            errors=checked_member("Heartbeat", "errors", self.errors, HealthFlags),
        )
        checked_count("Heartbeat", "last_command_seq", self.last_command_seq, 16)
        checked_count("Heartbeat", "boot_id", self.boot_id, 16)
        checked_count("Heartbeat", "protocol_version", self.protocol_version, 8)
        checked_count("Heartbeat", "schema_hash", self.schema_hash, 16)

    @property
    def compatible(self) -> bool:
        """True when the robot speaks this host's protocol version and schema."""
        return self.protocol_version == PROTOCOL_VERSION and self.schema_hash == SCHEMA_HASH

    def check_compatible(self) -> None:
        """Raise :class:`VersionMismatchError` unless the robot's version and schema hash are this host's."""
        if self.protocol_version != PROTOCOL_VERSION:
            raise VersionMismatchError(
                f"robot {self.robot_id} speaks protocol version {self.protocol_version}, this host "
                f"{PROTOCOL_VERSION}; flash firmware built from this firmware_protocol",
                expected=PROTOCOL_VERSION, actual=self.protocol_version,
            )
        if self.schema_hash != SCHEMA_HASH:
            raise VersionMismatchError(
                f"robot {self.robot_id} has schema hash {self.schema_hash:#06x}, this host {SCHEMA_HASH:#06x}; "
                "regenerate the firmware's C sources with `python -m firmware_protocol.generate` and reflash",
                expected=SCHEMA_HASH, actual=self.schema_hash,
            )

    def _values(self) -> tuple:
        return (self.protocol_version, self.schema_hash, self.boot_id, self.last_command_seq, self.state, self.errors)

    @classmethod
    def _from_values(cls, robot_id: int, values: tuple) -> Heartbeat:
        version, schema_hash, boot_id, last_seq, state, errors = values
        return cls(robot_id, state, errors, last_seq, boot_id, version, schema_hash)

Message = Union[
    EmergencyStop, Command, SensorLow, SensorHigh, SensorReport, Odometry, Heartbeat, Release, Status,
    ReceiveCounters, SafetyCounters, Identity, SecureCommand, SecureRelease,
]
"""Any message of the protocol."""

_TYPES: tuple[type[Message], ...] = (
    EmergencyStop, Command, SensorLow, SensorHigh, SensorReport, Odometry, Heartbeat, Release, Status,
    ReceiveCounters, SafetyCounters, Identity, SecureCommand, SecureRelease,
)

def message_type(kind: MessageKind) -> type[Message]:
    """Return the class of messages of ``kind``."""
    return _TYPES[kind]


for _index, _type in enumerate(_TYPES):
    if _type.kind != _index:
        raise RuntimeError(f"message classes must be ordered by kind; {_type.__name__} sits at {_index}")
