"""Poses dead-reckoned from the robots' wheel odometry, each in its own ``odom`` frame."""

from __future__ import annotations

import numpy as np

__all__ = ["DeadReckoning"]

_SLACK_S = 0.1
"""Time added to a step's duration when telling a restart of the odometry (a reboot) from motion, s."""


class DeadReckoning:
    """(R, 3) poses ``x, y, heading`` (world units, radians) integrated from wheel travel since boot.

    A robot's odom frame is where it stood at its first odometry reading, facing +x. Each step's
    travel (the change of its (left, right) reading, mm) moves it along the arc's chord at the
    mid-step heading. A NaN reading moves nothing (the next known one brings the travel since the
    last); a change no robot could drive in the time since its last known reading (twice top
    speed, plus slack) is a restart of the odometry (a reboot counts from zero) and moves nothing.
    """

    def __init__(self, num_robots: int, *, wheel_base: float, mm_per_unit: float, max_speed_mm_s: float) -> None:
        self.wheel_base = float(wheel_base)
        self.mm_per_unit = float(mm_per_unit)
        self.max_speed_mm_s = float(max_speed_mm_s)
        self.poses = np.zeros((num_robots, 3))
        self._last = np.full((num_robots, 2), np.nan)
        self._last_time_s = np.full(num_robots, np.nan)

    def update(self, travel_mm: np.ndarray, time_s: float) -> np.ndarray:
        """Take in (R, 2) travel since boot, mm (NaN unknown), read at ``time_s``; returns a copy of the poses."""
        travel = np.asarray(travel_mm, dtype=np.float64)
        known = np.isfinite(travel).all(axis=1) & np.isfinite(self._last).all(axis=1)
        delta = np.where(known[:, None], travel - np.nan_to_num(self._last), 0.0)
        limit = 2.0 * self.max_speed_mm_s * (time_s - self._last_time_s + _SLACK_S)
        delta[known & (np.abs(delta).max(axis=1) > limit)] = 0.0
        left, right = delta[:, 0] / self.mm_per_unit, delta[:, 1] / self.mm_per_unit
        turn = (right - left) / self.wheel_base
        mid = self.poses[:, 2] + turn / 2.0
        forward = (left + right) / 2.0
        self.poses[:, 0] += forward * np.cos(mid)
        self.poses[:, 1] += forward * np.sin(mid)
        self.poses[:, 2] = np.mod(self.poses[:, 2] + turn + np.pi, 2.0 * np.pi) - np.pi
        have = np.isfinite(travel).all(axis=1)
        self._last[have] = travel[have]
        self._last_time_s[have] = time_s
        return self.poses.copy()
