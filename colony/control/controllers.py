"""The controller interface and the paper's rule-based and random controllers (Section IV).

A controller is anything with a batched ``act`` method: (N, S) float32 range readings in,
(N, 2) float32 wheel speeds (left, right) out, for any N. The same object drives the
simulator, the PettingZoo env and the physical robots; nothing needs to be inherited.
"""

from __future__ import annotations

import enum
from dataclasses import asdict, dataclass, field
from typing import Any, Protocol, runtime_checkable

import numba
import numpy as np

from colony.control import twin
from colony import validate
from colony.errors import ConfigError

__all__ = ["Controller", "Centre", "RuleController", "RandomController", "check_observations"]


@runtime_checkable
class Controller(Protocol):
    """Maps sensor vectors to wheel speeds, one row per robot (paper equation 1)."""

    def act(self, observations: np.ndarray) -> np.ndarray:
        """(N, S) float32 range readings -> (N, 2) float32 wheel speeds (left, right)."""
        ...


def check_observations(observations: np.ndarray, num_sensors: int | None = None) -> np.ndarray:
    """Return observations as a (N, S) float32 array, refusing other shapes."""
    obs = np.asarray(observations, dtype=np.float32)
    if obs.ndim != 2 or (num_sensors is not None and obs.shape[1] != num_sensors):
        expected = f"(N, {num_sensors})" if num_sensors is not None else "(N, S)"
        raise ConfigError(f"observations must have shape {expected}; got {obs.shape}")
    return obs


class Centre(enum.Enum):
    """Where Rule 1 counts the centre sensor of an odd-sized fan."""

    IGNORE = "ignore"  # neither side
    BOTH = "both"  # half to each side


@dataclass(frozen=True, slots=True)
class RuleController:
    """The paper's two rules.

    Rule 1: each wheel speed is ``gain`` times the sum of the readings on the opposite side
    (left wheel from the right-hand sensors, right wheel from the left-hand ones), so a robot
    veers away from what is near and keeps to the middle of a corridor.
    Rule 2: when the sum of all readings is below ``threshold`` (world units), the right
    wheel is reversed, so a robot that runs into a corner turns on the spot and escapes.

    Defaults, for the default robot (7 sensors, range 5, top speed 2 per second): with
    ``gain = 2 / 15`` the robot reaches exactly top speed when nothing is in range (three
    readings of 5 per side), so it never saturates and always slows near matter. A
    ``threshold`` of 10 (a mean reading of about 1.4 cells) fires Rule 2 at dead ends and in
    corners, where all seven rays are short, but not in corridors of three or more cells,
    where the side rays stay long; a lower threshold lets robots crawl closer to walls before
    turning, and makes Rule-2 situations rarer in short recordings (at 7, four in ten of the
    50-step training sets of a ten-seed sweep of the study held none, and networks trained on
    them could not escape corners). The centre sensor is ignored by Rule 1
    (``Centre.IGNORE``): it sees straight ahead and says nothing about which way to turn;
    Rule 2 still counts it.

    Attributes:
        gain: wheel speed per unit of summed range, 1/s.
        threshold: Rule 2 fires when the total of all readings is below this, world units.
        centre: how Rule 1 treats the centre sensor.
    """

    gain: float = 2.0 / 15.0
    threshold: float = 10.0
    centre: Centre = Centre.IGNORE

    def __post_init__(self) -> None:
        # Plain floats: a numpy float64 gain would make act() multiply in float64, the twin in float32.
        object.__setattr__(self, "gain", validate.real(self.gain, "RuleController.gain", above=0))
        object.__setattr__(self, "threshold", validate.real(self.threshold, "RuleController.threshold", low=0))
        object.__setattr__(self, "centre", validate.choice(self.centre, "RuleController.centre", Centre))

    def act(self, observations: np.ndarray) -> np.ndarray:
        """(N, S) readings -> (N, 2) wheel speeds by Rules 1 and 2."""
        obs = check_observations(observations)
        s = obs.shape[1]
        half = s // 2
        # Sums left to right, sensor by sensor, as the compiled twin adds them (numpy's sum of a
        # row of 8 or more adds pairwise, in another order).
        right_side = _row_sum(obs, range(half))  # sensors 0.. look right of the heading
        left_side = _row_sum(obs, range(s - half, s))
        if s % 2 == 1 and self.centre is Centre.BOTH:
            right_side = right_side + np.float32(0.5) * obs[:, half]
            left_side = left_side + np.float32(0.5) * obs[:, half]
        actions = np.empty((len(obs), 2), dtype=np.float32)
        actions[:, 0] = self.gain * right_side
        actions[:, 1] = self.gain * left_side
        cornered = _row_sum(obs, range(s)) < self.threshold
        actions[cornered, 1] *= -1.0
        return actions

    def params(self) -> dict[str, Any]:
        """Parameters for recordings and reports."""
        out = asdict(self)
        out["centre"] = self.centre.value
        return out

    def twin(self) -> twin.Twin:
        """Rules 1 and 2 compiled, for population loops (:mod:`colony.control.twin`)."""
        params = np.array([np.float32(self.gain), np.float32(self.threshold), float(self.centre is Centre.BOTH)])
        return twin.Twin(twin.compiled(_rule_twin), params)


@numba.njit(cache=True)
def _rule_twin(params, obs, i, scratch):
    """:meth:`RuleController.act` for robot i: float32 sums left to right, as numpy's, bit for bit."""
    gain = np.float32(params[0])
    threshold = np.float32(params[1])
    n_in = obs.shape[1]
    half = n_in // 2
    right_side = np.float32(0.0)
    for k in range(half):
        right_side += obs[i, k]
    left_side = np.float32(0.0)
    for k in range(n_in - half, n_in):
        left_side += obs[i, k]
    if n_in % 2 == 1 and params[2] != 0.0:
        middle = np.float32(0.5) * obs[i, half]
        right_side += middle
        left_side += middle
    total = np.float32(0.0)
    for k in range(n_in):
        total += obs[i, k]
    left = gain * right_side
    right = gain * left_side
    if total < threshold:
        right = -right
    return np.float64(left), np.float64(right)


def _row_sum(obs: np.ndarray, columns: range) -> np.ndarray:
    """(N,) float32 sums of the given columns of each row, added in column order."""
    total = np.zeros(len(obs), dtype=np.float32)
    for k in columns:
        total += obs[:, k]
    return total


@dataclass(slots=True)
class RandomController:
    """Wheel speeds drawn from N(mean, spread**2), independent of the sensors (paper Section IV).

    Each wheel of each robot gets a fresh draw every step. The paper sets the mean to the
    mean wheel speed of the rule controller in Maze World (see
    :func:`colony.control.random_speed.rule_speed_stats`); the default spread is that controller's
    standard deviation of wheel speed there, so the random robots move about as fast and as
    variably as the rule-driven ones, only without regard to what they sense.

    Attributes:
        mean: mean wheel speed, world units per second.
        spread: standard deviation of wheel speed, world units per second.
        rng: the seeded generator every draw comes from.
    """

    mean: float
    spread: float
    rng: np.random.Generator = field(repr=False)

    def __post_init__(self) -> None:
        validate.real(self.mean, "RandomController.mean")
        validate.real(self.spread, "RandomController.spread", low=0)
        if not isinstance(self.rng, np.random.Generator):
            raise ConfigError("RandomController.rng must be a seeded numpy.random.Generator")

    def act(self, observations: np.ndarray) -> np.ndarray:
        """(N, S) readings (ignored but for N) -> (N, 2) random wheel speeds."""
        n = check_observations(observations).shape[0]
        return self.rng.normal(self.mean, self.spread, size=(n, 2)).astype(np.float32)

    def params(self) -> dict[str, Any]:
        """Parameters for recordings and reports."""
        return {"mean": float(self.mean), "spread": float(self.spread)}
