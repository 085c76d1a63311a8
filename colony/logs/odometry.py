"""Poses dead-reckoned from the robots' wheel odometry, each in its own ``odom`` frame."""

from __future__ import annotations

import numpy as np

__all__ = ["DeadReckoning", "OdomStart"]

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


class OdomStart:
    """Which robots' odom frames lie at their start pose, step by step.

    A robot's odom frame is where it stood at its first odometry reading (:class:`DeadReckoning`);
    that is where it was placed if every wheel speed commanded to it before was zero. Per step,
    :meth:`placed` takes the odometry first, then :meth:`commanded` the speeds chosen in that step
    (sent in the next), as a link cycle has them.
    """

    def __init__(self, known: np.ndarray) -> None:
        """``known``: (R,) bool, the robot's start pose is known."""
        self._open = np.asarray(known, dtype=bool).copy()
        self._moved = np.zeros(len(self._open), dtype=bool)
        self.refused = np.zeros(len(self._open), dtype=bool)
        """(R,) bool: the robot's first odometry reading came after a command to move: its odom frame is not placed."""

    def placed(self, travel_mm: np.ndarray) -> tuple[int, ...]:
        """The robots (indices) whose first odometry reading is this (R, 2) one (NaN: none) and who stood
        still until it."""
        first = self._open & np.isfinite(np.asarray(travel_mm, dtype=np.float64)).all(axis=1)
        self._open &= ~first
        self.refused |= first & self._moved
        return tuple(int(i) for i in np.flatnonzero(first & ~self._moved))

    def commanded(self, speeds: np.ndarray) -> None:
        """Take in the (R, 2) wheel speeds chosen this step; any but zero (NaN too: not known) may move the robot."""
        self._moved |= ~(np.asarray(speeds, dtype=np.float64) == 0.0).all(axis=1)
