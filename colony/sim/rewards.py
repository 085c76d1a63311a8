"""The per-step rewards a robot can earn, one compiled home for each (the envs' and ``colony evolve``'s).

``distance``: the path length travelled in the step, world units (0 when the move was refused).
``coverage``: 1 for each step that ends in a grid cell the robot has not been in this episode,
else 0; an episode's return plus 1 (the starting cell) is ``colony evolve``'s ``coverage`` fitness,
the cells visited. ``floreano``: Floreano and Mondada's ``V (1 - sqrt(dv)) (1 - i)`` of the wheel
speeds chosen and the readings they were chosen on (:func:`floreano_term`); an episode's mean is
``colony evolve``'s ``floreano`` fitness. The compiled loops of :mod:`colony.learning.population_loops`
call :func:`floreano_term` and :func:`visit_cell` per robot; :class:`StepReward` batches them for an env.
"""

from __future__ import annotations

import enum
import math

import numba
import numpy as np
from numpy.typing import NDArray

from colony import validate
from colony.memory import check_memory
from colony.sim.robot import RobotSpec
from colony.sim.world import World

__all__ = ["Reward", "StepReward", "floreano_term", "visit_cell"]


class Reward(enum.StrEnum):
    """What an env rewards each step (see the module docstring)."""

    DISTANCE = "distance"
    COVERAGE = "coverage"
    FLOREANO = "floreano"


@numba.njit(cache=True, inline="always")
def floreano_term(left, right, nearest, max_speed, max_range):
    """Floreano and Mondada's per-step fitness ``V (1 - sqrt(dv)) (1 - i)`` of one robot.

    ``V = (left + right) / (2 max_speed)`` (clipped wheel speeds; backwards counts against),
    ``dv = |left - right| / (2 max_speed)`` and ``i = 1 - nearest / max_range``, the nearest
    range reading as a proximity in [0, 1]. Rewards driving fast, straight and away from walls.
    """
    left = min(max(left, -max_speed), max_speed)
    right = min(max(right, -max_speed), max_speed)
    v = (left + right) / (2.0 * max_speed)
    dv = abs(left - right) / (2.0 * max_speed)
    proximity = 1.0 - min(max(nearest / max_range, 0.0), 1.0)
    return v * (1.0 - math.sqrt(dv)) * (1.0 - proximity)


@numba.njit(cache=True, inline="always")
def visit_cell(i, x, y, cell_size, cols, visited):
    """Mark the cell of (x, y) visited by robot i in ``visited`` (N, rows * cols) uint8; 1.0 the first time, else 0.0."""
    cell = int(math.floor(y / cell_size)) * cols + int(math.floor(x / cell_size))
    if visited[i, cell] == 0:
        visited[i, cell] = 1
        return 1.0
    return 0.0


@numba.njit(cache=True)
def _floreano_terms(actions, readings, max_speed, max_range, out):
    for i in range(actions.shape[0]):
        nearest = readings[i, 0]
        for k in range(1, readings.shape[1]):
            if readings[i, k] < nearest:
                nearest = readings[i, k]
        out[i] = floreano_term(actions[i, 0], actions[i, 1], np.float64(nearest), max_speed, max_range)


@numba.njit(cache=True)
def _visit_cells(poses, cell_size, cols, visited, out):
    for i in range(poses.shape[0]):
        out[i] = visit_cell(i, poses[i, 0], poses[i, 1], cell_size, cols, visited)


class StepReward:
    """The chosen reward of one world's N robots, step by step, from the start of an episode.

    Args:
        reward: ``"distance"``, ``"coverage"`` or ``"floreano"`` (:class:`Reward`).
        world: the world the robots are in (its grid counts the cells for ``coverage``).
        poses: (N, 3) float64 starting poses; their cells count as visited.
        spec: the robot (speed limit and range for ``floreano``).
    """

    def __init__(self, reward: Reward | str, world: World, poses: NDArray[np.float64], spec: RobotSpec) -> None:
        self.reward = validate.choice(reward, "reward", Reward)
        self.world = world
        self.spec = spec
        n = len(poses)
        self._visited: NDArray[np.uint8] | None = None
        if self.reward is Reward.COVERAGE:
            check_memory(n * world.solid.size, f"the coverage reward's map of {n} robots")
            self._visited = np.zeros((n, world.solid.size), dtype=np.uint8)
            _visit_cells(np.ascontiguousarray(poses, dtype=np.float64), float(world.cell_size), world.cols,
                         self._visited, np.empty(n))

    def __call__(self, actions: NDArray, readings: NDArray[np.float32], travelled: NDArray[np.float64],
                 poses: NDArray[np.float64]) -> NDArray[np.float64]:
        """(N,) float64 rewards of a step: ``actions`` (N, 2) chosen on ``readings`` (N, S), moving
        ``travelled`` (N,) to ``poses`` (N, 3). For ``distance`` this is ``travelled`` itself."""
        if self.reward is Reward.DISTANCE:
            return travelled
        out = np.empty(len(travelled), dtype=np.float64)
        if self._visited is not None:
            _visit_cells(np.ascontiguousarray(poses, dtype=np.float64), float(self.world.cell_size), self.world.cols,
                         self._visited, out)
        else:
            _floreano_terms(np.ascontiguousarray(actions, dtype=np.float64), np.ascontiguousarray(readings),
                            float(self.spec.max_wheel_speed), float(self.spec.max_range), out)
        return out
