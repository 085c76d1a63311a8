"""The link's policy as a pure state machine: cycles, reports, heartbeats, statuses, counters.

:class:`LinkSession` is fed messages and times by :class:`~firmware_protocol.host.link.Link` (which
owns the threads and the transport) and by tests directly. It never sleeps and never does I/O.
One cycle: :meth:`LinkSession.open_cycle` returns the commands to send, :meth:`receive` takes
whatever arrives and says when the cycle's reports are all in, :meth:`close_cycle` returns the
:class:`CycleResult`.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from firmware_protocol.host.assembler import SensorAssembler
from firmware_protocol.host.counters import REPORTED_HEALTH, LinkCounters
from firmware_protocol.errors import EncodeError, SettingError, UsageError, VersionMismatchError
from firmware_protocol.host.link_config import LinkConfig
from firmware_protocol.wire.messages import (
    RANGE_BITS, Command, EmergencyStop, Heartbeat, Message, Odometry, SensorHigh, SensorLow, SensorReport,
)
from firmware_protocol.host.robot_state import RobotRecord, RobotStatus
from firmware_protocol.wire.schema import RANGE_COUNT
from firmware_protocol.wire.sequence import WINDOW, SeqEvent, seq_distance
from firmware_protocol.wire.vocabulary import CommandFlags, DropReason, HealthFlags, RobotState, SensorStatus, StopReason

__all__ = ["CycleResult", "LinkSession", "MAX_SPEED_MM_S"]

MAX_SPEED_MM_S = 32767.0
"""Largest wheel speed magnitude a command carries, mm/s."""
_STOP_SPEED = np.zeros(2, np.float32)
_DRIVE = CommandFlags.ENABLE
_DRIVE_CLEARING = CommandFlags.ENABLE  # to be replaced by a Release (protocol 3)
_HALT = CommandFlags.STOP


def _readonly(array: np.ndarray) -> np.ndarray:
    array.flags.writeable = False
    return array


@dataclass(frozen=True, slots=True)
class CycleResult:
    """What one control cycle brought back; rows are robots in ``LinkConfig.robot_ids`` order.

    Attributes:
        seq: the cycle's sequence number (0..65535).
        ranges_mm: (R, 7) float32 range readings, mm; NaN where not fresh.
        fresh: (R,) bool, a complete report of this cycle's seq arrived by the deadline.
        status: the link's verdict on each robot after the cycle.
        travel_mm: (R, 2) float64 latest odometry (left, right) since the robot's boot, mm;
            NaN before the first.
        no_echo: (R, 7) bool, range flagged NO_ECHO (reads 4093 mm); False where not fresh.
        blocked: (R, 7) bool, range flagged BLOCKED (reads 0 mm); False where not fresh.
        sensor_status: (R,) uint8 :class:`SensorStatus` bits of each fresh report (STALE: the
            robot says a range did not refresh; BUMPER; FAULT; ...); 0 where not fresh.
        health: (R,) uint8 :class:`HealthFlags` of each robot's latest heartbeat (MOTOR_FAULT,
            LOW_BATTERY, ...); 0 before one.
        started_s: monotonic time the commands went out, s.
        elapsed_s: from ``started_s`` until the cycle closed, s.
        late_s: how far the cycle started after its slot on the schedule, s.
    """

    seq: int
    ranges_mm: npt.NDArray[np.float32]
    fresh: npt.NDArray[np.bool_]
    status: tuple[RobotStatus, ...]
    travel_mm: npt.NDArray[np.float64]
    no_echo: npt.NDArray[np.bool_]
    blocked: npt.NDArray[np.bool_]
    sensor_status: npt.NDArray[np.uint8]
    started_s: float
    elapsed_s: float
    late_s: float
    health: npt.NDArray[np.uint8]

    def __post_init__(self) -> None:
        if type(self.seq) is not int or not 0 <= self.seq <= 0xFFFF:
            raise SettingError(f"CycleResult.seq must be an int in 0..65535, got {self.seq!r}")
        robots = len(self.status)
        shapes = {
            "ranges_mm": ((robots, RANGE_COUNT), np.float32), "fresh": ((robots,), np.bool_),
            "travel_mm": ((robots, 2), np.float64), "no_echo": ((robots, RANGE_COUNT), np.bool_),
            "blocked": ((robots, RANGE_COUNT), np.bool_), "sensor_status": ((robots,), np.uint8),
            "health": ((robots,), np.uint8),
        }
        for name, (shape, dtype) in shapes.items():
            value = getattr(self, name)
            if not isinstance(value, np.ndarray) or value.shape != shape or value.dtype != dtype:
                got = (value.shape, value.dtype) if isinstance(value, np.ndarray) else type(value).__name__
                raise SettingError(f"CycleResult.{name} must be a {shape} {np.dtype(dtype).name} array, got {got}")


class LinkSession:
    """The link's bookkeeping for one colony; pure and single-threaded (the caller locks).

    Args:
        config: robots, deadlines and liveness limits.
    """

    def __init__(self, config: LinkConfig):
        self.config = config
        self.robot_ids = config.robot_ids
        self.records = {robot_id: RobotRecord(robot_id) for robot_id in self.robot_ids}
        self._row = {robot_id: row for row, robot_id in enumerate(self.robot_ids)}
        self.assembler = SensorAssembler(self.robot_ids)
        robots = len(self.robot_ids)
        self._ranges = np.full((robots, RANGE_COUNT), np.nan, np.float32)
        self._fresh = np.zeros(robots, bool)
        self._no_echo = np.zeros((robots, RANGE_COUNT), bool)
        self._blocked = np.zeros((robots, RANGE_COUNT), bool)
        self._sensor_status = np.zeros(robots, np.uint8)
        self._travel = np.full((robots, 2), np.nan)
        self._next_seq = config.first_seq
        self._open_seq: int | None = None
        self._waiting = 0
        self._count = dict.fromkeys(
            ("cycles", "commands_sent", "reports_fresh", "reports_missing", "late_reports", "duplicates",
             "reordered", "seq_gaps", "stale_cycles", "reboots", "watchdog_trips", "transport_errors",
             "deadline_misses", "schedule_overruns", "heartbeats", "rejoins", "faults", "stale_odometry"),
            0,
        )
        self._health_raised = dict.fromkeys(REPORTED_HEALTH, 0)

    # --- start-up -------------------------------------------------------------------------

    def missing_hello(self) -> list[int]:
        """Return the robots no heartbeat has come from yet."""
        return [robot_id for robot_id, record in self.records.items() if record.hello is None]

    def check_hello(self) -> None:
        """Raise :class:`VersionMismatchError` for the first robot whose heartbeat is incompatible."""
        for record in self.records.values():
            if record.hello is not None:
                record.hello.check_compatible()

    def enable(self, robot_ids: Iterable[int] | None = None, now_s: float | None = None) -> None:
        """Drive the robots (all when None) from the next cycle, clearing latched faults.

        With ``now_s`` a robot silent until then gets ``offline_after_s`` from ``now_s`` to be heard.

        Raises:
            ValueError: a robot id is not in the colony.
            VersionMismatchError: a robot's current boot speaks another protocol or schema.
        """
        ids = self.robot_ids if robot_ids is None else tuple(robot_ids)
        unknown = [robot_id for robot_id in ids if robot_id not in self.records]
        if unknown:
            raise SettingError(f"robots {unknown} are not in this link's colony {self.robot_ids}")
        for robot_id in ids:
            hello = self.records[robot_id].hello
            if hello is not None:
                hello.check_compatible()
        for robot_id in ids:
            record = self.records[robot_id]
            record.enable()
            if now_s is not None and record.last_heard_s is not None:
                record.last_heard_s = max(record.last_heard_s, now_s)

    # --- cycles ---------------------------------------------------------------------------

    @property
    def open_seq(self) -> int | None:
        """Sequence number of the cycle in progress, or None between cycles."""
        return self._open_seq

    @property
    def complete(self) -> bool:
        """True when every robot's report of the open cycle has arrived."""
        return self._waiting == 0

    def open_cycle(self, speeds_mm_s: np.ndarray, now_s: float) -> tuple[int, list[Command]]:
        """Start a cycle; return its seq and one command per robot (stop for robots not driven).

        Raises:
            EncodeError: ``speeds_mm_s`` is not (R, 2) finite numbers within +-32767 mm/s (a
                ValueError, and a ProtocolError like every error of the package).
        """
        speeds = self._checked_speeds(speeds_mm_s)
        self._refresh(now_s)
        seq = self._next_seq
        self._next_seq = (seq + 1) & 0xFFFF
        self._open_seq = seq
        self._waiting = len(self.robot_ids)
        self._ranges.fill(np.nan)
        self._fresh.fill(False)
        self._no_echo.fill(False)
        self._blocked.fill(False)
        self._sensor_status.fill(0)
        commands = []
        for row, robot_id in enumerate(self.robot_ids):
            record = self.records[robot_id]
            if record.driven:
                if record.clearing and record.clear_seq is None:
                    record.clear_seq = seq
                commands.append(Command(robot_id, seq, speeds[row], _DRIVE_CLEARING if record.clearing else _DRIVE))
            else:
                commands.append(Command(robot_id, seq, _STOP_SPEED, _HALT))
        return seq, commands

    def close_cycle(self, now_s: float, *, started_s: float, late_s: float) -> CycleResult:
        """End the open cycle at ``now_s`` and return what it brought back."""
        if self._open_seq is None:
            raise UsageError("close_cycle() without open_cycle()")
        seq, self._open_seq = self._open_seq, None
        missing = 0
        for row, robot_id in enumerate(self.robot_ids):
            record = self.records[robot_id]
            if self._fresh[row]:
                record.missed = 0
                if record.status is RobotStatus.STALE:
                    record.status = RobotStatus.ENABLED
            else:
                missing += 1
                record.missed += 1
                if record.status is RobotStatus.ENABLED and record.missed >= self.config.stale_after:
                    record.status = RobotStatus.STALE
        self._refresh(now_s)
        self._count["stale_cycles"] += sum(r.status is RobotStatus.STALE for r in self.records.values())
        self._count["reports_missing"] += missing
        self._count["deadline_misses"] += missing > 0
        self._count["cycles"] += 1
        return CycleResult(
            seq=seq, ranges_mm=_readonly(self._ranges.copy()), fresh=_readonly(self._fresh.copy()),
            status=tuple(self.records[robot_id].status for robot_id in self.robot_ids),
            travel_mm=_readonly(self._travel.copy()), no_echo=_readonly(self._no_echo.copy()),
            blocked=_readonly(self._blocked.copy()), sensor_status=_readonly(self._sensor_status.copy()),
            started_s=started_s, elapsed_s=now_s - started_s,
            late_s=late_s,
            health=_readonly(np.array([int(self.records[r].health) for r in self.robot_ids], dtype=np.uint8)),
        )

    def stop_messages(self) -> list[Message]:
        """Return what shutdown sends: a broadcast emergency stop (the highest CAN priority) first,
        then a stop command to every robot."""
        seq = self._next_seq
        self._next_seq = (seq + 1) & 0xFFFF
        stops: list[Message] = [EmergencyStop(StopReason.HOST_SHUTDOWN)]
        stops.extend(Command(robot_id, seq, _STOP_SPEED, _HALT) for robot_id in self.robot_ids)
        return stops

    # --- received messages ----------------------------------------------------------------

    def receive(self, message: Message, now_s: float) -> bool:
        """Take one received message; return True if it completed the open cycle's reports."""
        kind = type(message)
        if kind is EmergencyStop:  # another host's or an operator's: every robot has latched
            for other in self.records.values():
                if other.driven:
                    other.status = RobotStatus.STOPPED
            return False
        record = self.records.get(message.robot_id)
        if record is None or kind is Command:  # a command on the bus is no sign of the robot
            return False
        record.last_heard_s = now_s
        if kind is SensorLow or kind is SensorHigh or kind is SensorReport:
            duplicates_before = self.assembler.dropped[DropReason.DUPLICATE]
            report = self.assembler.push(message)  # type: ignore[arg-type]
            self._count["duplicates"] += self.assembler.dropped[DropReason.DUPLICATE] - duplicates_before
            return report is not None and self._report(record, report)
        if kind is Heartbeat:
            self._heartbeat(record, message)  # type: ignore[arg-type]
        elif kind is Odometry:
            self._odometry(record, message)  # type: ignore[arg-type]
        return False

    def _odometry(self, record: RobotRecord, odometry: Odometry) -> None:
        """Take the newest odometry by seq; one older than the newest taken arrived late and is ignored."""
        newest = record.odometry_seq
        if newest is not None and seq_distance(odometry.seq, newest) <= 0 and abs(seq_distance(odometry.seq, newest)) < WINDOW:
            self._count["stale_odometry"] += 1
            return
        record.odometry_seq = odometry.seq
        self._travel[self._row[record.robot_id]] = odometry.travel_mm

    def _fault(self, record: RobotRecord) -> None:
        """The robot says it is in FAULT: never driven until enable() and its confirmation."""
        record.clearing = False
        if record.status not in (RobotStatus.FAULT, RobotStatus.UNKNOWN, RobotStatus.OFFLINE, RobotStatus.INCOMPATIBLE):
            record.status = RobotStatus.FAULT
            self._count["faults"] += 1

    def _report(self, record: RobotRecord, report: SensorReport) -> bool:
        row = self._row[record.robot_id]
        current = report.seq == self._open_seq and not self._fresh[row]
        observation = record.reports.observe(report.seq)
        if current and observation.event in (SeqEvent.DUPLICATE, SeqEvent.REORDERED):
            # The open cycle's first report is new by definition; the tracker's history is from
            # before a silence of half the sequence range or more. Start it afresh from here.
            record.reports.reset()
            observation = record.reports.observe(report.seq)
        if observation.event is SeqEvent.DUPLICATE:
            self._count["duplicates"] += 1
            return False
        if observation.event is SeqEvent.FIRST:
            record.first_report_seq = report.seq
        elif observation.event is SeqEvent.REORDERED:
            self._count["reordered"] += 1
            newest = record.reports.newest
            if (
                record.first_report_seq is not None and newest is not None and self._count["seq_gaps"] > 0
                and seq_distance(report.seq, record.first_report_seq) > 0 and seq_distance(newest, report.seq) < WINDOW
            ):
                self._count["seq_gaps"] -= 1  # counted a gap when a newer report overtook it: late, not lost
        self._count["seq_gaps"] += observation.skipped
        if (
            record.clearing and record.clear_seq is not None and SensorStatus.MOTORS_ENABLED in report.status
            and seq_distance(report.seq, record.clear_seq) >= 0
        ):
            record.clearing = False  # late or not, the robot confirms the clear took effect
        if SensorStatus.FAULT in report.status and (
            not record.clearing or (record.clear_seq is not None and seq_distance(report.seq, record.clear_seq) >= 0)
        ):
            self._fault(record)  # in FAULT, or its answer to CLEAR_FAULTS says the fault is still there
        if not current:
            self._count["late_reports"] += 1
            return False
        if record.driven and not record.clearing and SensorStatus.MOTORS_ENABLED not in report.status:
            record.status = RobotStatus.STOPPED  # latched by something the host did not send
        self._ranges[row] = report.range_mm
        self._no_echo[row] = (report.no_echo & RANGE_BITS) != 0
        self._blocked[row] = (report.blocked & RANGE_BITS) != 0
        self._sensor_status[row] = int(report.status)
        self._fresh[row] = True
        self._count["reports_fresh"] += 1
        self._waiting -= 1
        return self._waiting == 0

    def _heartbeat(self, record: RobotRecord, heartbeat: Heartbeat) -> None:
        self._count["heartbeats"] += 1
        for flag in REPORTED_HEALTH:
            if flag in heartbeat.errors and flag not in record.health:
                self._health_raised[flag] += 1
        record.health = heartbeat.errors
        rebooted = record.boot_id is not None and (
            heartbeat.boot_id != record.boot_id
            or (heartbeat.state is RobotState.BOOT and record.last_state is not RobotState.BOOT)
        )
        record.last_state = heartbeat.state
        if record.hello is None or rebooted:
            record.hello = heartbeat
            record.boot_id = heartbeat.boot_id
        if record.status is RobotStatus.OFFLINE:
            self._rejoin(record, heartbeat, rebooted)
            return
        if rebooted:
            self._count["reboots"] += 1
            self.assembler.forget(record.robot_id)
            record.reports.reset()
            record.odometry_seq = None
            record.clearing = False
            if record.status is not RobotStatus.UNKNOWN:
                record.status = RobotStatus.REBOOTED
            return
        if heartbeat.state is RobotState.FAULT and not record.clearing:
            self._fault(record)  # while clearing, a heartbeat may predate the clear: its report tells
            return
        watched = record.driven or record.status is RobotStatus.STOPPED
        if HealthFlags.WATCHDOG_TRIPPED in heartbeat.errors and watched and not record.clearing:
            record.status = RobotStatus.WATCHDOG
            self._count["watchdog_trips"] += 1

    def _rejoin(self, record: RobotRecord, heartbeat: Heartbeat, rebooted: bool) -> None:
        """Re-admit an OFFLINE robot heard again, through the checks of ``start()``; it is not driven until enable().

        Its heartbeat must speak this host's protocol and schema (else INCOMPATIBLE, and
        ``enable()`` refuses it); its status then says why it is stopped: REBOOTED (a new boot),
        WATCHDOG (its watchdog tripped while it was unheard), STOPPED (latched otherwise) or REJOINED.
        """
        record.hello = heartbeat  # the checks and enable() look at the robot as it is now
        record.boot_id = heartbeat.boot_id
        record.clearing = False
        if rebooted:
            self._count["reboots"] += 1
            self.assembler.forget(record.robot_id)
            record.reports.reset()
            record.odometry_seq = None
        try:
            heartbeat.check_compatible()
        except VersionMismatchError:
            record.status = RobotStatus.INCOMPATIBLE
            return
        self._count["rejoins"] += 1
        if heartbeat.state is RobotState.FAULT:
            record.status = RobotStatus.FAULT
            self._count["faults"] += 1
        elif rebooted:
            record.status = RobotStatus.REBOOTED
        elif HealthFlags.WATCHDOG_TRIPPED in heartbeat.errors:
            record.status = RobotStatus.WATCHDOG
            self._count["watchdog_trips"] += 1
        elif heartbeat.state is RobotState.STOPPED:
            record.status = RobotStatus.STOPPED
        else:
            record.status = RobotStatus.REJOINED

    # --- helpers --------------------------------------------------------------------------

    def _refresh(self, now_s: float) -> None:
        limit = self.config.offline_after_s
        for record in self.records.values():
            if record.driven and (record.last_heard_s is None or now_s - record.last_heard_s > limit):
                record.status = RobotStatus.OFFLINE

    def _checked_speeds(self, speeds_mm_s: np.ndarray) -> np.ndarray:
        robots = len(self.robot_ids)
        try:
            speeds = np.asarray(speeds_mm_s, dtype=np.float64)
        except (TypeError, ValueError):
            raise EncodeError(f"speeds_mm_s must be ({robots}, 2) numbers, got {speeds_mm_s!r}") from None
        if speeds.shape != (robots, 2):
            raise EncodeError(f"speeds_mm_s must have shape ({robots}, 2) (robots, left/right), got {speeds.shape}")
        bad = ~np.isfinite(speeds) | (np.abs(speeds) > MAX_SPEED_MM_S)
        if bad.any():
            row = int(np.argwhere(bad)[0][0])
            raise EncodeError(
                f"speeds_mm_s of robot {self.robot_ids[row]} must be finite and within +-{MAX_SPEED_MM_S:.0f} "
                f"mm/s, got {speeds[row].tolist()}"
            )
        return speeds

    def note(self, counter: str, amount: int = 1) -> None:
        """Add ``amount`` to one of the counters the link keeps outside the session."""
        if counter not in ("commands_sent", "transport_errors", "schedule_overruns"):
            raise KeyError(f"the session counts {counter!r} itself")
        self._count[counter] += amount

    def counters(self, dropped: dict[DropReason, int], bus_errors: int, frame_gaps: int = 0) -> LinkCounters:
        """Return a snapshot, merging the transport's decoder drops, bus errors and frame gaps."""
        merged = dict(dropped)
        for reason, count in self.assembler.dropped.items():
            merged[reason] = merged.get(reason, 0) + count
        return LinkCounters(
            **self._count, dropped=merged, bus_errors=bus_errors, frame_gaps=frame_gaps, health_raised=self._health_raised,
        )

