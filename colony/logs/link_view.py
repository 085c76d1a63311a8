"""The link's view of each robot as numbers a recording keeps (its ``link`` column), and the host clock."""

from __future__ import annotations

import time
from typing import Any

import numpy as np

__all__ = ["LINK_FIELDS", "HostClock", "link_rows", "link_statuses"]

LINK_FIELDS = (
    "status", "health", "cycles", "reports_missing", "late_reports", "dropped", "bus_errors", "deadline_misses",
    "schedule_overruns", "watchdog_trips", "reboots", "rejoins", "faults", "speed_limited",
)
"""What a ``link`` row holds, in order: the robot's link status (its index in :func:`link_statuses`),
the health flags of its latest heartbeat (``HealthFlags`` bits), then the link's counters
(:class:`firmware_protocol.host.counters.LinkCounters`, ``dropped`` their total) after the cycle."""


def link_statuses() -> tuple[str, ...]:
    """The link statuses (``RobotStatus`` values) by the code a ``link`` row's ``status`` holds."""
    from firmware_protocol.host.robot_state import RobotStatus  # loaded only by those who drive robots

    return tuple(status.value for status in RobotStatus)


def link_rows(result: Any, counters: Any) -> np.ndarray:
    """(R, len(LINK_FIELDS)) float64 of a cycle (a :class:`~firmware_protocol.host.link.CycleResult`)
    and the link's counters after it (a :class:`~firmware_protocol.host.counters.LinkCounters`)."""
    codes = {status: code for code, status in enumerate(link_statuses())}
    rows = np.empty((len(result.status), len(LINK_FIELDS)))
    rows[:, 0] = [codes[status.value] for status in result.status]
    rows[:, 1] = np.asarray(result.health, dtype=np.float64)
    rows[:, 2:] = [float(counters.dropped_total if name == "dropped" else getattr(counters, name))
                   for name in LINK_FIELDS[2:]]
    return rows


class HostClock:
    """The link's monotonic seconds as the host's wall clock (s since the Unix epoch), offset taken once,
    so a run's times are placed in the world and never run backwards within it."""

    def __init__(self) -> None:
        self.offset_s = time.time() - time.monotonic()

    def __call__(self, monotonic_s: float) -> float:
        """The wall-clock time of a :func:`time.monotonic` reading (a cycle's ``started_s``)."""
        return monotonic_s + self.offset_s
