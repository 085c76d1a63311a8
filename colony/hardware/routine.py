"""The calibration routine: scripted wheel speeds that expose each part of a robot model.

From the arena's start pose (facing a wall at a known distance) a robot drives slowly to the
wall (the range sensors' response over known distances), spins there both ways (heading against
the near wall: the effective wheel base), drives back, then ramps each wheel alone slowly from rest
(its dead band) and steps it through small to large speeds, forward and back (each wheel's gain, offset, dead band, lag and latency, from
its odometry), and last spins in place at the top command speed both ways, long enough for the
wheels to settle through their lag (each wheel's speed limit, where gain x command exceeds it,
from the plateau). Every segment ends at rest, so one segment's lag does not leak into the next's
fit. Speeds are in world units (cells) per second.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from colony import validate
from colony.errors import ConfigError
from colony.sim.robot import RobotSpec

__all__ = ["Segment", "Routine", "calibration_routine", "ROUTINES", "TOP_STEP_S"]

TOP_STEP_S = 3.0
"""How long each full-speed spin lasts, s: a lag of 0.3 s settles within 0.5% in six time constants
(1.8 s), which leaves over a second of plateau."""


@dataclass(frozen=True, slots=True)
class Segment:
    """A stretch of constant (or linearly ramped) wheel speeds.

    Attributes:
        kind: ``rest``, ``approach``, ``retreat``, ``spin``, ``step``, ``ramp`` or ``top`` (what the fit uses it
            for; ``top``: the full-speed spins, always last).
        duration_s: how long, s.
        left, right: wheel speeds, cells/s (at the start, for a ramp).
        left_end, right_end: a ramp's speeds at its end, cells/s (None: constant).
    """

    kind: str
    duration_s: float
    left: float
    right: float
    left_end: float | None = None
    right_end: float | None = None


@dataclass(frozen=True, slots=True)
class Routine:
    """Segments in order at a control period; ``speeds()`` is the (T, 2) command of every cycle."""

    name: str
    segments: tuple[Segment, ...]
    period_s: float

    def cycles(self) -> np.ndarray:
        """(len(segments),) int64 cycles of each segment at ``period_s``."""
        return np.array([max(1, round(s.duration_s / self.period_s)) for s in self.segments], dtype=np.int64)

    def speeds(self) -> np.ndarray:
        """(T, 2) float32 wheel speeds of every cycle, cells/s."""
        parts = []
        for segment, n in zip(self.segments, self.cycles()):
            start = np.array([segment.left, segment.right])
            end = np.array([segment.left if segment.left_end is None else segment.left_end,
                            segment.right if segment.right_end is None else segment.right_end])
            share = np.arange(1, n + 1)[:, None] / n
            parts.append(start + (end - start) * share)
        return np.concatenate(parts).astype(np.float32)

    def kinds(self) -> np.ndarray:
        """(T,) str kind of every cycle's segment."""
        return np.repeat(np.array([s.kind for s in self.segments]), self.cycles())

    def to_json(self) -> dict[str, Any]:
        """What a recording's metadata keeps: the segments with their first cycle."""
        counts = self.cycles()
        starts = np.concatenate([[0], np.cumsum(counts)[:-1]])
        return {
            "name": self.name,
            "period_s": self.period_s,
            "segments": [
                {"kind": s.kind, "first_step": int(first), "steps": int(n), "left": s.left, "right": s.right,
                 **({"left_end": s.left_end, "right_end": s.right_end} if s.left_end is not None else {})}
                for s, first, n in zip(self.segments, starts, counts)
            ],
        }


def calibration_routine(period_s: float, *, wall_cells: float, radius: float = 0.25,
                        top_speed: float = RobotSpec().max_wheel_speed) -> Routine:
    """The routine of the module docstring at ``period_s`` for a start ``wall_cells`` from the wall; the last
    spins command ``top_speed`` cells/s (default: ``RobotSpec.max_wheel_speed``, the largest command a robot takes)."""
    validate.real(period_s, "period_s", above=0)
    validate.real(top_speed, "top_speed", above=0)
    reach = wall_cells - radius - 0.05  # stop a twentieth of a cell short of touching the wall
    if reach <= 0.5:
        raise ConfigError(f"the start is {wall_cells:g} cells from the wall ahead; calibration needs at least "
                          f"{radius + 0.75:g} to approach it")
    approach = 0.5
    rest = 0.6
    segments = [Segment("rest", 1.0, 0.0, 0.0),
                Segment("approach", (reach - 0.5) / approach, approach, approach),
                Segment("approach", 0.5 / 0.2, 0.2, 0.2), Segment("rest", rest, 0.0, 0.0),
                Segment("spin", 3.0, -0.5, 0.5), Segment("rest", rest, 0.0, 0.0),
                Segment("spin", 3.0, 0.5, -0.5), Segment("rest", rest, 0.0, 0.0),
                Segment("retreat", reach / approach, -approach, -approach), Segment("rest", rest, 0.0, 0.0)]
    for wheel in (0, 1):
        ramp = Segment("ramp", 2.0, 0.0, 0.0, 0.4, 0.0) if wheel == 0 else Segment("ramp", 2.0, 0.0, 0.0, 0.0, 0.4)
        segments += [ramp, Segment("rest", rest, 0.0, 0.0)]
        for speed in (0.3, 0.8, 1.5, -0.8):
            pair = (speed, 0.0) if wheel == 0 else (0.0, speed)
            segments += [Segment("step", 1.0, *pair), Segment("rest", rest, 0.0, 0.0)]
    for sign in (1.0, -1.0):
        segments += [Segment("top", TOP_STEP_S, sign * top_speed, -sign * top_speed), Segment("rest", rest, 0.0, 0.0)]
    return Routine("calibrate", tuple(segments), float(period_s))


ROUTINES = ("calibrate",)
"""The routines ``collect_from_robots.py --routine`` runs."""
