"""The host's side of the speed limits: no command beyond the maximum speed or the ramp.

The firmware enforces the same limits where the motor is; the host never asks for more, so a
robot's own cuts (its ``speed_clamps``/``ramp_clamps``) stay at zero on a sound link. Each
cycle the host clamps each wheel's speed to ``+-max_speed_mm_s`` and to the previous command's
speed ``+- ramp_mm_s_per_ms * period_ms``, in whole mm/s (what a command carries), so the
ramp holds exactly on the wire. A robot not driven, or not yet confirmed released, has its
wheels at zero: its next commands ramp up from zero. Braking is never ramped (a stop is 0 at once).
"""

from __future__ import annotations

import math

import numpy as np

__all__ = ["SpeedLimiter", "MAX_RAMP_INTERVAL_MS"]

MAX_RAMP_INTERVAL_MS = 100.0
"""Unthrottled, the measured time between two cycles counts for the ramp up to this (the
robots' default watchdog: a longer silence stops them anyway), ms; the first cycle counts it."""


_ROUNDING = 1e-6


class SpeedLimiter:
    """Per robot, the previous command's speeds and the clamp of the next.

    Args:
        robots: R.
        max_speed_mm_s: largest magnitude, mm/s.
        ramp_mm_s_per_ms: largest change per ms, mm/s per ms.
    """

    def __init__(self, robots: int, max_speed_mm_s: float, ramp_mm_s_per_ms: float):
        self.max_speed_mm_s = float(max_speed_mm_s)
        self.ramp_mm_s_per_ms = float(ramp_mm_s_per_ms)
        self._previous = np.zeros((robots, 2))

    def limit(self, speeds_mm_s: np.ndarray, driven: np.ndarray, from_zero: np.ndarray, interval_ms: float) -> tuple[np.ndarray, int]:
        """Return the (R, 2) speeds to send and how many robots had a wheel cut.

        Args:
            speeds_mm_s: (R, 2) finite requested speeds, mm/s.
            driven: (R,) bool, robots given speeds (the others get 0).
            from_zero: (R,) bool, driven robots whose wheels are at zero (released but not confirmed).
            interval_ms: time the ramp allows for since the previous command, ms.
        """
        step = self.ramp_mm_s_per_ms * max(0.0, interval_ms)
        top = math.floor(self.max_speed_mm_s)
        previous = np.where((driven & ~from_zero)[:, None], self._previous, 0.0)
        high = np.minimum(np.floor(previous + step + _ROUNDING), top)  # 4.9999999 ms of ramp is 5
        low = np.maximum(np.ceil(previous - step - _ROUNDING), -top)
        wanted = np.rint(speeds_mm_s)
        limited = np.clip(wanted, low, high)
        limited[~driven] = 0.0
        cut = int(np.count_nonzero(driven & (limited != wanted).any(axis=1)))
        self._previous = limited
        return limited, cut
