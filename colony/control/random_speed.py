"""The paper's random controller, calibrated by simulation: wheel speeds drawn as the rule controller's run (Section IV)."""

from __future__ import annotations

import numpy as np

from colony.control.controllers import RandomController, RuleController
from colony.control.rollout import run
from colony.sim.robot import RobotSpec
from colony.sim.swarm import random_poses
from colony.sim.world import World

__all__ = ["rule_speed_stats", "calibrated_random"]


def rule_speed_stats(
    world: World,
    controller: RuleController | None = None,
    spec: RobotSpec | None = None,
    *,
    num_robots: int = 10,
    steps: int = 1000,
    rng: np.random.Generator,
) -> tuple[float, float]:
    """Mean and standard deviation of the wheel speeds a rule controller commands in ``world``.

    This is how the paper sets its random controller: measured by simulation.
    """
    controller = controller if controller is not None else RuleController()
    poses = random_poses(world, num_robots, rng)
    speeds = run(world, controller, poses, steps, spec).actions
    return float(speeds.mean()), float(speeds.std())


def calibrated_random(
    world: World,
    rule: RuleController | None = None,
    spec: RobotSpec | None = None,
    *,
    num_robots: int = 10,
    steps: int = 1000,
    speed_rng: np.random.Generator,
    draw_rng: np.random.Generator,
) -> RandomController:
    """The random controller whose speeds are N(mean, spread) of the rule controller's in ``world``.

    ``speed_rng`` places the measuring robots, ``draw_rng`` then draws every wheel speed (one
    generator may serve both).
    """
    mean, spread = rule_speed_stats(world, rule, spec, num_robots=num_robots, steps=steps, rng=speed_rng)
    return RandomController(mean, spread, draw_rng)
