"""What the host sends: the emergency stop, commands, the release of a latch, and their authenticated forms.

A :class:`Release` frees a latched robot only when it carries the robot's current boot id and
session (from its :class:`~firmware_protocol.wire.robot_status.Status`), which no old frame does.
:class:`SecureCommand` and :class:`SecureRelease` add a freshness value and a truncated MAC
(:mod:`firmware_protocol.wire.auth`) for links where anyone may send: serial over radio, CAN FD.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

import numpy as np
import numpy.typing as npt

from firmware_protocol.wire.field_checks import check_robot_id, checked_count, checked_member, checked_vector, frozen
from firmware_protocol.wire.value_object import ValueObject as _ValueObject, store as _set, trusted as _trusted
from firmware_protocol.wire.schema import BROADCAST_ID
from firmware_protocol.wire.vocabulary import CommandFlags, MessageKind, StopReason

__all__ = ["EmergencyStop", "Command", "Release", "SecureCommand", "SecureRelease"]


@dataclass(frozen=True, slots=True, eq=False)
class EmergencyStop(_ValueObject):
    """Broadcast from the host: every robot brakes and latches STOPPED. CAN id 0x000.

    ``reason`` is a :class:`StopReason`, or the plain int of a code no StopReason names (robots
    stop on it all the same and count it unknown).
    """

    kind: ClassVar[MessageKind] = MessageKind.EMERGENCY_STOP
    robot_id: ClassVar[int] = BROADCAST_ID
    reason: StopReason | int = StopReason.OPERATOR

    def __post_init__(self) -> None:
        reason = int(self.reason) if isinstance(self.reason, StopReason) else self.reason
        code = checked_count("EmergencyStop", "reason", reason, 8)
        _set(self, reason=StopReason(code) if code in _STOP_CODES else code)

    def _values(self) -> tuple:
        return (int(self.reason),)

    @classmethod
    def _from_values(cls, robot_id: int, values: tuple) -> EmergencyStop:
        return cls(values[0])


_STOP_CODES = frozenset(int(member) for member in StopReason)


@dataclass(frozen=True, slots=True, eq=False, init=False)
class Command(_ValueObject):
    """Actuator vector for robot ``robot_id``: ``speed_mm_s`` (2,) float32 mm/s, left then right."""

    kind: ClassVar[MessageKind] = MessageKind.COMMAND
    robot_id: int
    seq: int
    speed_mm_s: npt.NDArray[np.float32]
    flags: CommandFlags

    def __init__(self, robot_id: int, seq: int, speed_mm_s: npt.ArrayLike, flags: CommandFlags = CommandFlags.ENABLE):
        check_robot_id("Command", robot_id)
        _set(
            self, robot_id=robot_id, seq=checked_count("Command", "seq", seq, 16),
            speed_mm_s=checked_vector("Command", "speed_mm_s", speed_mm_s, 2, np.float32),
            flags=checked_member("Command", "flags", flags, CommandFlags),
        )

    def _values(self) -> tuple:
        left, right = self.speed_mm_s.tolist()
        return (left, right, self.seq, self.flags)

    @classmethod
    def _from_values(cls, robot_id: int, values: tuple) -> Command:
        return _trusted(cls, robot_id, values[2], frozen(values[0:2], np.float32), values[3])


@dataclass(frozen=True, slots=True, eq=False)
class Release(_ValueObject):
    """The deliberate reset of one robot: frees its latch only if ``boot_id`` and ``session`` are its current ones.

    Commands are then taken from ``first_seq`` on. A robot acts on it only while latched.
    """

    kind: ClassVar[MessageKind] = MessageKind.RELEASE
    robot_id: int
    boot_id: int
    session: int
    first_seq: int = 0

    def __post_init__(self) -> None:
        check_robot_id("Release", self.robot_id)
        for name in ("boot_id", "session", "first_seq"):
            checked_count("Release", name, getattr(self, name), 16)

    def _values(self) -> tuple:
        return (self.boot_id, self.session, self.first_seq)

    @classmethod
    def _from_values(cls, robot_id: int, values: tuple) -> Release:
        return cls(robot_id, *values)


@dataclass(frozen=True, slots=True, eq=False, init=False)
class SecureCommand(_ValueObject):
    """A :class:`Command` with a freshness value and a 4-byte MAC (serial and CAN FD only).

    Build one with :func:`firmware_protocol.wire.auth.secure_command`, which computes ``mac``.
    """

    kind: ClassVar[MessageKind] = MessageKind.SECURE_COMMAND
    robot_id: int
    seq: int
    speed_mm_s: npt.NDArray[np.float32]
    flags: CommandFlags
    freshness: int
    mac: int

    def __init__(
        self, robot_id: int, seq: int, speed_mm_s: npt.ArrayLike, flags: CommandFlags, freshness: int, mac: int,
    ):
        check_robot_id("SecureCommand", robot_id)
        _set(
            self, robot_id=robot_id, seq=checked_count("SecureCommand", "seq", seq, 16),
            speed_mm_s=checked_vector("SecureCommand", "speed_mm_s", speed_mm_s, 2, np.float32),
            flags=checked_member("SecureCommand", "flags", flags, CommandFlags),
            freshness=checked_count("SecureCommand", "freshness", freshness, 32),
            mac=checked_count("SecureCommand", "mac", mac, 32),
        )

    @property
    def command(self) -> Command:
        """The command it carries."""
        return Command(self.robot_id, self.seq, self.speed_mm_s, self.flags)

    def _values(self) -> tuple:
        left, right = self.speed_mm_s.tolist()
        return (left, right, self.seq, self.flags, self.freshness, self.mac)

    @classmethod
    def _from_values(cls, robot_id: int, values: tuple) -> SecureCommand:
        return _trusted(cls, robot_id, values[2], frozen(values[0:2], np.float32), values[3], values[4], values[5])


@dataclass(frozen=True, slots=True, eq=False)
class SecureRelease(_ValueObject):
    """A :class:`Release` with a freshness value and a 4-byte MAC (serial and CAN FD only)."""

    kind: ClassVar[MessageKind] = MessageKind.SECURE_RELEASE
    robot_id: int
    boot_id: int
    session: int
    first_seq: int
    freshness: int
    mac: int

    def __post_init__(self) -> None:
        check_robot_id("SecureRelease", self.robot_id)
        for name in ("boot_id", "session", "first_seq"):
            checked_count("SecureRelease", name, getattr(self, name), 16)
        checked_count("SecureRelease", "freshness", self.freshness, 32)
        checked_count("SecureRelease", "mac", self.mac, 32)

    @property
    def release(self) -> Release:
        """The release it carries."""
        return Release(self.robot_id, self.boot_id, self.session, self.first_seq)

    def _values(self) -> tuple:
        return (self.boot_id, self.session, self.first_seq, self.freshness, self.mac)

    @classmethod
    def _from_values(cls, robot_id: int, values: tuple) -> SecureRelease:
        return cls(robot_id, *values)
