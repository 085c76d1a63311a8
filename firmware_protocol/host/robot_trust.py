"""Which of a robot's frames the host believes: heartbeats and statuses judged against what it sent.

A frame that checks out (CRC, layout, version) proves only that somebody once sent it: on CAN
anyone may replay a recorded heartbeat, or put random bytes on a robot's id. The host therefore
takes a robot for rebooted only on evidence an old frame cannot carry: a heartbeat of a new boot
id whose ``last_command_seq`` is one of the sequence numbers this host sent in the last
:data:`RECENT_CYCLES` cycles (the robot took that command, so it is alive in that boot now).

Verdicts on a heartbeat (:func:`judge_heartbeat`):

==========  ===================================================================================
CURRENT     of the trusted boot, its ``last_command_seq`` sent lately and not older than the
            newest seen (or the robot took no command of this host yet): taken.
REBOOT      of a new boot, its ``last_command_seq`` sent lately, newer than the newest the old
            boot's heartbeats carried and not older than the robot's newest sensor report (a
            restarted host counts from its first seq again, so an old recording may carry a
            seq sent lately, but not one that new); or the robot has no trusted boot yet
            (start), or the host sent nothing yet: the new boot is trusted.
SUSPECTED   of a new boot, but no evidence yet (a first hello, state BOOT, or
            ``last_command_seq`` 0): remembered; the robot's next heartbeat after the host's
            commands confirms it (a robot that really rebooted is latched meanwhile anyway).
REPLAYED    compatible, but older than what the robot already said (or of another boot with a
            sequence number the host did not send lately): counted and ignored.
JUNK        another protocol version or schema from a robot already trusted, not fresh: counted
            and ignored (random payloads mostly land here).
==========  ===================================================================================

What no rule here can tell from the truth is a forgery: on classic CAN (no authentication from
robot to host) a sender who copies the host's newest seq off the bus can still make it believe
a reboot. That denies service only: the robot is then not driven, and never moves on it.

A :class:`~firmware_protocol.wire.robot_status.Status` is believed (:func:`status_trusted`) when
it carries the trusted boot id and a session not older than the newest believed: a robot's
session only moves forward within a boot (+1 at every latch).
"""

from __future__ import annotations

import enum
from collections import deque
from typing import TYPE_CHECKING

from firmware_protocol.wire.messages import Heartbeat, Status
from firmware_protocol.wire.sequence import seq_distance
from firmware_protocol.wire.vocabulary import RobotState

if TYPE_CHECKING:
    from firmware_protocol.host.robot_state import RobotRecord

__all__ = ["RECENT_CYCLES", "SentSeqs", "HeartbeatVerdict", "judge_heartbeat", "status_trusted"]

RECENT_CYCLES = 256
"""How many of the newest cycles' sequence numbers count as "sent lately" (5.1 s at 50 Hz)."""


class SentSeqs:
    """The sequence numbers of the host's last ``size`` command rounds (each cycle's seq is new)."""

    __slots__ = ("_order", "_seen")

    def __init__(self, size: int = RECENT_CYCLES):
        self._order: deque[int] = deque(maxlen=size)
        self._seen: set[int] = set()

    def add(self, seq: int) -> None:
        """Note that commands with ``seq`` went out."""
        if len(self._order) == self._order.maxlen:
            self._seen.discard(self._order[0])
        self._order.append(seq)
        self._seen.add(seq)

    @property
    def newest(self) -> int | None:
        """The seq of the newest round sent, or None before one."""
        return self._order[-1] if self._order else None

    def __contains__(self, seq: object) -> bool:
        return seq in self._seen

    def __bool__(self) -> bool:
        return bool(self._order)


class HeartbeatVerdict(enum.Enum):
    """What the host makes of one heartbeat (see the module's table)."""

    CURRENT = "current"
    REBOOT = "reboot"
    SUSPECTED = "suspected"
    REPLAYED = "replayed"
    JUNK = "junk"


def judge_heartbeat(record: RobotRecord, heartbeat: Heartbeat, sent: SentSeqs) -> HeartbeatVerdict:
    """Return the verdict on ``heartbeat`` from ``record``'s robot, given the seqs the host sent lately."""
    if record.boot_id is None:
        return HeartbeatVerdict.REBOOT  # the first heartbeat: start() checks it
    new_boot = heartbeat.boot_id != record.boot_id
    if not sent:  # nothing sent yet: no evidence possible, the newest boot heard is the one to release
        return HeartbeatVerdict.REBOOT if new_boot else HeartbeatVerdict.CURRENT
    seq, newest = heartbeat.last_command_seq, record.newest_heartbeat_seq
    # A new boot took a command after the old boot last spoke: sent lately, newer than the newest
    # seq the old boot's heartbeats carried, and not older than the newest report heard.
    reported = record.newest_report_seq
    evidence = (
        seq in sent and heartbeat.state is not RobotState.BOOT
        and (newest is None or seq_distance(seq, newest) > 0)
        and (reported is None or seq_distance(seq, reported) >= 0)
    )
    if not heartbeat.compatible:
        return HeartbeatVerdict.REBOOT if new_boot and evidence else HeartbeatVerdict.JUNK
    if new_boot:
        if evidence:
            return HeartbeatVerdict.REBOOT
        if heartbeat.state is RobotState.BOOT or seq == 0:
            return HeartbeatVerdict.SUSPECTED
        return HeartbeatVerdict.REPLAYED
    if newest is None:
        return HeartbeatVerdict.CURRENT  # the robot took none of this host's commands yet
    if seq not in sent or seq_distance(seq, newest) < 0:
        return HeartbeatVerdict.REPLAYED
    return HeartbeatVerdict.CURRENT


def status_trusted(record: RobotRecord, status: Status) -> bool:
    """True when ``status`` is of the robot's trusted boot and its session is not older than the newest believed."""
    if record.boot_id is None or status.boot_id != record.boot_id:
        return False
    known = record.robot_status
    return known is None or known.boot_id != status.boot_id or seq_distance(status.session, known.session) >= 0
