"""A deterministic stand-in for the colony's physics: fixed ranges, travel the integral of speeds."""

from __future__ import annotations

import numpy as np


def constant_ranges_mm(num_robots: int) -> np.ndarray:
    """Return (R, 7) float32 ranges, distinct per robot and sensor: 100 * (row + 1) + 10 * sensor."""
    rows = np.arange(num_robots)[:, None]
    return (100.0 * (rows + 1) + 10.0 * np.arange(7)[None, :]).astype(np.float32)


class ConstantPhysics:
    """Implements :class:`firmware_protocol.mock.physics.Physics` with fixed ranges and exact travel."""

    def __init__(self, num_robots: int = 8, dt_s: float = 0.01, ranges_mm: np.ndarray | None = None):
        self.dt_s = dt_s
        self._ranges = constant_ranges_mm(num_robots) if ranges_mm is None else np.asarray(ranges_mm, np.float32)
        self._travel = np.zeros((num_robots, 2))
        self.ticks = 0

    @property
    def num_robots(self) -> int:
        return self._ranges.shape[0]

    def advance(self, speeds_mm_s: np.ndarray) -> None:
        self._travel += np.asarray(speeds_mm_s, np.float64) * self.dt_s
        self.ticks += 1

    def ranges_mm(self) -> np.ndarray:
        return self._ranges.copy()

    def wheel_travel_mm(self) -> np.ndarray:
        return self._travel.copy()
