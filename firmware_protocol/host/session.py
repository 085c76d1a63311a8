"""The link's policy as a pure state machine: cycles, reports, heartbeats, robot statuses, counters.

:class:`LinkSession` is fed messages and times by :class:`~firmware_protocol.host.link.Link` (which
owns the threads and the transport) and by tests directly. It never sleeps and never does I/O.
One cycle: :meth:`LinkSession.open_cycle` returns the messages to send (a Release before the
command of each robot ``enable()`` is releasing), :meth:`receive` takes whatever arrives and says
when the cycle's reports are all in, :meth:`close_cycle` returns the :class:`CycleResult`.
Which robot frames are believed is :mod:`~firmware_protocol.host.robot_trust`'s rule; the speed
limits are :mod:`~firmware_protocol.host.speed_limits`'; signing is :mod:`~firmware_protocol.host.signing`'s.
"""

from __future__ import annotations

from collections.abc import Iterable
from typing import cast

import numpy as np

from firmware_protocol.errors import EncodeError, SettingError, UsageError
from firmware_protocol.host.assembler import SensorAssembler
from firmware_protocol.host.counters import REPORTED_HEALTH, LinkCounters
from firmware_protocol.host.cycle_result import CycleResult, StopResult
from firmware_protocol.host.link_config import WIRE_MAX_SPEED_MM_S, LinkConfig
from firmware_protocol.host.robot_state import RobotRecord, RobotStatus
from firmware_protocol.host.robot_frames import RobotFrames
from firmware_protocol.host.robot_trust import SentSeqs
from firmware_protocol.host.signing import Signer
from firmware_protocol.host.speed_limits import MAX_RAMP_INTERVAL_MS, SpeedLimiter
from firmware_protocol.wire.messages import (
    RANGE_BITS, Command, EmergencyStop, Heartbeat, Identity, Message, Odometry, ReceiveCounters, Release,
    SafetyCounters, SensorHigh, SensorLow, SensorReport, Status,
)
from firmware_protocol.wire.schema import RANGE_COUNT
from firmware_protocol.wire.sequence import WINDOW, SeqEvent, seq_distance
from firmware_protocol.wire.vocabulary import CommandFlags, DropReason, SensorStatus, StopReason

__all__ = ["CycleResult", "LinkSession", "MAX_SPEED_MM_S", "StopResult"]

MAX_SPEED_MM_S = WIRE_MAX_SPEED_MM_S
"""Largest wheel speed magnitude a command carries, mm/s (the host sends at most ``LinkConfig.max_speed_mm_s``)."""
_STOP_SPEED = np.zeros(2, np.float32)
_DRIVE = CommandFlags.ENABLE
_HALT = CommandFlags.STOP
_COUNTED = (
    "cycles", "commands_sent", "reports_fresh", "reports_missing", "late_reports", "duplicates", "reordered",
    "seq_gaps", "stale_cycles", "reboots", "watchdog_trips", "transport_errors", "deadline_misses",
    "schedule_overruns", "heartbeats", "rejoins", "faults", "stale_odometry", "speed_limited", "releases_sent",
    "replayed_heartbeats", "junk_heartbeats", "suspected_reboots", "replayed_statuses", "duplicate_ids",
    "emergency_stops", "overtime_reports",
)


_FROM_ROBOTS = frozenset(
    {SensorLow, SensorHigh, SensorReport, Odometry, Heartbeat, Status, Identity, ReceiveCounters, SafetyCounters}
)


def _readonly(array: np.ndarray) -> np.ndarray:
    array.flags.writeable = False
    return array


class LinkSession:
    """The link's bookkeeping for one colony; pure and single-threaded (the caller locks).

    Args:
        config: robots, deadlines, liveness limits, speed limits and the key.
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
        self._deadline_s = 0.0  # the open cycle's, s
        self._waiting = 0
        self._previous_open_s: float | None = None
        self._count = dict.fromkeys(_COUNTED, 0)
        self._health_raised = dict.fromkeys(REPORTED_HEALTH, 0)
        self.sent = SentSeqs()
        self.limiter = SpeedLimiter(robots, config.max_speed_mm_s, config.ramp_mm_s_per_ms)
        self.signer = Signer(config.auth_key)
        self.frames = RobotFrames(self.records, self._count, self._health_raised, self.sent, self._forget_boot)

    # --- start-up -------------------------------------------------------------------------

    def missing_hello(self) -> list[int]:
        """Return the robots no heartbeat has come from yet."""
        return [robot_id for robot_id, record in self.records.items() if record.hello is None]

    def missing_identity(self) -> list[int]:
        """Return the robots no Identity has come from yet."""
        return [robot_id for robot_id, record in self.records.items() if not record.identified]

    def check_hello(self) -> None:
        """Raise for the first robot whose heartbeat is incompatible, or on whose id two unique ids answered.

        Raises:
            VersionMismatchError: another protocol version or schema.
            DuplicateRobotError: two Identity frames with different unique ids on one robot id.
        """
        for record in self.records.values():
            if record.hello is not None:
                record.hello.check_compatible()
        self.frames.check_unique(self.robot_ids)

    def enable(self, robot_ids: Iterable[int] | None = None, now_s: float | None = None) -> None:
        """Drive the robots (all when None) from the next cycle, releasing their latches.

        Each cycle then sends each of them a Release with its newest believed boot id and session
        (first_seq: the cycle's seq) before its command, until a report of that cycle or later
        says its motors are enabled. With ``now_s`` a robot silent until then gets
        ``offline_after_s`` from ``now_s`` to be heard.

        Raises:
            ValueError: a robot id is not in the colony.
            VersionMismatchError: a robot's current boot speaks another protocol or schema.
            DuplicateRobotError: two unique ids answered on a robot's id.
        """
        ids = self.robot_ids if robot_ids is None else tuple(robot_ids)
        unknown = [robot_id for robot_id in ids if robot_id not in self.records]
        if unknown:
            raise SettingError(f"robots {unknown} are not in this link's colony {self.robot_ids}")
        for robot_id in ids:
            hello = self.records[robot_id].hello
            if hello is not None:
                hello.check_compatible()
        self.frames.check_unique(ids)
        self.frames.end_stop()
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

    @property
    def owed(self) -> bool:
        """True while the open cycle still waits for a report a robot owes it: one ENABLED (driven and
        answering lately), whose report of the cycle has not come, and from which the odometry of
        the cycle's seq has not come either (a robot sends it right after the report, so once it is
        in, that report was lost on the way and will not come)."""
        seq = self._open_seq
        if seq is None:
            return False
        for row, robot_id in enumerate(self.robot_ids):
            record = self.records[robot_id]
            if self._fresh[row] or record.status is not RobotStatus.ENABLED:
                continue
            if record.odometry_seq is None or seq_distance(record.odometry_seq, seq) < 0:
                return True
        return False

    def open_cycle(self, speeds_mm_s: np.ndarray, now_s: float) -> tuple[int, list[Message]]:
        """Start a cycle; return its seq and the messages to send, in order.

        Per robot: a Release first while ``enable()`` is releasing it (once its Status is known),
        then one command: the speeds within ``max_speed_mm_s`` and the ramp for a driven robot
        (cuts counted in ``speed_limited``), stop for the others. Signed when the config has a key.

        Raises:
            EncodeError: ``speeds_mm_s`` is not (R, 2) finite numbers within +-32767 mm/s (a
                ValueError, and a ProtocolError like every error of the package).
        """
        speeds = self._checked_speeds(speeds_mm_s)
        self._refresh(now_s)
        seq = self._next_seq
        self._next_seq = (seq + 1) & 0xFFFF
        self._open_seq = seq
        self._deadline_s = now_s + cast(float, self.config.deadline_s)
        self.sent.add(seq)
        self._waiting = len(self.robot_ids)
        for array in (self._ranges, self._fresh, self._no_echo, self._blocked, self._sensor_status):
            array.fill(np.nan if array is self._ranges else 0)
        records = [self.records[robot_id] for robot_id in self.robot_ids]
        driven = np.array([record.driven for record in records])
        releasing = np.array([record.releasing for record in records])
        if self.config.period_s is not None:
            interval_ms = self.config.period_s * 1e3
        else:
            previous = self._previous_open_s
            # The first cycle follows wheels at zero since before start: the longest interval counted.
            interval_ms = MAX_RAMP_INTERVAL_MS if previous is None else min((now_s - previous) * 1e3, MAX_RAMP_INTERVAL_MS)
        self._previous_open_s = now_s
        limited, cut = self.limiter.limit(speeds, driven, releasing, interval_ms)
        self._count["speed_limited"] += cut
        messages: list[Message] = []
        for row, record in enumerate(records):
            if not driven[row]:
                messages.append(self.signer.sign(Command(record.robot_id, seq, _STOP_SPEED, _HALT), record.boot_id))
                continue
            if record.releasing:
                if record.release_seq is None:
                    record.release_seq = seq
                known = record.robot_status
                if known is not None:
                    release = Release(record.robot_id, known.boot_id, known.session, seq)
                    messages.append(self.signer.sign(release, record.boot_id))
                    self._count["releases_sent"] += 1
            messages.append(self.signer.sign(Command(record.robot_id, seq, limited[row], _DRIVE), record.boot_id))
        return seq, messages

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

    # --- emergency stop -------------------------------------------------------------------

    def stop_messages(self, reason: StopReason | int = StopReason.HOST_SHUTDOWN) -> list[Message]:
        """Return one round of an emergency stop: the broadcast stop (the highest CAN priority) first,
        then a stop command (a new seq, signed with a key) to every robot.

        The first round begins the stop: every robot is no longer driven (STOPPED) and each
        robot's believed session is noted; :meth:`stop_result` then says which confirmed. Send a
        round every 20 ms until all did; ``enable()`` ends the stop.
        """
        self.frames.begin_stop()
        seq = self._next_seq
        self._next_seq = (seq + 1) & 0xFFFF
        self.sent.add(seq)
        self._count["emergency_stops"] += 1
        stops: list[Message] = [EmergencyStop(reason)]
        stops.extend(
            self.signer.sign(Command(robot_id, seq, _STOP_SPEED, _HALT), self.records[robot_id].boot_id)
            for robot_id in self.robot_ids
        )
        return stops

    def stop_result(self) -> StopResult:
        """Which robots confirmed the emergency stop in progress (none before one)."""
        confirmed = tuple(r for r in self.robot_ids if self.frames.stopping and self.records[r].stop_confirmed)
        return StopResult(confirmed=confirmed, unconfirmed=tuple(r for r in self.robot_ids if r not in confirmed))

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
        if record is None or kind not in _FROM_ROBOTS:  # a command on the bus is no sign of the robot
            return False
        if kind is SensorLow or kind is SensorHigh or kind is SensorReport:
            if message.seq in self.sent:  # type: ignore[union-attr]
                record.last_heard_s = now_s
            duplicates_before = self.assembler.dropped[DropReason.DUPLICATE]
            report = self.assembler.push(message)  # type: ignore[arg-type]
            self._count["duplicates"] += self.assembler.dropped[DropReason.DUPLICATE] - duplicates_before
            return report is not None and self._report(record, report, now_s)
        if kind is Heartbeat:
            self.frames.heartbeat(record, message, now_s)  # type: ignore[arg-type]
        elif kind is Status:
            self.frames.status(record, message, now_s)  # type: ignore[arg-type]
        elif kind is Identity:
            self.frames.identity(record, message)  # type: ignore[arg-type]
        elif kind is Odometry:
            if message.seq in self.sent:  # type: ignore[union-attr]  # else it answers no command of this host
                record.last_heard_s = now_s
                self._odometry(record, message)  # type: ignore[arg-type]
            else:
                self._count["stale_odometry"] += 1
        elif record.boot_id is not None:
            record.diagnostics.take_counts(message)  # type: ignore[arg-type]
        return False

    def _forget_boot(self, robot_id: int) -> None:
        """The robot rebooted: its sensor halves and wheel travel are of the old boot (travel counts from boot)."""
        self.assembler.forget(robot_id)
        self._travel[self._row[robot_id]] = np.nan

    def _odometry(self, record: RobotRecord, odometry: Odometry) -> None:
        """Take the newest odometry by seq; one older than the newest taken arrived late and is ignored.

        While a reboot is suspected (a new boot's hello, not yet confirmed) odometry is ignored too:
        it may count from the new boot, and read against the old boot's it would look like a drive.
        """
        if record.suspected_boot is not None:
            self._count["stale_odometry"] += 1
            return
        newest = record.odometry_seq
        if newest is not None and seq_distance(odometry.seq, newest) <= 0 and abs(seq_distance(odometry.seq, newest)) < WINDOW:
            self._count["stale_odometry"] += 1
            return
        record.odometry_seq = odometry.seq
        self._travel[self._row[record.robot_id]] = odometry.travel_mm

    def _report(self, record: RobotRecord, report: SensorReport, now_s: float) -> bool:
        row = self._row[record.robot_id]
        newest = record.newest_report_seq
        if report.seq in self.sent and (newest is None or seq_distance(report.seq, newest) > 0):
            record.newest_report_seq = report.seq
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
            record.releasing and record.release_seq is not None and SensorStatus.MOTORS_ENABLED in report.status
            and seq_distance(report.seq, record.release_seq) >= 0
        ):
            record.releasing = False  # late or not, the robot confirms the release took effect
        if SensorStatus.FAULT in report.status and (
            not record.releasing or (record.release_seq is not None and seq_distance(report.seq, record.release_seq) >= 0)
        ):
            self.frames.fault(record)  # in FAULT, or its answer to the Release says the fault is still there
        if not current:
            self._count["late_reports"] += 1
            return False
        if record.driven and not record.releasing and SensorStatus.MOTORS_ENABLED not in report.status:
            record.status = RobotStatus.STOPPED  # latched by something the host did not send
        self._ranges[row] = report.range_mm
        self._no_echo[row] = (report.no_echo & RANGE_BITS) != 0
        self._blocked[row] = (report.blocked & RANGE_BITS) != 0
        self._sensor_status[row] = int(report.status)
        self._fresh[row] = True
        self._count["reports_fresh"] += 1
        self._count["overtime_reports"] += now_s > self._deadline_s
        self._waiting -= 1
        return self._waiting == 0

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
            robots={robot_id: record.diagnostics.snapshot() for robot_id, record in self.records.items()},
        )

