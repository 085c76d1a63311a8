"""The link's counters: one field per fault the link can see, as a frozen snapshot.

:func:`~firmware_protocol.wire.vocabulary.drop_counts` is the one way counters (these and the
transports') hold drops by reason.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field, fields
from types import MappingProxyType

from firmware_protocol.host.robot_diagnostics import RobotDiagnostics
from firmware_protocol.wire.vocabulary import DropReason, HealthFlags, drop_counts

__all__ = ["LinkCounters", "drop_counts", "health_counts", "REPORTED_HEALTH"]

REPORTED_HEALTH = (HealthFlags.MOTOR_FAULT, HealthFlags.SENSOR_FAULT, HealthFlags.LOW_BATTERY, HealthFlags.BUS_ERROR)
"""The hardware's health flags a robot reports (WATCHDOG_TRIPPED is counted in ``watchdog_trips``)."""


def health_counts(raised: Mapping[HealthFlags, int]) -> Mapping[HealthFlags, int]:
    """Return ``raised`` as a read-only mapping with every flag of :data:`REPORTED_HEALTH` a key (0 if absent)."""
    return MappingProxyType({flag: int(raised.get(flag, 0)) for flag in REPORTED_HEALTH})


_MAPPINGS = ("dropped", "health_raised", "robots")


@dataclass(frozen=True, slots=True)
class LinkCounters:
    """Snapshot of a link's statistics since it was created.

    Attributes:
        cycles: control cycles completed.
        commands_sent: commands put on the wire (one per robot and cycle, plus the stop at shutdown).
        reports_fresh: (robot, cycle) pairs whose report of the cycle's seq came before the cycle closed.
        overtime_reports: fresh reports that came after their cycle's deadline, while it waited for
            them (a robot answering late, or a starved receive thread; ``LinkConfig.wait_limit_s``).
        reports_missing: (robot, cycle) pairs without a fresh report.
        late_reports: reports that came after their cycle closed (or of no cycle of this link).
        duplicates: sensor data seen twice: whole reports by seq, plus halves the assembler
            discarded as DUPLICATE.
        reordered: reports older than a report of the same robot already received.
        seq_gaps: sequence numbers skipped in a robot's reports (reports that never came, so far: one
            that comes late takes its gap back).
        stale_cycles: (robot, cycle) pairs closed with the robot STALE.
        reboots: new boot ids seen after a robot's first heartbeat.
        watchdog_trips: heartbeats that put a driven robot into WATCHDOG, or showed that an OFFLINE
            robot heard again tripped while it was unheard.
        dropped: frames discarded by the transport's decoders and by the sensor assembler, by
            reason; every :class:`DropReason` is a key.
        bus_errors: CAN error frames received.
        transport_errors: transport failures seen by the link (send, receive, close).
        deadline_misses: cycles that closed with a report missing.
        schedule_overruns: cycles that started over a period late, so the schedule skipped ahead.
        heartbeats: heartbeats received.
        frame_gaps: frames missing from the robots' serial ``frame_seq`` sequences, as the
            transport saw them (CAN: always 0).
        rejoins: OFFLINE robots heard again and re-admitted (compatible heartbeat); each is
            driven again only after ``enable()``.
        faults: times a robot went to FAULT (a heartbeat in state FAULT, or a report saying so).
        health_raised: times each health flag of :data:`REPORTED_HEALTH` appeared in a robot's
            heartbeats (was absent from its previous one); every flag is a key.
        stale_odometry: odometry frames older than one already taken from the same robot (by seq),
            answering no command this host sent lately, or sent while a reboot of the robot is
            suspected but not yet confirmed; ignored.
        speed_limited: (robot, cycle) pairs whose requested speeds the host cut to
            ``max_speed_mm_s`` or the ramp before sending.
        releases_sent: Release (or SecureRelease) frames sent by ``enable()``'s cycles.
        replayed_heartbeats: heartbeats older than the robot's newest, or of another boot with a
            sequence number this host did not send lately; ignored.
        junk_heartbeats: heartbeats of another protocol version or schema from a trusted robot,
            without evidence; ignored.
        suspected_reboots: heartbeats of a new boot without evidence yet (a first hello, or a
            replay of one); a real reboot is confirmed by the robot's next heartbeat.
        replayed_statuses: Status frames of a boot not trusted, or with a session older than the
            robot's newest; ignored.
        duplicate_ids: Identity frames with a unique id other than the first heard on that robot id
            (a second one heard twice stops driving the robot).
        emergency_stops: emergency stop frames this host broadcast (each repeat counts).
        robots: per robot id, what the robot said of itself (:class:`RobotDiagnostics`).
    """

    cycles: int = 0
    commands_sent: int = 0
    reports_fresh: int = 0
    reports_missing: int = 0
    late_reports: int = 0
    duplicates: int = 0
    reordered: int = 0
    seq_gaps: int = 0
    stale_cycles: int = 0
    reboots: int = 0
    watchdog_trips: int = 0
    dropped: Mapping[DropReason, int] = field(default_factory=lambda: drop_counts({}))
    bus_errors: int = 0
    transport_errors: int = 0
    deadline_misses: int = 0
    schedule_overruns: int = 0
    heartbeats: int = 0
    frame_gaps: int = 0
    rejoins: int = 0
    faults: int = 0
    health_raised: Mapping[HealthFlags, int] = field(default_factory=lambda: health_counts({}))
    stale_odometry: int = 0
    speed_limited: int = 0
    releases_sent: int = 0
    replayed_heartbeats: int = 0
    junk_heartbeats: int = 0
    suspected_reboots: int = 0
    replayed_statuses: int = 0
    duplicate_ids: int = 0
    emergency_stops: int = 0
    overtime_reports: int = 0
    robots: Mapping[int, RobotDiagnostics] = field(default_factory=dict)

    def __post_init__(self) -> None:
        for item in fields(self):
            if item.name in _MAPPINGS:
                continue
            value = getattr(self, item.name)
            if type(value) is not int or value < 0:
                raise ValueError(f"LinkCounters.{item.name} must be an int >= 0, got {value!r}")
        object.__setattr__(self, "dropped", drop_counts(self.dropped))
        object.__setattr__(self, "health_raised", health_counts(self.health_raised))
        robots = dict(self.robots)
        for robot_id, diagnostics in robots.items():
            if type(diagnostics) is not RobotDiagnostics or diagnostics.robot_id != robot_id:
                raise ValueError(f"LinkCounters.robots[{robot_id!r}] must be the RobotDiagnostics of that robot, got {diagnostics!r}")
        object.__setattr__(self, "robots", MappingProxyType(robots))

    @property
    def dropped_total(self) -> int:
        """All frames discarded by the decoders and the assembler."""
        return sum(self.dropped.values())

    def as_dict(self) -> dict[str, int]:
        """Return the counters as a flat dict; drops appear as ``dropped_<reason>``, health flags as ``health_<flag>``.

        The per-robot diagnostics (:attr:`robots`) are not in it: see :meth:`RobotDiagnostics.as_dict`.
        """
        flat = {item.name: getattr(self, item.name) for item in fields(self) if item.name not in _MAPPINGS}
        flat.update({f"dropped_{reason.name.lower()}": count for reason, count in self.dropped.items()})
        flat.update({f"health_{str(flag.name).lower()}": count for flag, count in self.health_raised.items()})
        return flat
