"""Learning curves: a learner's controller at checkpoints of its training, measured in held-out layouts.

A point is ``[agent_steps, distance, cells, stuck_fraction]``: the experience the learner had
used by then (its own budget's unit: env agent-steps for evolution and PPO, demonstration
agent-steps for the paper's network) and the mean distance (world units), cells visited and
fraction of steps stuck of its controller's robots in :data:`CURVE_LAYOUTS` layouts of the
training world that no learner trains in, for the training world's test steps. The robots are
the study's test robots: its robot model (the mean), sensor and actuator noise and interaction.
Every learner of a replicate meets the same layouts, poses and noise draws, so their curves are
comparable point by point.
"""

from __future__ import annotations

import zlib
from dataclasses import dataclass
from typing import Any

import numpy as np

from colony.control.controllers import Controller
from colony.control.rollout import run_side_by_side
from colony.sim.robot import RobotSpec
from colony.sim.swarm import random_poses
from colony.sim.world import World
from colony.sim.worldgen import make_world

__all__ = ["CURVE_LAYOUTS", "CurveCases", "curve_cases", "curve_point", "checkpoints", "CURVE_COLUMNS"]

CURVE_LAYOUTS = 2
"""Held-out layouts of the training world each curve point is measured in."""
CURVE_COLUMNS = ("agent_steps", "distance", "cells", "stuck_fraction")
"""The columns of a curve point."""


@dataclass(frozen=True, slots=True)
class CurveCases:
    """The held-out layouts, the (R, 3) starting poses in each and the steps a curve point runs, and the robots:
    ``robot_model`` (a model or None, the ideal robot), noise (cells, cells/s) drawn from ``noise_seeds``
    (one per layout, the same stream at every point) and ``interact``."""

    cases: tuple[tuple[World, np.ndarray], ...]
    steps: int
    robot_model: Any = None
    sensor_noise: float = 0.0
    actuator_noise: float = 0.0
    interact: bool = False
    noise_seeds: tuple[np.random.SeedSequence, ...] = ()


def curve_cases(training_world: World, world_size: int, robots: int, steps: int, *, robot_model: Any = None,
                sensor_noise: float = 0.0, actuator_noise: float = 0.0, interact: bool = False) -> CurveCases:
    """:data:`CURVE_LAYOUTS` new layouts of the training world's kind, seeded from its layout (as the held-out
    action error's layout is, on a stream of its own), with ``robots`` random poses each; the robots as given."""
    seed = np.random.SeedSequence([zlib.crc32(training_world.solid.tobytes()), 3])
    cases, noise = [], []
    for child in seed.spawn(CURVE_LAYOUTS):
        world_seq, pose_seq, noise_seq = child.spawn(3)
        world = make_world(training_world.name, world_size, seed=np.random.default_rng(world_seq))
        separation = 2.0 * RobotSpec().radius if interact else 0.0  # interacting discs start apart, as the tests'
        cases.append((world, random_poses(world, robots, np.random.default_rng(pose_seq), min_separation=separation)))
        noise.append(noise_seq)
    return CurveCases(tuple(cases), steps, robot_model, sensor_noise, actuator_noise, interact, tuple(noise))


def curve_point(agent_steps: int, controller: Controller, cases: CurveCases) -> list[float]:
    """``[agent_steps, distance, cells, stuck_fraction]`` of ``controller`` over ``cases`` (robot means)."""
    distance, cells, stuck = [], [], []
    for k, (world, poses) in enumerate(cases.cases):
        rng = np.random.default_rng(cases.noise_seeds[k]) if cases.noise_seeds else None
        trajectory, = run_side_by_side(world, [controller], poses[None], cases.steps,
                                       sensor_noise=cases.sensor_noise, actuator_noise=cases.actuator_noise,
                                       interact=cases.interact, rng=rng, robot_model=cases.robot_model)
        distance.append(trajectory.distance.mean())
        cells.append(trajectory.cells_visited(world.cell_size).mean())
        stuck.append(trajectory.stuck_fraction(world.cell_size).mean())
    return [float(agent_steps), float(np.mean(distance)), float(np.mean(cells)), float(np.mean(stuck))]


def checkpoints(budget: int, points: int, first: int = 1) -> list[int]:
    """``points`` budgets from ``first`` to ``budget``, evenly spaced on a log scale, rounded and distinct."""
    if points <= 1:
        return [budget]
    grid = np.geomspace(max(first, 1), budget, points)
    out: list[int] = sorted({int(round(x)) for x in grid})
    out[-1] = budget
    return out

