"""What the robots say of themselves, taken by the session: heartbeats, statuses, identities, counters.

:class:`RobotFrames` applies :mod:`~firmware_protocol.host.robot_trust`'s verdicts to the robots'
records (a reboot believed only on evidence; replays and junk counted and ignored), keeps each
robot's newest believed :class:`Status` (what a Release carries), its diagnostics, the duplicate
id check, and an emergency stop's confirmations. Pure, like the session that owns it.
"""

from __future__ import annotations

from collections import Counter
from collections.abc import Callable

from firmware_protocol.errors import DuplicateRobotError, VersionMismatchError
from firmware_protocol.host.counters import REPORTED_HEALTH
from firmware_protocol.host.robot_state import RobotRecord, RobotStatus
from firmware_protocol.host.robot_trust import HeartbeatVerdict, SentSeqs, judge_heartbeat, status_trusted
from firmware_protocol.wire.messages import Heartbeat, Identity, Status
from firmware_protocol.wire.schema import PROTOCOL_VERSION
from firmware_protocol.wire.sequence import seq_distance
from firmware_protocol.wire.vocabulary import HealthFlags, RobotState

__all__ = ["RobotFrames"]


class RobotFrames:
    """Takes the robots' own frames into their records.

    Args:
        records: the session's records, by robot id.
        count: the session's counters (by name).
        health_raised: the session's health-flag counts.
        sent: the sequence numbers the host sent lately.
        forget: called with a robot id when it rebooted (its sensor halves are from the old boot).
    """

    def __init__(self, records: dict[int, RobotRecord], count: dict[str, int], health_raised: Counter | dict,
                 sent: SentSeqs, forget: Callable[[int], None]):
        self.records = records
        self._count = count
        self._health_raised = health_raised
        self._sent = sent
        self._forget = forget
        self.stopping = False

    # --- heartbeats -----------------------------------------------------------------------

    def heartbeat(self, record: RobotRecord, heartbeat: Heartbeat, now_s: float) -> None:
        """Take one heartbeat: believed, or counted as replayed, junk or a suspected reboot."""
        self._count["heartbeats"] += 1
        verdict = judge_heartbeat(record, heartbeat, self._sent)
        if verdict is HeartbeatVerdict.REPLAYED:
            self._count["replayed_heartbeats"] += 1
            return
        if verdict is HeartbeatVerdict.JUNK:
            self._count["junk_heartbeats"] += 1
            return
        if verdict is HeartbeatVerdict.SUSPECTED:
            self._count["suspected_reboots"] += 1
            record.suspected_boot = heartbeat.boot_id
            return
        for flag in REPORTED_HEALTH:
            if flag in heartbeat.errors and flag not in record.health:
                self._health_raised[flag] += 1
        record.health = heartbeat.errors
        rebooted = alive = False
        seq, newest = heartbeat.last_command_seq, record.newest_heartbeat_seq
        if verdict is HeartbeatVerdict.REBOOT:
            rebooted = record.boot_id is not None and heartbeat.boot_id != record.boot_id
            self._trust_boot(record, heartbeat)
            alive = True
        elif seq in self._sent and (newest is None or seq_distance(seq, newest) > 0):
            record.newest_heartbeat_seq = seq
            alive = True  # it took a command newer than any it said before: a replay cannot say that
        elif seq == self._sent.newest:
            alive = True  # the host sent nothing since (a pause): the robot's newest is the host's newest
        if alive:
            record.last_heard_s = now_s
            if verdict is HeartbeatVerdict.CURRENT:
                record.suspected_boot = None  # the trusted boot took a newer command: it still runs
        if record.status is RobotStatus.OFFLINE:
            if alive:
                self._rejoin(record, heartbeat, rebooted)
            return
        if rebooted:
            self._count["reboots"] += 1
            self._forget_reports(record)
            record.releasing = False
            if record.status is not RobotStatus.UNKNOWN:
                record.status = RobotStatus.REBOOTED if heartbeat.compatible else RobotStatus.INCOMPATIBLE
            return
        if not heartbeat.compatible and record.status is not RobotStatus.UNKNOWN:
            record.status = RobotStatus.INCOMPATIBLE  # a believed boot speaking another protocol
            return
        if heartbeat.state is RobotState.FAULT and not record.releasing:
            self.fault(record)  # while releasing, a heartbeat may predate the release: its report tells
            return
        watched = record.driven or record.status is RobotStatus.STOPPED
        if HealthFlags.WATCHDOG_TRIPPED in heartbeat.errors and watched and not record.releasing:
            record.status = RobotStatus.WATCHDOG
            self._count["watchdog_trips"] += 1

    def _trust_boot(self, record: RobotRecord, heartbeat: Heartbeat) -> None:
        """Make ``heartbeat``'s boot the trusted one (a Status held for it becomes the robot's)."""
        new_boot = heartbeat.boot_id != record.boot_id
        record.hello = heartbeat
        record.boot_id = heartbeat.boot_id
        record.suspected_boot = None
        seq = heartbeat.last_command_seq
        record.newest_heartbeat_seq = seq if seq in self._sent and heartbeat.state is not RobotState.BOOT else None
        if new_boot:
            held = record.held_status
            record.robot_status = held if held is not None and held.boot_id == heartbeat.boot_id else None
            record.held_status = None
            record.diagnostics.new_boot()
            record.stop_baseline = None  # a new boot starts latched: any latched Status of it confirms

    def _forget_reports(self, record: RobotRecord) -> None:
        self._forget(record.robot_id)
        record.reports.reset()
        record.odometry_seq = None

    def _rejoin(self, record: RobotRecord, heartbeat: Heartbeat, rebooted: bool) -> None:
        """Re-admit an OFFLINE robot heard again, through the checks of ``start()``; it is not driven until enable().

        Its heartbeat must speak this host's protocol and schema (else INCOMPATIBLE, and
        ``enable()`` refuses it); its status then says why it is stopped: REBOOTED (a new boot),
        WATCHDOG (its watchdog tripped while it was unheard), STOPPED (latched otherwise) or REJOINED.
        """
        record.hello = heartbeat  # the checks and enable() look at the robot as it is now
        record.releasing = False
        if rebooted:
            self._count["reboots"] += 1
            self._forget_reports(record)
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

    def fault(self, record: RobotRecord) -> None:
        """The robot says it is in FAULT: never driven until enable() and its confirmation."""
        record.releasing = False
        if record.status not in (RobotStatus.FAULT, RobotStatus.UNKNOWN, RobotStatus.OFFLINE, RobotStatus.INCOMPATIBLE):
            record.status = RobotStatus.FAULT
            self._count["faults"] += 1

    # --- statuses, identities, counters ---------------------------------------------------

    def status(self, record: RobotRecord, status: Status, now_s: float) -> None:
        """Take a Status: believed (the robot's newest), held for a boot not trusted yet, or replayed."""
        if status_trusted(record, status):
            record.robot_status = status  # no sign of life: a replay of the newest Status would pass
            record.diagnostics.take_counts(status)
            if self.stopping and not record.stop_confirmed and status.latched:
                baseline = record.stop_baseline
                if baseline is None:
                    record.stop_confirmed = True
                else:
                    ahead = seq_distance(status.session, baseline[0])
                    record.stop_confirmed = ahead >= 0 if baseline[1] else ahead > 0
        elif record.boot_id is None or status.boot_id == record.suspected_boot:
            record.held_status = status
        else:
            self._count["replayed_statuses"] += 1

    def identity(self, record: RobotRecord, identity: Identity) -> None:
        """Take an Identity of this protocol version (others are ignored: junk, or firmware the
        heartbeat check refuses anyway). A second unique id on the id, heard twice (a random
        frame does not repeat; a second robot does), stops driving the robot (INCOMPATIBLE);
        ``start()`` refuses it heard once."""
        if identity.protocol_version != PROTOCOL_VERSION:
            return
        record.identified = True
        heard = record.diagnostics.take_identity(identity)
        if not heard:
            return
        self._count["duplicate_ids"] += 1
        if heard >= 2 and record.status is not RobotStatus.UNKNOWN:
            record.releasing = False
            record.status = RobotStatus.INCOMPATIBLE

    def check_unique(self, robot_ids: tuple[int, ...]) -> None:
        """Raise :class:`DuplicateRobotError` for the first of ``robot_ids`` two unique ids answered on."""
        for robot_id in robot_ids:
            diagnostics = self.records[robot_id].diagnostics.snapshot()
            if diagnostics.other_unique_ids:
                ids = (diagnostics.unique_id, *diagnostics.other_unique_ids)
                shown = " and ".join(f"{unique:#010x}" for unique in ids)
                raise DuplicateRobotError(
                    f"two robots answer on robot id {robot_id}: unique ids {shown}; give each robot its own id "
                    "(reflash one) before starting",
                    robot_id=robot_id, unique_ids=tuple(int(u) for u in ids if u is not None),
                )

    # --- emergency stop -------------------------------------------------------------------

    def begin_stop(self) -> None:
        """An emergency stop goes out: note each robot's believed session, stop driving every robot."""
        if self.stopping:
            return
        self.stopping = True
        for record in self.records.values():
            known = record.robot_status
            record.stop_baseline = None if known is None else (known.session, known.latched)
            record.stop_confirmed = False
            record.releasing = False
            if record.driven:
                record.status = RobotStatus.STOPPED

    def end_stop(self) -> None:
        """The emergency stop is over (confirmed or timed out); enable() may release the robots again."""
        self.stopping = False
