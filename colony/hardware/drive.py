"""Who is driven in a cycle of the robots, and with what: the one policy of the hardware env and the collection tool.

A robot is never driven blind. Its wheel speeds of the next command come from the controller
only if this cycle brought a fresh reading of it and the link is driving it (enabled, or stale
but still enabled); every other robot is told to stand still. What the caller shows for a
robot without a fresh reading is its own choice, on the same mask: the hardware env keeps the
robot's last fresh reading as its observation (and says so in its infos), the collection tool
records a row of NaN readings with ``valid = False`` (never zeros, which read as walls).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from colony.hardware.calibration import Calibration
from colony.sim.robot import RobotSpec
from firmware_protocol.host.link import RobotStatus

__all__ = ["DRIVEN", "HALTED", "Drive"]

DRIVEN = frozenset({RobotStatus.ENABLED, RobotStatus.STALE})
"""Robots the link is driving; readings of others (stopped by watchdog, reboot, emergency stop,
silence) are not valid for a controller."""
HALTED = frozenset({RobotStatus.WATCHDOG, RobotStatus.REBOOTED, RobotStatus.REJOINED})
"""Robots stopped until re-enabled. An emergency stop (STOPPED) is never among them: whoever
pressed it decides when the robot moves again; nor is a robot in FAULT: its hardware must be
mended first."""


@dataclass(frozen=True, slots=True)
class Drive:
    """One cycle's readings and who may be driven on them.

    Attributes:
        readings: (R, S) float32 range readings of this cycle, world units; NaN where not ``valid``.
        fresh: (R,) bool, the robot reported in time for this cycle.
        driven: (R,) bool, the link is driving the robot (its status is in :data:`DRIVEN`).
        valid: (R,) bool, ``fresh & driven``: the controller acts on these robots' readings.
    """

    readings: np.ndarray
    fresh: np.ndarray
    driven: np.ndarray
    valid: np.ndarray

    @classmethod
    def of(cls, result: Any, calibration: Calibration, spec: RobotSpec) -> Drive:
        """The policy applied to a link cycle's result (a :class:`firmware_protocol.link.CycleResult`)."""
        fresh = np.asarray(result.fresh, dtype=bool)
        driven = np.array([status in DRIVEN for status in result.status], dtype=bool)
        valid = fresh & driven
        readings = calibration.ranges_from_mm(result.ranges_mm, spec)
        readings[~valid] = np.nan
        return cls(readings, fresh, driven, valid)

    def speeds(self, actions: np.ndarray, spec: RobotSpec) -> np.ndarray:
        """(R, 2) float32 wheel speeds of the next command: ``actions`` clipped to the wheels' limit for
        the valid robots, zero for the others."""
        limit = spec.max_wheel_speed
        out = np.zeros((len(self.valid), 2), dtype=np.float32)
        out[self.valid] = np.clip(np.asarray(actions, dtype=np.float32)[self.valid], -limit, limit)
        return out

    def act(self, controller: Any, spec: RobotSpec) -> np.ndarray:
        """The next command's wheel speeds with ``controller`` acting on the valid robots' readings only."""
        actions = np.zeros((len(self.valid), 2), dtype=np.float32)
        if self.valid.any():
            actions[self.valid] = controller.act(self.readings[self.valid])
        return self.speeds(actions, spec)
