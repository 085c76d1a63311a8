"""The link's configuration: robots, control period, deadlines, liveness limits and the bus budget.

The bus budget assumes worst-case classic CAN frames of :data:`WORST_CASE_FRAME_BITS` bits (an
8-byte data frame with 11-bit identifier, maximal bit stuffing and interframe space). Per
control cycle a colony of R robots puts R commands, 2R sensor halves and R odometry frames on
the bus, and every robot adds one heartbeat per ``heartbeat_s``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from .schema import COLONY_ROBOT_IDS, MAX_ROBOT_ID

__all__ = ["LinkConfig", "WORST_CASE_FRAME_BITS", "UNTHROTTLED_DEADLINE_S", "DEADLINE_FRACTION"]

WORST_CASE_FRAME_BITS = 135
UNTHROTTLED_DEADLINE_S = 0.005
DEADLINE_FRACTION = 0.8
"""Default deadline as a fraction of the period: reports must be in before 80% of it has passed."""
_FRAMES_PER_ROBOT_AND_CYCLE = 4  # command, sensor low, sensor high, odometry


def _positive(name: str, value: object) -> None:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value) or value <= 0:
        raise ValueError(f"LinkConfig.{name} must be a finite number > 0, got {value!r}")


@dataclass(frozen=True, slots=True)
class LinkConfig:
    """How the link drives the colony.

    Attributes:
        robot_ids: the robots, in the order of the rows of every (R, ...) array.
        period_s: control period, s (default 50 Hz); None runs cycles back to back.
        deadline_s: how long a cycle waits for reports after sending its commands, s; default
            0.8 * period_s, or 5 ms unthrottled.
        stale_after: consecutive cycles without a fresh report after which a robot is STALE.
        offline_after_s: silence (no frame at all) after which a robot is OFFLINE, s.
        hello_timeout_s: how long ``start()`` waits for every robot's heartbeat, s.
        bitrate: CAN bit rate, bit/s (for the bus budget).
        max_bus_load: largest fraction of the bit rate the control loop may use.
        heartbeat_s: the robots' heartbeat period, s (for the bus budget).
        first_seq: sequence number of the first cycle (0..65535).
    """

    robot_ids: tuple[int, ...] = tuple(COLONY_ROBOT_IDS)
    period_s: float | None = 0.02
    deadline_s: float | None = None
    stale_after: int = 3
    offline_after_s: float = 0.5
    hello_timeout_s: float = 2.0
    bitrate: int = 1_000_000
    max_bus_load: float = 0.5
    heartbeat_s: float = 0.1
    first_seq: int = 0

    def __post_init__(self) -> None:
        ids = tuple(self.robot_ids)
        bad = [i for i in ids if type(i) is not int or not 1 <= i <= MAX_ROBOT_ID]
        if not ids or bad or len(set(ids)) != len(ids):
            raise ValueError(
                f"LinkConfig.robot_ids must be distinct ints in 1..{MAX_ROBOT_ID}, at least one; got {self.robot_ids!r}"
            )
        object.__setattr__(self, "robot_ids", ids)
        if self.period_s is not None:
            _positive("period_s", self.period_s)
        if self.deadline_s is None:
            default = UNTHROTTLED_DEADLINE_S if self.period_s is None else DEADLINE_FRACTION * self.period_s
            object.__setattr__(self, "deadline_s", default)
        _positive("deadline_s", self.deadline_s)
        if self.period_s is not None and self.deadline_s > self.period_s:
            raise ValueError(
                f"LinkConfig.deadline_s = {self.deadline_s} s is longer than period_s = {self.period_s} s; "
                "reports must be in before the next cycle starts"
            )
        if type(self.stale_after) is not int or self.stale_after < 1:
            raise ValueError(f"LinkConfig.stale_after must be an int >= 1 (cycles), got {self.stale_after!r}")
        for name in ("offline_after_s", "hello_timeout_s", "heartbeat_s"):
            _positive(name, getattr(self, name))
        if type(self.bitrate) is not int or self.bitrate <= 0:
            raise ValueError(f"LinkConfig.bitrate must be an int > 0 (bit/s), got {self.bitrate!r}")
        _positive("max_bus_load", self.max_bus_load)
        if self.max_bus_load > 1:
            raise ValueError(f"LinkConfig.max_bus_load must be at most 1, got {self.max_bus_load!r}")
        if type(self.first_seq) is not int or not 0 <= self.first_seq <= 0xFFFF:
            raise ValueError(f"LinkConfig.first_seq must be an int in 0..65535, got {self.first_seq!r}")
        if self.period_s is not None and self.bus_load > self.max_bus_load:
            raise ValueError(
                f"a period of {self.period_s * 1e3:.3g} ms ({1 / self.period_s:.4g} Hz) for {len(ids)} robots "
                f"loads the bus to {self.bus_load:.0%} of {self.bitrate} bit/s "
                f"({self.cycle_bits} bits per cycle of {WORST_CASE_FRAME_BITS}-bit frames plus heartbeats), "
                f"over max_bus_load = {self.max_bus_load:.0%}; the lowest allowed period is "
                f"{self.min_period_s * 1e3:.3g} ms ({1 / self.min_period_s:.4g} Hz)"
            )

    @property
    def num_robots(self) -> int:
        """Number of robots R."""
        return len(self.robot_ids)

    @property
    def cycle_bits(self) -> int:
        """Worst-case bits of the frames one control cycle puts on the bus, heartbeats excluded."""
        return _FRAMES_PER_ROBOT_AND_CYCLE * self.num_robots * WORST_CASE_FRAME_BITS

    @property
    def heartbeat_bits_per_s(self) -> float:
        """Worst-case bit rate of the robots' heartbeats, bit/s."""
        return self.num_robots * WORST_CASE_FRAME_BITS / self.heartbeat_s

    @property
    def bus_load(self) -> float:
        """Worst-case fraction of the bit rate the loop uses at ``period_s`` (0 when unthrottled)."""
        if self.period_s is None:
            return 0.0
        return (self.cycle_bits / self.period_s + self.heartbeat_bits_per_s) / self.bitrate

    @property
    def min_period_s(self) -> float:
        """The shortest period that keeps the bus load within ``max_bus_load``, s."""
        budget = self.max_bus_load * self.bitrate - self.heartbeat_bits_per_s
        return math.inf if budget <= 0 else self.cycle_bits / budget
