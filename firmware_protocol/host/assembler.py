"""Pairs the two classic-CAN halves of each robot's sensor report by sequence number.

A report is published only when both halves of the same cycle have arrived, in either order;
halves of different cycles are never mixed. A waiting half overtaken by a half of a newer cycle
is dropped as UNPAIRED; so is a half older than the one waiting (by u16 sequence distance), which
never replaces it, so a straggler from an old cycle cannot cost the current cycle its report. A
half of the cycle last published, or a repeat of a waiting half, is dropped as DUPLICATE.
"""

from __future__ import annotations

from collections import Counter
from collections.abc import Iterable

from firmware_protocol.errors import DecodeError
from firmware_protocol.wire.messages import SensorHigh, SensorLow, SensorReport
from firmware_protocol.wire.schema import COLONY_ROBOT_IDS, checked_robot_ids
from firmware_protocol.wire.sequence import seq_distance
from firmware_protocol.wire.vocabulary import DropReason

__all__ = ["SensorAssembler"]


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
        self._waiting: dict[int, SensorLow | SensorHigh] = {}
        self._last_seq: dict[int, int] = {}

    def push(self, message: SensorLow | SensorHigh | SensorReport) -> SensorReport | None:
        """Take one sensor message; return the report it completes, or None."""
        if type(message) not in (SensorLow, SensorHigh, SensorReport):
            raise DecodeError(f"SensorAssembler takes sensor messages, got {type(message).__name__}")
        robot_id = message.robot_id
        if robot_id not in self.robot_ids:
            self.dropped[DropReason.FOREIGN_ROBOT] += 1
            return None
        if type(message) is SensorReport:
            self._waiting.pop(robot_id, None)
            return self._publish(message)
        if self._last_seq.get(robot_id) == message.seq:
            self.dropped[DropReason.DUPLICATE] += 1
            return None
        waiting = self._waiting.get(robot_id)
        if waiting is None:
            self._waiting[robot_id] = message
            return None
        if waiting.seq != message.seq:
            self.dropped[DropReason.UNPAIRED] += 1
            if seq_distance(message.seq, waiting.seq) > 0:  # else the arriving half is the stale one
                self._waiting[robot_id] = message
            return None
        if type(waiting) is type(message):
            self.dropped[DropReason.DUPLICATE] += 1
            return None
        del self._waiting[robot_id]
        if type(message) is SensorLow:
            return self._publish(SensorReport.from_halves(message, waiting))  # type: ignore[arg-type]
        return self._publish(SensorReport.from_halves(waiting, message))  # type: ignore[arg-type]

    def waiting(self, robot_id: int) -> SensorLow | SensorHigh | None:
        """Return the half of ``robot_id`` waiting for its partner, if any."""
        return self._waiting.get(robot_id)

    def forget(self, robot_id: int) -> None:
        """Drop all state of ``robot_id``, as after it rebooted and restarted its sequence."""
        self._waiting.pop(robot_id, None)
        self._last_seq.pop(robot_id, None)

    def _publish(self, report: SensorReport) -> SensorReport:
        self._last_seq[report.robot_id] = report.seq
        self.published += 1
        return report
