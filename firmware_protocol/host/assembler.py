"""Pairs the two classic-CAN halves of each robot's sensor report by sequence number.

A report is published when both halves of the same cycle have arrived, in either order and
however the halves of other cycles interleave with them: a half delayed past its cycle's
partner, or past the next cycle's halves, still pairs (late is not lost; the link decides what
a late report is worth). Halves of different cycles are never mixed. A half waits for its
partner until a half :data:`PAIRING_WINDOW` or more cycles newer arrives; then it is dropped
as UNPAIRED (its partner was lost). A half of a cycle already published, or a repeat of a
waiting half, is dropped as DUPLICATE. A half a window or more behind the robot's newest is
taken as the sender having restarted its count (its older state is dropped as UNPAIRED).
"""

from __future__ import annotations

from collections import Counter
from collections.abc import Iterable

from firmware_protocol.errors import DecodeError
from firmware_protocol.wire.messages import SensorHigh, SensorLow, SensorReport
from firmware_protocol.wire.schema import COLONY_ROBOT_IDS, checked_robot_ids
from firmware_protocol.wire.sequence import SEQ_MODULUS, WINDOW, seq_distance
from firmware_protocol.wire.vocabulary import DropReason

__all__ = ["SensorAssembler", "PAIRING_WINDOW"]

PAIRING_WINDOW = WINDOW
"""Cycles a half waits for its partner, and how many published cycles a robot's duplicates are
recognised over (the sequence tracker's window: 64 cycles, 1.3 s at 50 Hz)."""
_HALF_RANGE = SEQ_MODULUS // 2


class _RobotHalves:
    """One robot's halves waiting for their partners, and the cycles recently published."""

    __slots__ = ("pending", "published", "newest")

    def __init__(self) -> None:
        self.pending: dict[int, SensorLow | SensorHigh] = {}
        self.published: dict[int, None] = {}  # insertion-ordered set, at most PAIRING_WINDOW
        self.newest: int | None = None


class SensorAssembler:
    """Turns a stream of sensor halves (and whole reports) into whole :class:`SensorReport` s.

    Args:
        robot_ids: the colony's robot ids; halves of other robots are dropped as FOREIGN_ROBOT.

    Attributes:
        dropped: halves discarded, by :class:`DropReason`.
        published: reports returned.
    """

    def __init__(self, robot_ids: Iterable[int] = COLONY_ROBOT_IDS):
        self.robot_ids = checked_robot_ids(robot_ids)
        self.dropped: Counter[DropReason] = Counter()
        self.published = 0
        self._robots: dict[int, _RobotHalves] = {}

    def push(self, message: SensorLow | SensorHigh | SensorReport) -> SensorReport | None:
        """Take one sensor message; return the report it completes, or None."""
        if type(message) not in (SensorLow, SensorHigh, SensorReport):
            raise DecodeError(f"SensorAssembler takes sensor messages, got {type(message).__name__}")
        robot_id = message.robot_id
        if robot_id not in self.robot_ids:
            self.dropped[DropReason.FOREIGN_ROBOT] += 1
            return None
        robot = self._robots.get(robot_id)
        if robot is None:
            robot = self._robots[robot_id] = _RobotHalves()
        seq = message.seq
        if seq != robot.newest:
            self._advance(robot, seq)
        if type(message) is SensorReport:
            robot.pending.pop(seq, None)
            return self._publish(robot, message)
        if seq in robot.published:
            self.dropped[DropReason.DUPLICATE] += 1
            return None
        half: SensorLow | SensorHigh = message  # type: ignore[assignment]  # not a whole report, checked above
        partner = robot.pending.get(seq)
        if partner is None:
            robot.pending[seq] = half
            return None
        if type(partner) is type(message):
            self.dropped[DropReason.DUPLICATE] += 1
            return None
        del robot.pending[seq]
        if type(message) is SensorLow:
            return self._publish(robot, SensorReport.from_halves(message, partner))  # type: ignore[arg-type]
        return self._publish(robot, SensorReport.from_halves(partner, message))  # type: ignore[arg-type]

    def waiting(self, robot_id: int) -> tuple[SensorLow | SensorHigh, ...]:
        """Return the halves of ``robot_id`` waiting for their partners, oldest cycle first."""
        robot = self._robots.get(robot_id)
        if robot is None or robot.newest is None:
            return ()
        newest = robot.newest
        return tuple(sorted(robot.pending.values(), key=lambda half: seq_distance(half.seq, newest)))

    def forget(self, robot_id: int) -> None:
        """Drop all state of ``robot_id``, as after it rebooted and restarted its sequence."""
        self._robots.pop(robot_id, None)

    def _advance(self, robot: _RobotHalves, seq: int) -> None:
        """Move the robot's newest cycle to ``seq`` if newer; drop halves a window behind it."""
        newest = robot.newest
        if newest is None:
            robot.newest = seq
            return
        ahead = (seq - newest) % SEQ_MODULUS  # seq_distance, inlined: this runs for every half
        if ahead == 0:
            return
        if ahead >= _HALF_RANGE:
            if SEQ_MODULUS - ahead >= PAIRING_WINDOW:  # far behind everything: the sender restarted its count
                if robot.pending:
                    self.dropped[DropReason.UNPAIRED] += len(robot.pending)
                robot.pending.clear()
                robot.published.clear()
                robot.newest = seq
            return
        robot.newest = seq
        if robot.pending:
            expired = [old for old in robot.pending if (seq - old) % SEQ_MODULUS >= PAIRING_WINDOW]
            for old in expired:
                del robot.pending[old]
                self.dropped[DropReason.UNPAIRED] += 1

    def _publish(self, robot: _RobotHalves, report: SensorReport) -> SensorReport:
        robot.published[report.seq] = None
        if len(robot.published) > PAIRING_WINDOW:
            del robot.published[next(iter(robot.published))]
        self.published += 1
        return report
