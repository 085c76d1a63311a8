"""Conversion between the simulator's world units and the robots' millimetres."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from colony import validate
from colony.errors import ConfigError
from colony.sim.robot import RobotSpec
from firmware_protocol.host.session import MAX_SPEED_MM_S

__all__ = ["Calibration"]


@dataclass(frozen=True, slots=True)
class Calibration:
    """How long one world unit (one cell) is on the real robots.

    The simulator measures in world units and seconds; the wire carries millimetres. With the
    default 100 mm cells the default robot tops out at 200 mm/s and sees 500 mm.

    Attributes:
        cell_mm: millimetres per world unit.
    """

    cell_mm: float = 100.0

    def __post_init__(self) -> None:
        validate.real(self.cell_mm, "Calibration.cell_mm", above=0)

    def check_top_speed(self, spec: RobotSpec, name: str = "Calibration.cell_mm") -> None:
        """Raise ConfigError, naming ``name``, if the robot's top speed does not fit a command in mm/s."""
        top = spec.max_wheel_speed * self.cell_mm
        if top > MAX_SPEED_MM_S:
            raise ConfigError(
                f"{name} = {self.cell_mm:g} makes the top wheel speed {top:.0f} mm/s, beyond the "
                f"+-{MAX_SPEED_MM_S:.0f} mm/s a command carries; use at most {MAX_SPEED_MM_S / spec.max_wheel_speed:g}"
            )

    def speeds_to_mm_s(self, speeds: np.ndarray) -> np.ndarray:
        """(N, 2) wheel speeds in world units/s -> float64 mm/s."""
        return np.asarray(speeds, dtype=np.float64) * self.cell_mm

    def speeds_from_mm_s(self, speeds_mm_s: np.ndarray) -> np.ndarray:
        """(N, 2) wheel speeds in mm/s -> float32 world units/s."""
        return (np.asarray(speeds_mm_s, dtype=np.float64) / self.cell_mm).astype(np.float32)

    def ranges_from_mm(self, ranges_mm: np.ndarray, spec: RobotSpec) -> np.ndarray:
        """(N, S) ranges in mm -> float32 world units, capped at the robot's ``max_range``.

        NaN (no reading) stays NaN; "no echo" readings, which decode as the longest distance,
        become ``max_range`` as in the simulator.
        """
        cells = np.asarray(ranges_mm, dtype=np.float64) / self.cell_mm
        return np.minimum(cells, spec.max_range).astype(np.float32)

    def ranges_to_mm(self, ranges: np.ndarray) -> np.ndarray:
        """(N, S) ranges in world units -> float32 mm."""
        return (np.asarray(ranges, dtype=np.float64) * self.cell_mm).astype(np.float32)
