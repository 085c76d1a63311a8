"""The one definition of the wire format: every message, field, wire type, scale, offset and unit.

Everything else is produced from this table: the Python codec, ``colony.dbc``, the C header and
source under ``c/``, and ``docs/protocol.md``. Fields are packed little-endian (Intel order) in
the order listed, from bit 0 of byte 0; a CAN payload and a serial payload of the same kind are
the same bytes. The schema hash is the CRC-16 of :func:`canonical_definition`.

CAN identifiers are 11 bits, ``kind << 5 | robot_id``: robot ids 1..31 (0 is the broadcast
address, used only by the emergency stop), so the emergency stop is identifier 0x000 and wins
arbitration over everything else.

A CHECKSUM field (the Command's last byte) is the CRC-8/AUTOSAR of the 11-bit identifier (two
bytes, little-endian) and the payload bytes before it: the frame that moves the motors carries a
check of its own beside the bus's CRC, covering which robot it is for (docs/protocol.md, "Wire margins").
"""

from __future__ import annotations

import dataclasses
import enum
from collections.abc import Iterable
from dataclasses import dataclass, field as dataclass_field

from firmware_protocol.wire.crc import crc16
from firmware_protocol.errors import EncodeError
from firmware_protocol.wire.vocabulary import (
    CommandFlags,
    Direction,
    HealthFlags,
    LatchReason,
    MessageKind,
    RangeSentinel,
    RobotState,
    SensorStatus,
)

__all__ = [
    "PROTOCOL_VERSION",
    "SCHEMA_HASH",
    "ROBOT_ID_BITS",
    "MAX_ROBOT_ID",
    "BROADCAST_ID",
    "ALL_ROBOT_IDS",
    "COLONY_ROBOT_IDS",
    "is_robot_id",
    "checked_robot_ids",
    "RANGE_COUNT",
    "RANGE_MAX_MM",
    "FD_LENGTHS",
    "Role",
    "WireType",
    "Field",
    "MessageLayout",
    "LAYOUTS",
    "layout",
    "can_id",
    "split_can_id",
    "canonical_definition",
    "checksum_input",
]

PROTOCOL_VERSION = 3
"""Bumped on every incompatible change; travels in every heartbeat and serial frame header."""
ROBOT_ID_BITS = 5
MAX_ROBOT_ID = (1 << ROBOT_ID_BITS) - 1
BROADCAST_ID = 0
ALL_ROBOT_IDS = tuple(range(1, MAX_ROBOT_ID + 1))
"""Every robot id the protocol allows, 1..31; ``colony.dbc`` has frames for each."""
COLONY_ROBOT_IDS = tuple(range(1, 9))
"""Robot ids of the default colony of 8; decoders ignore and count the others."""


def is_robot_id(value: object) -> bool:
    """Return True for a robot's id: an int in 1..MAX_ROBOT_ID (not a bool, not the broadcast 0)."""
    return type(value) is int and 1 <= value <= MAX_ROBOT_ID


def checked_robot_ids(robot_ids: Iterable[int]) -> frozenset[int]:
    """Return a colony's robot ids as a frozenset, each checked with :func:`is_robot_id`.

    Raises:
        EncodeError: some ids are not robot ids; the message lists them.
    """
    ids = frozenset(robot_ids)
    bad = sorted((i for i in ids if not is_robot_id(i)), key=repr)
    if bad:
        raise EncodeError(f"robot ids must be ints in 1..{MAX_ROBOT_ID}, got {bad}")
    return ids
RANGE_COUNT = 7
RANGE_MAX_MM = 4093
"""Largest range that is a distance; codes 4094 and 4095 are :class:`RangeSentinel` values."""
FD_LENGTHS = (0, 1, 2, 3, 4, 5, 6, 7, 8, 12, 16, 20, 24, 32, 48, 64)
"""Payload lengths a CAN FD frame can carry."""


class Role(enum.Enum):
    """How a field's integer relates to the value a program sees."""

    PHYSICAL = "physical"
    """A float in ``unit``: code = round((value - offset) / scale); out-of-range values follow the policy."""
    COUNT = "count"
    """An exact unsigned integer (sequence number, id, version, hash); never scaled or saturated."""
    ENUM = "enum"
    """A member of ``choices`` (an IntEnum); other codes fail to decode."""
    FLAGS = "flags"
    """A combination of ``choices`` (an IntFlag); undefined bits fail to decode."""
    RESERVED = "reserved"
    """Always zero; a non-zero value fails to decode."""
    CHECKSUM = "checksum"
    """CRC-8/AUTOSAR of the identifier and the bytes before it; the last byte of its payload,
    filled in by the encoder, checked by the decoder (ChecksumError), never a message attribute."""


@dataclass(frozen=True, slots=True)
class WireType:
    """An integer of ``bits`` bits, two's complement when ``signed``."""

    bits: int
    signed: bool

    def __post_init__(self) -> None:
        if not 1 <= self.bits <= 32:
            raise ValueError(f"WireType.bits must be 1..32, got {self.bits}")

    @property
    def name(self) -> str:
        """Short name such as ``u12`` or ``i16``."""
        return f"{'i' if self.signed else 'u'}{self.bits}"

    @property
    def min_code(self) -> int:
        """Smallest representable integer."""
        return -(1 << (self.bits - 1)) if self.signed else 0

    @property
    def max_code(self) -> int:
        """Largest representable integer."""
        return (1 << (self.bits - 1)) - 1 if self.signed else (1 << self.bits) - 1


U3, U4, U5, U8, U12, U16, U20, U24, U32 = (WireType(bits, False) for bits in (3, 4, 5, 8, 12, 16, 20, 24, 32))
I16, I24, I32 = WireType(16, True), WireType(24, True), WireType(32, True)


@dataclass(frozen=True, slots=True)
class Field:
    """One field of a message layout; ``start`` is filled in by the layout."""

    name: str
    wire: WireType
    role: Role
    doc: str
    unit: str = ""
    scale: float = 1.0
    offset: float = 0.0
    choices: type[enum.IntEnum] | type[enum.IntFlag] | None = None
    sentinels: tuple[RangeSentinel, ...] = ()
    start: int = 0
    min_code: int = dataclass_field(init=False, default=0)
    """Smallest integer that stands for a value."""
    max_code: int = dataclass_field(init=False, default=0)
    """Largest integer that stands for a value; sentinels sit above it."""

    def __post_init__(self) -> None:
        object.__setattr__(self, "min_code", self.wire.min_code)
        object.__setattr__(self, "max_code", min(self.sentinels) - 1 if self.sentinels else self.wire.max_code)
        if self.scale <= 0:
            raise ValueError(f"Field {self.name}: scale must be positive, got {self.scale}")
        if (self.choices is not None) != (self.role in (Role.ENUM, Role.FLAGS)):
            raise ValueError(f"Field {self.name}: choices go with ENUM and FLAGS fields only")
        if self.sentinels and self.role is not Role.PHYSICAL:
            raise ValueError(f"Field {self.name}: only PHYSICAL fields have sentinels")

    @property
    def choice_type(self) -> type[enum.IntEnum] | type[enum.IntFlag]:
        """``choices`` of an ENUM or FLAGS field; raises TypeError for a field of another role."""
        if self.choices is None:
            raise TypeError(f"Field {self.name} is a {self.role.name} field, which has no choices")
        return self.choices

    @property
    def min_value(self) -> float:
        """Smallest physical value the wire can carry."""
        return self.min_code * self.scale + self.offset

    @property
    def max_value(self) -> float:
        """Largest physical value the wire can carry."""
        return self.max_code * self.scale + self.offset



@dataclass(frozen=True, slots=True)
class MessageLayout:
    """The bytes of one message kind: its fields in order and its exact payload length."""

    kind: MessageKind
    name: str
    direction: Direction
    length: int
    fields: tuple[Field, ...]
    doc: str
    fd_only: bool = False
    values: tuple[Field, ...] = dataclass_field(init=False, default=())
    """The fields a message carries as attributes: all but RESERVED and CHECKSUM."""
    checksum: Field | None = dataclass_field(init=False, default=None)
    """The CHECKSUM field, if the layout has one (always its last byte)."""

    def __post_init__(self) -> None:
        placed, start = [], 0
        for item in self.fields:
            placed.append(dataclasses.replace(item, start=start))
            start += item.wire.bits
        if start != 8 * self.length:
            raise ValueError(f"{self.name}: fields cover {start} bits, payload has {8 * self.length}")
        if self.length not in FD_LENGTHS or (self.length > 8 and not self.fd_only):
            raise ValueError(f"{self.name}: length {self.length} needs fd_only=True and a CAN FD length")
        if len({item.name for item in placed}) != len(placed):
            raise ValueError(f"{self.name}: field names repeat")
        checks = [item for item in placed if item.role is Role.CHECKSUM]
        if checks and (len(checks) > 1 or checks[0] is not placed[-1] or checks[0].wire.bits != 8):
            raise ValueError(f"{self.name}: a CHECKSUM field is one u8, the payload's last byte")
        object.__setattr__(self, "fields", tuple(placed))
        object.__setattr__(self, "values", tuple(
            item for item in placed if item.role not in (Role.RESERVED, Role.CHECKSUM)
        ))
        object.__setattr__(self, "checksum", checks[0] if checks else None)

    @property
    def signals(self) -> tuple[Field, ...]:
        """The fields a CAN database lists: the values and the checksum (reserved bits left out)."""
        return self.values + ((self.checksum,) if self.checksum is not None else ())

    def field(self, name: str) -> Field:
        """Return the field called ``name``."""
        for item in self.fields:
            if item.name == name:
                return item
        raise KeyError(f"{self.name} has no field {name!r}")


def _range(index: int) -> Field:
    return Field(
        f"range_{index}_mm", U12, Role.PHYSICAL, f"Range sensor {index} (at {-45 + 15 * index:+d} degrees)",
        unit="mm", sentinels=(RangeSentinel.BLOCKED, RangeSentinel.NO_ECHO),
    )


_SEQ = Field("seq", U16, Role.COUNT, "Sequence number of the control cycle")

LAYOUTS: tuple[MessageLayout, ...] = (
    MessageLayout(
        MessageKind.EMERGENCY_STOP, "EmergencyStop", Direction.HOST_TO_ALL, 1,
        (Field("reason", U8, Role.COUNT, "Why the host stops the colony: a StopReason; a robot stops on any code, "
               "counting one it does not know"),),
        "Every robot brakes to zero and latches STOPPED (any payload, any length) until a fresh Release.",
    ),
    MessageLayout(
        MessageKind.COMMAND, "Command", Direction.HOST_TO_ROBOT, 8,
        (
            Field("left_speed_mm_s", I16, Role.PHYSICAL, "Left wheel speed, forward positive", unit="mm/s"),
            Field("right_speed_mm_s", I16, Role.PHYSICAL, "Right wheel speed, forward positive", unit="mm/s"),
            _SEQ,
            Field("flags", U8, Role.FLAGS, "Enable, stop", choices=CommandFlags),
            Field("crc8", U8, Role.CHECKSUM, "CRC-8/AUTOSAR of the CAN identifier and bytes 0..6"),
        ),
        "Actuator vector for one robot and one control cycle; checked by its own CRC-8, obeyed only if its "
        "seq is newer than the newest the robot took, clamped to the robot's speed limit and ramp.",
    ),
    MessageLayout(
        MessageKind.SENSOR_LOW, "SensorLow", Direction.ROBOT_TO_HOST, 8,
        (_SEQ, *(_range(i) for i in range(0, 4))),
        "First half of a sensor report: ranges 0 to 3.",
    ),
    MessageLayout(
        MessageKind.SENSOR_HIGH, "SensorHigh", Direction.ROBOT_TO_HOST, 8,
        (
            _SEQ, *(_range(i) for i in range(4, 7)),
            Field("status", U8, Role.FLAGS, "Bumper, stale and fault bits", choices=SensorStatus),
            Field("reserved", U4, Role.RESERVED, "Zero"),
        ),
        "Second half of a sensor report: ranges 4 to 6 and the status byte.",
    ),
    MessageLayout(
        MessageKind.SENSOR_REPORT, "SensorReport", Direction.ROBOT_TO_HOST, 16,
        (
            _SEQ, *(_range(i) for i in range(RANGE_COUNT)),
            Field("status", U8, Role.FLAGS, "Bumper, stale and fault bits", choices=SensorStatus),
            Field("reserved", U20, Role.RESERVED, "Zero"),
        ),
        "Whole sensor report in one frame: CAN FD and serial links.",
        fd_only=True,
    ),
    MessageLayout(
        MessageKind.ODOMETRY, "Odometry", Direction.ROBOT_TO_HOST, 8,
        (
            Field("seq", U16, Role.COUNT, "Sequence number of the command this odometry answers"),
            Field("left_travel_mm", I24, Role.PHYSICAL, "Net left wheel travel since boot, forward positive", unit="mm"),
            Field("right_travel_mm", I24, Role.PHYSICAL, "Net right wheel travel since boot, forward positive", unit="mm"),
        ),
        "Wheel travel since boot, so the host can measure distance travelled on hardware; its seq "
        "lets the host ignore an older odometry that arrives after a newer one.",
    ),
    MessageLayout(
        MessageKind.HEARTBEAT, "Heartbeat", Direction.ROBOT_TO_HOST, 8,
        (
            Field("protocol_version", U8, Role.COUNT, "PROTOCOL_VERSION the firmware was built with"),
            Field("schema_hash", U16, Role.COUNT, "SCHEMA_HASH the firmware was built with"),
            Field("boot_id", U16, Role.COUNT, "Changes on every reset"),
            Field("last_command_seq", U16, Role.COUNT, "Sequence number of the newest command taken, obeyed or not"),
            Field("state", U3, Role.ENUM, "Operating state", choices=RobotState),
            Field("errors", U5, Role.FLAGS, "Error flags, watchdog included", choices=HealthFlags),
        ),
        "Boot-up and periodic health; its first three fields keep their place in every version.",
    ),
    MessageLayout(
        MessageKind.RELEASE, "Release", Direction.HOST_TO_ROBOT, 8,
        (
            Field("boot_id", U16, Role.COUNT, "The robot's current boot id, from its Status"),
            Field("session", U16, Role.COUNT, "The robot's current session, from its Status"),
            Field("first_seq", U16, Role.COUNT, "Commands are taken from this sequence number on"),
            Field("reserved", U8, Role.RESERVED, "Zero"),
            Field("crc8", U8, Role.CHECKSUM, "CRC-8/AUTOSAR of the CAN identifier and bytes 0..6"),
        ),
        "The deliberate reset: releases a latch (a FAULT once the hardware clears) and clears "
        "WATCHDOG_TRIPPED only when boot_id and session are the robot's current ones, so no old frame "
        "can; acts only while latched and is answered by a Status.",
    ),
    MessageLayout(
        MessageKind.STATUS, "Status", Direction.ROBOT_TO_HOST, 8,
        (
            Field("boot_id", U16, Role.COUNT, "Changes on every reset, as the heartbeat's"),
            Field("session", U16, Role.COUNT, "Random at boot, one more at every latch: what a Release must carry"),
            Field("latch_reason", U4, Role.ENUM, "Why the robot is latched; NONE when released", choices=LatchReason),
            Field("watchdog_trips", U4, Role.COUNT, "Watchdog trips since boot, modulo 16"),
            Field("unknown_stops", U8, Role.COUNT, "Emergency stops with an unknown reason or length since boot, modulo 256"),
            Field("bus_off_count", U8, Role.COUNT, "CAN bus-off recoveries since boot, modulo 256"),
            Field("reserved", U8, Role.RESERVED, "Zero"),
        ),
        "The robot's safety state: sent at once on every latch and every release, with each heartbeat "
        "while latched, else every status period.",
    ),
    MessageLayout(
        MessageKind.RECEIVE_COUNTERS, "ReceiveCounters", Direction.ROBOT_TO_HOST, 8,
        (
            Field("frames", U16, Role.COUNT, "Frames to this robot or to all since boot, modulo 65536"),
            Field("crc_failures", U16, Role.COUNT, "Of those, refused for a CRC-8 or CRC-16 mismatch, modulo 65536"),
            Field("length_failures", U16, Role.COUNT, "Refused for a length, framing, version or field value, modulo 65536"),
            Field("overruns", U16, Role.COUNT, "Frames lost to a full receive queue or an overlong serial frame, modulo 65536"),
        ),
        "What the robot received and refused; every status period.",
    ),
    MessageLayout(
        MessageKind.SAFETY_COUNTERS, "SafetyCounters", Direction.ROBOT_TO_HOST, 8,
        (
            Field("speed_clamps", U16, Role.COUNT, "Commands whose speed was cut to the limit, modulo 65536"),
            Field("ramp_clamps", U16, Role.COUNT, "Commands whose change was cut to the ramp, modulo 65536"),
            Field("stale_commands", U16, Role.COUNT, "Commands refused as not newer than the newest taken, modulo 65536"),
            Field("stale_releases", U8, Role.COUNT, "Releases refused for another boot id or session, modulo 256"),
            Field("unauthenticated", U8, Role.COUNT, "Frames refused by a robot that requires authentication, modulo 256"),
        ),
        "What the robot's limits and freshness rules refused or cut; every status period.",
    ),
    MessageLayout(
        MessageKind.IDENTITY, "Identity", Direction.ROBOT_TO_HOST, 8,
        (
            Field("unique_id", U32, Role.COUNT, "The robot's unique id from its hardware (e.g. a hash of the MCU's id)"),
            Field("build_id", U24, Role.COUNT, "Build id of the firmware image"),
            Field("protocol_version", U8, Role.COUNT, "PROTOCOL_VERSION the firmware was built with"),
        ),
        "Who the robot is: with each heartbeat while latched, else every status period; two unique ids "
        "on one robot id are two robots flashed alike.",
    ),
    MessageLayout(
        MessageKind.SECURE_COMMAND, "SecureCommand", Direction.HOST_TO_ROBOT, 16,
        (
            Field("left_speed_mm_s", I16, Role.PHYSICAL, "Left wheel speed, forward positive", unit="mm/s"),
            Field("right_speed_mm_s", I16, Role.PHYSICAL, "Right wheel speed, forward positive", unit="mm/s"),
            _SEQ,
            Field("flags", U8, Role.FLAGS, "Enable, stop", choices=CommandFlags),
            Field("reserved", U8, Role.RESERVED, "Zero"),
            Field("freshness", U32, Role.COUNT, "Strictly increasing per robot within its boot (10 ms timestamp)"),
            Field("mac", U32, Role.COUNT, "Keyed BLAKE2s, 4 bytes, of the identifier, boot id and bytes 0..11"),
        ),
        "A Command with a truncated MAC and a freshness value (serial and CAN FD); a robot built with a "
        "key obeys only these.",
        fd_only=True,
    ),
    MessageLayout(
        MessageKind.SECURE_RELEASE, "SecureRelease", Direction.HOST_TO_ROBOT, 16,
        (
            Field("boot_id", U16, Role.COUNT, "The robot's current boot id, from its Status"),
            Field("session", U16, Role.COUNT, "The robot's current session, from its Status"),
            Field("first_seq", U16, Role.COUNT, "Commands are taken from this sequence number on"),
            Field("reserved", U16, Role.RESERVED, "Zero"),
            Field("freshness", U32, Role.COUNT, "Strictly increasing per robot within its boot (10 ms timestamp)"),
            Field("mac", U32, Role.COUNT, "Keyed BLAKE2s, 4 bytes, of the identifier, boot id and bytes 0..11"),
        ),
        "A Release with a truncated MAC and a freshness value (serial and CAN FD).",
        fd_only=True,
    ),
)


def layout(kind: MessageKind) -> MessageLayout:
    """Return the layout of ``kind``."""
    return LAYOUTS[kind]


def can_id(kind: MessageKind, robot_id: int) -> int:
    """Return the 11-bit CAN identifier of ``kind`` sent by or to ``robot_id``."""
    return (int(kind) << ROBOT_ID_BITS) | robot_id


def split_can_id(arbitration_id: int) -> tuple[int, int]:
    """Return ``(kind code, robot id)`` of an 11-bit identifier; the kind code may name no kind."""
    return arbitration_id >> ROBOT_ID_BITS, arbitration_id & MAX_ROBOT_ID


def checksum_input(arbitration_id: int, payload: bytes) -> bytes:
    """Return the bytes a CHECKSUM field covers: the identifier (u16 little-endian) and the payload before it."""
    return arbitration_id.to_bytes(2, "little") + payload[:-1]


def canonical_definition() -> str:
    """Return the text the schema hash covers: every layout, field and enum value, one per line."""
    lines = [f"colony protocol {PROTOCOL_VERSION}; id = kind << {ROBOT_ID_BITS} | robot; little-endian"]
    for item in LAYOUTS:
        lines.append(f"message {int(item.kind)} {item.name} {item.length} {item.direction.name} fd={item.fd_only}")
        for f in item.fields:
            line = f"  {f.start} {f.name} {f.wire.name} {f.role.name} scale={f.scale!r} offset={f.offset!r} unit={f.unit}"
            if f.choices is not None:
                line += " " + ",".join(f"{m.name}={int(m)}" for m in f.choices)
            if f.sentinels:
                line += " sentinels " + ",".join(f"{s.name}={int(s)}" for s in f.sentinels)
            lines.append(line)
    return "\n".join(lines) + "\n"


SCHEMA_HASH = crc16(canonical_definition().encode("ascii"))
"""CRC-16/CCITT-FALSE of the canonical definition; travels in every heartbeat."""

for _index, _item in enumerate(LAYOUTS):
    if _item.kind != _index:
        raise RuntimeError(f"LAYOUTS must be ordered by kind; {_item.name} sits at {_index}")
