"""Physical parameters of a simulated robot: differential drive and a fan of range sensors."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from colony import validate
from colony.errors import ConfigError

__all__ = ["RobotSpec"]


@dataclass(frozen=True, slots=True)
class RobotSpec:
    """A two-wheel differential-drive robot with forward range sensors (paper Section II).

    Lengths are in world units (1 = one cell by default), times in seconds.

    Attributes:
        wheel_base: distance between the two wheels.
        max_wheel_speed: largest wheel speed; commands are clipped to +/- this value.
        dt: simulation time step.
        num_sensors: number of range sensors.
        sensor_spacing_deg: angle between neighbouring sensors; the fan is centred on the
            heading, so sensor i looks at ``(i - (num_sensors - 1) / 2) * spacing`` degrees,
            counter-clockwise positive (sensor 0 looks right-forward).
        max_range: range reading when nothing solid is within reach.
        radius: disc radius, used only when robots interact.
    """

    wheel_base: float = 0.5
    max_wheel_speed: float = 2.0
    dt: float = 0.1
    num_sensors: int = 7
    sensor_spacing_deg: float = 15.0
    max_range: float = 5.0
    radius: float = 0.25

    def __post_init__(self) -> None:
        for name in ("wheel_base", "max_wheel_speed", "dt", "max_range", "radius"):
            validate.real(getattr(self, name), f"RobotSpec.{name}", above=0)
        validate.integer(self.num_sensors, "RobotSpec.num_sensors", low=1)
        spacing = self.sensor_spacing_deg
        validate.real(spacing, "RobotSpec.sensor_spacing_deg", low=0)
        if (self.num_sensors - 1) * spacing > 360:
            raise ConfigError(
                f"{self.num_sensors} sensors {spacing} degrees apart span more than a full turn"
            )

    @property
    def max_step(self) -> float:
        """Longest path one step can travel, in world units: ``max_wheel_speed * dt``."""
        return self.max_wheel_speed * self.dt

    @property
    def sensor_angles(self) -> np.ndarray:
        """(num_sensors,) float64 sensor directions relative to the heading, in radians."""
        offsets = np.arange(self.num_sensors, dtype=np.float64) - (self.num_sensors - 1) / 2
        return np.deg2rad(offsets * self.sensor_spacing_deg)

    def check_world(self, cell_size: float) -> None:
        """Refuse a robot that could travel a cell length or more in one step (tunnelling)."""
        if self.max_step >= cell_size:
            raise ConfigError(
                f"max_wheel_speed * dt = {self.max_wheel_speed} * {self.dt} = {self.max_step:g} "
                f"world units per step is not shorter than a cell ({cell_size:g}); lower the speed "
                "or the time step so no step can jump over a solid cell"
            )
