"""The sim-to-real gap as numbers: one controller in the ideal simulator, a calibrated one and on the robots.

Every run starts the same robots from the same poses in the same world for the same time, and is
measured alike (:class:`RunMetrics`): distance travelled, cells visited and time stuck (confined
to one cell for :data:`STUCK_S`), from poses sampled at every controller decision. The ideal
simulator steps at the controller's own period; the calibrated simulator runs at the robots'
control period with the fitted robot model, the controller evaluated every ``period / control
period`` steps and its speeds held in between, as on the robots.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from colony.control.controllers import Controller
from colony.control.rollout import Trajectory
from colony.errors import ConfigError
from colony.sim.robot import RobotSpec
from colony.sim.robot_model import RobotModel
from colony.sim.swarm import Swarm
from colony.sim.world import World

__all__ = ["RunMetrics", "STUCK_S", "metrics", "simulate", "prediction_error"]

STUCK_S = 10.0
"""A robot confined within one cell of where it is for this long is stuck (100 steps of the simulator's 0.1 s)."""


@dataclass(frozen=True, slots=True)
class RunMetrics:
    """What a run did, per robot.

    Attributes:
        distance: (R,) path length, world units.
        cells: (R,) distinct cells visited.
        stuck_s: (R,) time stuck, s.
    """

    distance: np.ndarray
    cells: np.ndarray
    stuck_s: np.ndarray

    def means(self) -> dict[str, float]:
        return {"distance": float(np.mean(self.distance)), "cells": float(np.mean(self.cells)),
                "stuck_s": float(np.mean(self.stuck_s))}


def metrics(poses: np.ndarray, distance: np.ndarray, decision_s: float, cell_size: float = 1.0) -> RunMetrics:
    """Metrics of (T+1, R, 3) poses sampled every ``decision_s`` and (R,) path lengths."""
    trajectory = Trajectory(poses=poses, travelled=np.zeros((len(poses) - 1, poses.shape[1])),
                            actions=np.zeros((len(poses) - 1, poses.shape[1], 2), dtype=np.float32))
    window = max(1, round(STUCK_S / decision_s))
    stuck = trajectory.stuck_steps(cell_size, window)[1:].sum(axis=0) * decision_s
    return RunMetrics(np.asarray(distance, dtype=np.float64), trajectory.cells_visited(cell_size).astype(np.float64),
                      stuck.astype(np.float64))


def simulate(world: World, controller: Controller, poses: np.ndarray, seconds: float, *, decision_s: float,
             step_s: float, robot_model: RobotModel | tuple[RobotModel, ...] | None = None,
             rng: np.random.Generator | None = None) -> RunMetrics:
    """Run ``controller`` for ``seconds`` on the simulator stepping every ``step_s``, deciding every ``decision_s``
    (a whole number of steps) and holding its speeds in between."""
    ratio = decision_s / step_s
    hold = round(ratio)
    if hold < 1 or abs(ratio - hold) > 1e-6:
        raise ConfigError(f"the controller's period {decision_s:g} s is not a whole number of {step_s:g} s steps")
    decisions = int(round(seconds / decision_s))
    swarm = Swarm(world, poses, RobotSpec(dt=step_s), robot_model=robot_model,
                  rng=rng if rng is not None else np.random.default_rng(0))
    n = swarm.num_robots
    sampled = np.empty((decisions + 1, n, 3))
    sampled[0] = swarm.poses
    distance = np.zeros(n)
    for t in range(decisions):
        actions = np.asarray(controller.act(swarm.sense()), dtype=np.float64)
        for _ in range(hold):
            distance += swarm.step(actions)
        sampled[t + 1] = swarm.poses
    return metrics(sampled, distance, decision_s, world.cell_size)


def prediction_error(predicted: dict[str, float], measured: dict[str, float]) -> dict[str, float]:
    """Relative error of each mean, (predicted - measured) / measured (NaN where the robots' mean is 0)."""
    return {key: (predicted[key] - value) / value if value else math.nan for key, value in measured.items()}
