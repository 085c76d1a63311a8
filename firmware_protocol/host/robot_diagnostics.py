"""What each robot says of itself (Status, Identity, its counters), as the host accumulates it.

A robot's counters count since its boot and wrap at their field width
(:data:`~firmware_protocol.wire.robot_status.COUNTER_BITS`). The host adds up the difference
between two reports modulo the width; the first report of a boot counts in full (everything
since that boot). A count that moved by half its range or more between two reports is taken
for an older frame arriving late or replayed (counter frames carry no boot id) and not added.
:class:`RobotDiagnostics` is the frozen snapshot :class:`~firmware_protocol.host.counters.LinkCounters`
holds per robot.
"""

from __future__ import annotations

from dataclasses import dataclass

from firmware_protocol.errors import SettingError
from firmware_protocol.wire.robot_status import COUNTER_BITS, Identity, ReceiveCounters, SafetyCounters, Status
from firmware_protocol.wire.vocabulary import LatchReason

__all__ = ["RobotDiagnostics", "DiagnosticsTracker", "COUNTER_NAMES"]

COUNTER_NAMES = tuple(COUNTER_BITS)
"""The accumulated counters of :class:`RobotDiagnostics`, in field order."""


@dataclass(frozen=True, slots=True)
class RobotDiagnostics:
    """One robot as it describes itself; None where it has not said yet.

    Attributes:
        robot_id: the robot.
        protocol_version, build_id, unique_id: from its Identity (the first unique id heard).
        other_unique_ids: further unique ids heard on this robot id (a second robot flashed with
            it), first heard first.
        boot_id, session, latch_reason: from its newest believed Status.
        boots: boots seen (each first report of a boot counts its counters in full).
        watchdog_trips ... unauthenticated: the robot's counters, accumulated over the boots seen
            (see :data:`COUNTER_NAMES`; each field of Status, ReceiveCounters, SafetyCounters).
    """

    robot_id: int
    protocol_version: int | None = None
    build_id: int | None = None
    unique_id: int | None = None
    other_unique_ids: tuple[int, ...] = ()
    boot_id: int | None = None
    session: int | None = None
    latch_reason: LatchReason | None = None
    boots: int = 0
    watchdog_trips: int = 0
    unknown_stops: int = 0
    bus_off_count: int = 0
    frames: int = 0
    crc_failures: int = 0
    length_failures: int = 0
    overruns: int = 0
    speed_clamps: int = 0
    ramp_clamps: int = 0
    stale_commands: int = 0
    stale_releases: int = 0
    unauthenticated: int = 0

    def __post_init__(self) -> None:
        for name in ("boots", *COUNTER_NAMES):
            value = getattr(self, name)
            if type(value) is not int or value < 0:
                raise SettingError(f"RobotDiagnostics.{name} must be an int >= 0, got {value!r}")

    def as_dict(self) -> dict[str, object]:
        """Return the fields as a plain dict (latch reason by name), for infos and summaries."""
        values = {name: getattr(self, name) for name in self.__dataclass_fields__}
        values["latch_reason"] = None if self.latch_reason is None else self.latch_reason.name
        values["other_unique_ids"] = list(self.other_unique_ids)
        return values


_MAX_OTHERS = 8
_FIELDS = {
    Status: ("watchdog_trips", "unknown_stops", "bus_off_count"),
    ReceiveCounters: ("frames", "crc_failures", "length_failures", "overruns"),
    SafetyCounters: ("speed_clamps", "ramp_clamps", "stale_commands", "stale_releases", "unauthenticated"),
}


class DiagnosticsTracker:
    """Accumulates one robot's reports; owned by its :class:`~firmware_protocol.host.robot_state.RobotRecord`."""

    __slots__ = ("robot_id", "_totals", "_last", "_identity", "_others", "_status", "_boots")

    def __init__(self, robot_id: int):
        self.robot_id = robot_id
        self._totals = dict.fromkeys(COUNTER_NAMES, 0)
        self._last: dict[str, int] = {}
        self._identity: Identity | None = None
        self._others: dict[int, int] = {}
        self._status: Status | None = None
        self._boots = 0

    @property
    def unique_id(self) -> int | None:
        """The first unique id heard on this robot id, or None before an Identity."""
        return None if self._identity is None else self._identity.unique_id

    def new_boot(self) -> None:
        """The robot rebooted: its counters start again from zero."""
        self._last.clear()
        self._boots += 1

    def take_counts(self, message: Status | ReceiveCounters | SafetyCounters) -> None:
        """Add the counts of ``message`` (a believed Status, or a counter frame)."""
        if type(message) is Status:
            self._status = message
        for name in _FIELDS[type(message)]:
            width = 1 << COUNTER_BITS[name]
            value = getattr(message, name)
            previous = self._last.get(name)
            delta = value if previous is None else (value - previous) % width
            if previous is not None and delta >= width // 2:
                continue  # older than the newest taken: late or replayed
            self._totals[name] += delta
            self._last[name] = value

    def take_identity(self, identity: Identity) -> int:
        """Note ``identity``; return how often its unique id was heard if it differs from the first (else 0)."""
        if self._identity is None:
            self._identity = identity
            return 0
        if identity.unique_id == self._identity.unique_id:
            self._identity = identity  # build and version as the robot says them now
            return 0
        if identity.unique_id not in self._others and len(self._others) >= _MAX_OTHERS:
            return 1
        self._others[identity.unique_id] = self._others.get(identity.unique_id, 0) + 1
        return self._others[identity.unique_id]

    def snapshot(self) -> RobotDiagnostics:
        """Return the frozen view."""
        identity, status = self._identity, self._status
        return RobotDiagnostics(
            robot_id=self.robot_id,
            protocol_version=None if identity is None else identity.protocol_version,
            build_id=None if identity is None else identity.build_id,
            unique_id=None if identity is None else identity.unique_id,
            other_unique_ids=tuple(self._others),
            boot_id=None if status is None else status.boot_id,
            session=None if status is None else status.session,
            latch_reason=None if status is None else status.latch_reason,
            boots=self._boots,
            **self._totals,
        )
