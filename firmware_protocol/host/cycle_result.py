"""What the link's operations bring back: a control cycle's :class:`CycleResult` (rows in
``LinkConfig.robot_ids`` order) and an emergency stop's :class:`StopResult`."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from firmware_protocol.errors import SettingError
from firmware_protocol.host.robot_state import RobotStatus
from firmware_protocol.wire.schema import RANGE_COUNT

__all__ = ["CycleResult", "StopResult"]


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


@dataclass(frozen=True, slots=True)
class StopResult:
    """Which robots confirmed an emergency stop: a believed Status since the stop, latched, its
    session not older than the one known before (newer, if the robot was released).

    Attributes:
        confirmed: robot ids that confirmed, in ``LinkConfig.robot_ids`` order.
        unconfirmed: robot ids that did not within the time allowed (they may still have latched:
            the host did not hear it).
    """

    confirmed: tuple[int, ...]
    unconfirmed: tuple[int, ...]

    def __post_init__(self) -> None:
        for name in ("confirmed", "unconfirmed"):
            value = getattr(self, name)
            if type(value) is not tuple or not all(type(item) is int for item in value):
                raise SettingError(f"StopResult.{name} must be a tuple of robot ids, got {value!r}")

    @property
    def all_confirmed(self) -> bool:
        """True when every robot confirmed."""
        return not self.unconfirmed
