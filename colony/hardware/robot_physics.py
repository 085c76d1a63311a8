"""A robot model's actuators and sensors, batched over robots: what makes a mock robot not the simulator.

Per robot and wheel, a command (cells/s) reaches the motor ``latency`` cycles late, is zero inside
the dead band, else ``gain * command + offset * sign(command)`` within the speed limit, and the
wheel follows it with a first-order lag of time constant ``lag_s``. The robot turns as if its
wheels were ``wheel_base`` apart (slip in turns makes it wider than the drawing). A range sensor
at true distance ``d`` (cells) reads ``scale * d ** exponent + bias`` plus Gaussian noise, the
value at ``dead_zone`` when closer than that, at most ``ceiling``, and with probability
``dropout`` nothing (the robot's longest distance, as a sensor without echo).

The parameters are (R,) or (R, 2) arrays of :class:`ModelArrays`, one row per robot.
"""

from __future__ import annotations

from dataclasses import dataclass, fields

import numpy as np

__all__ = ["ModelArrays", "ActuatorState", "actuate", "read_sensors", "sensor_curve"]


@dataclass(frozen=True, slots=True)
class ModelArrays:
    """Per-robot model parameters, robots along the first axis.

    Attributes:
        gain, offset, dead_band, lag_s, max_speed: (R, 2) per wheel (left, right); cells/s except
            ``gain`` (1) and ``lag_s`` (s).
        latency: (R,) int64 control cycles a command waits before it reaches the motors.
        wheel_base: (R,) effective wheel base, cells.
        scale, exponent, bias, noise, dead_zone, ceiling, dropout: (R,) the range sensors' response
            (cells; ``exponent`` and ``scale`` 1, ``dropout`` a probability).
    """

    gain: np.ndarray
    offset: np.ndarray
    dead_band: np.ndarray
    lag_s: np.ndarray
    max_speed: np.ndarray
    latency: np.ndarray
    wheel_base: np.ndarray
    scale: np.ndarray
    exponent: np.ndarray
    bias: np.ndarray
    noise: np.ndarray
    dead_zone: np.ndarray
    ceiling: np.ndarray
    dropout: np.ndarray

    @property
    def num_robots(self) -> int:
        return int(self.latency.shape[0])

    def row(self, i: int) -> ModelArrays:
        """Robot ``i`` alone, as a one-robot ModelArrays."""
        return ModelArrays(**{f.name: getattr(self, f.name)[i:i + 1] for f in fields(self)})


@dataclass(slots=True)
class ActuatorState:
    """What the actuators remember between cycles: the commands in flight and the wheels' speeds.

    Attributes:
        queue: (R, L + 1, 2) commands of the last L + 1 cycles, newest first, cells/s.
        wheels: (R, 2) wheel speeds now, cells/s.
    """

    queue: np.ndarray
    wheels: np.ndarray

    @classmethod
    def at_rest(cls, model: ModelArrays) -> ActuatorState:
        depth = int(model.latency.max(initial=0)) + 1
        return cls(np.zeros((model.num_robots, depth, 2)), np.zeros((model.num_robots, 2)))


def actuate(model: ModelArrays, state: ActuatorState, commands: np.ndarray, dt_s: float) -> np.ndarray:
    """Take (R, 2) commanded wheel speeds (cells/s) for one cycle of ``dt_s``; returns (R, 2) wheel speeds.

    ``state`` is updated in place.
    """
    queue = state.queue
    queue[:, 1:] = queue[:, :-1]
    queue[:, 0] = commands
    rows = np.arange(model.num_robots)
    delayed = queue[rows, model.latency]  # (R, 2)
    target = np.where(np.abs(delayed) <= model.dead_band, 0.0,
                      model.gain * delayed + model.offset * np.sign(delayed))
    target = np.clip(target, -model.max_speed, model.max_speed)
    lag = np.asarray(model.lag_s, dtype=np.float64)
    alpha = np.where(lag > 0, -np.expm1(-dt_s / np.maximum(lag, 1e-12)), 1.0)
    state.wheels = state.wheels + alpha * (target - state.wheels)
    return state.wheels


def nominal_wheels(model: ModelArrays, wheels: np.ndarray, wheel_base: float) -> np.ndarray:
    """(R, 2) wheel speeds that move a robot of the simulator's ``wheel_base`` as ``wheels`` move this one."""
    v = 0.5 * (wheels[:, 0] + wheels[:, 1])
    half = 0.5 * (wheels[:, 1] - wheels[:, 0]) * (wheel_base / model.wheel_base)
    return np.stack([v - half, v + half], axis=1)


def sensor_curve(model: ModelArrays, distance: np.ndarray) -> np.ndarray:
    """(R, S) noiseless readings at (R, S) true distances, cells: the response, dead zone and ceiling."""
    d = np.maximum(np.asarray(distance, dtype=np.float64), model.dead_zone[:, None])
    reading = model.scale[:, None] * d ** model.exponent[:, None] + model.bias[:, None]
    return np.clip(reading, 0.0, model.ceiling[:, None])


def read_sensors(model: ModelArrays, distance: np.ndarray, max_range: float, rng: np.random.Generator) -> np.ndarray:
    """(R, S) float64 readings at true distances, noise and dropouts drawn from ``rng``, cells."""
    reading = sensor_curve(model, distance)
    reading = reading + model.noise[:, None] * rng.standard_normal(reading.shape)
    reading = np.clip(reading, 0.0, model.ceiling[:, None])
    dropped = rng.random(reading.shape) < model.dropout[:, None]
    return np.where(dropped, max_range, reading)
