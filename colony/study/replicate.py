"""One replicate: one seed of one variant, from world layouts to per-robot test results.

A task generates its worlds, records the rule controller in the training world (the paper's
50 steps, or until the coverage rule is met), trains every learned controller on those
examples, measures the random controller's speed from the rule controller in the training
world (Section IV), and runs every controller in every world from starting poses shared by
all controllers of that world (Section V). It returns plain JSON values only, so a task's
result can be written to disk, sent between processes and compared bit for bit.

Seeding: the task's :class:`numpy.random.SeedSequence` is ``SeedSequence(seed)``; its
children, in order, seed the layouts, the recording poses, the random controller's speed
measurement, its draws, the test poses, the noise, and the unseen layouts. A learner's seed
comes from ``SeedSequence(seed, spawn_key=(1, crc32(name)))``, so adding a learner changes
no other controller's result.
"""

from __future__ import annotations

import time
import zlib
from dataclasses import dataclass
from typing import Any

import numpy as np

from colony.control.controllers import Controller, RandomController, RuleController
from colony.control.rollout import Trajectory, run_side_by_side
from colony.sim.robot import RobotSpec
from colony.sim.robot_model import RobotModel
from colony.sim.swarm import Swarm, random_poses
from colony.sim.world import World
from colony.sim.worldgen import WORLD_NAMES, WorldName, make_world
from colony.study.config import Layouts, StudyConfig
from colony.study.controllers import entry
from colony.study.learners import LearningInput

__all__ = ["Recording", "task_worlds", "record", "run_task", "robot_model", "TASK_FORMAT", "MEASURES"]

TASK_FORMAT = 2
"""Version of the task result layout written to a study's folder (2: the behaviour measures)."""

MEASURES = ("distance", "stuck", "cells", "displacement", "first_stuck", "stuck_fraction", "turning")
"""What a task keeps of every robot of every run, (repetitions x robots) lists each (see :func:`run_task`)."""


@dataclass(frozen=True, slots=True)
class Recording:
    """The training set one replicate recorded: (N, 7) readings, (N, 2) wheel speeds, steps taken."""

    observations: np.ndarray
    actions: np.ndarray
    steps: int
    corner_escapes: int


def _seeds(seed: int) -> dict[str, np.random.SeedSequence]:
    names = ("layouts", "recording", "speed", "random", "poses", "noise", "unseen")
    return dict(zip(names, np.random.SeedSequence(seed).spawn(len(names))))


def _rng(seq: np.random.SeedSequence) -> np.random.Generator:
    return np.random.default_rng(seq)


def task_worlds(config: StudyConfig, seed: int) -> tuple[World, dict[WorldName, World]]:
    """The training world and the test worlds by name of one seed."""
    seeds = _seeds(seed)
    layouts = {w: make_world(w, config.world_size, seed=_rng(s)) for w, s in zip(WORLD_NAMES, seeds["layouts"].spawn(3))}
    train_world = layouts[config.train_world]
    if config.test_layouts is Layouts.TRAINING:
        return train_world, layouts
    unseen = {w: make_world(w, config.world_size, seed=_rng(s)) for w, s in zip(WORLD_NAMES, seeds["unseen"].spawn(3))}
    return train_world, unseen


def _start_poses(world: World, n: int, rng: np.random.Generator, config: StudyConfig, spec: RobotSpec) -> np.ndarray:
    separation = 2.0 * spec.radius if config.interact else 0.0
    return random_poses(world, n, rng, min_separation=separation)


def record(
    world: World, rule: RuleController, spec: RobotSpec, config: StudyConfig, rng: np.random.Generator
) -> Recording:
    """Drive ``config.robots`` rule-controlled robots in ``world`` and keep every (reading, action) pair.

    Records ``train_steps`` steps, then, while fewer than ``min_corner_escapes`` examples have
    Rule 2 firing, goes on step by step up to ``max_record_steps``. Noise, when set, is the
    same as in the tests: the readings recorded are the noisy ones the robot acted on.
    """
    swarm = Swarm(world, _start_poses(world, config.robots, rng, config, spec), spec,
                  interact=config.interact, sensor_noise=config.sensor_noise, rng=rng,
                  robot_model=robot_model(config))
    xs, ys = [], []
    escapes = 0
    steps = 0
    while steps < config.train_steps or (escapes < config.min_corner_escapes and steps < config.max_record_steps):
        obs = swarm.sense()
        actions = rule.act(obs)
        xs.append(obs)
        ys.append(actions)
        escapes += int((obs.sum(axis=1) < rule.threshold).sum())
        if config.actuator_noise > 0:
            actions = actions + rng.normal(0.0, config.actuator_noise, size=actions.shape)
        swarm.step(actions)
        steps += 1
    x = np.concatenate(xs).astype(np.float64)
    y = np.concatenate(ys).astype(np.float64)
    return Recording(observations=x, actions=y, steps=steps, corner_escapes=escapes)


def robot_model(config: StudyConfig) -> RobotModel | None:
    """The robots a study records and tests on (the model's mean); None for the ideal robot."""
    return config.test_robot_model


def _learner_seed(seed: int, name: str) -> int:
    sequence = np.random.SeedSequence(seed, spawn_key=(1, zlib.crc32(name.encode())))
    return int(sequence.generate_state(1)[0])


def _measures(trajectory: Trajectory, cell_size: float, shape: tuple[int, int], window: int) -> dict[str, Any]:
    """Every robot's :data:`MEASURES` as (repetitions x robots) lists, and the commanded speeds' mean and spread.

    ``window``: the steps without leaving a cell that make a robot stuck (``stuck_window``).
    """
    values = {
        "distance": trajectory.distance,
        "stuck": trajectory.stuck(cell_size, window),
        "cells": trajectory.cells_visited(cell_size),
        "displacement": trajectory.displacement,
        "first_stuck": trajectory.first_stuck(cell_size, window),
        "stuck_fraction": trajectory.stuck_fraction(cell_size, window),
        "turning": trajectory.turning,
    }
    out: dict[str, Any] = {name: values[name].reshape(shape).tolist() for name in MEASURES}
    out["speed_mean"] = float(trajectory.actions.mean())
    out["speed_std"] = float(trajectory.actions.std())
    return out


def run_task(config: StudyConfig, seed: int) -> dict[str, Any]:
    """Run one replicate; returns its per-robot results as plain JSON values.

    Returns:
        ``{"format", "seed", "key", "recording": {...}, "random_speed": [mean, spread],
        "training": {learner: {...}}, "worlds": {world: {"steps": T, "controllers": {name:
        {"distance": [[...]], "stuck": [[...]], "speed_mean", "speed_std"}}}}, "seconds"}``;
        distances (repetitions x robots) in cells, robots in the same place of each
        controller's list started from the same pose.
    """
    start = time.perf_counter()
    spec = RobotSpec()
    rule = RuleController(threshold=config.rule_threshold)
    seeds = _seeds(seed)
    train_world, test_worlds = task_worlds(config, seed)
    recording = record(train_world, rule, spec, config, _rng(seeds["recording"]))

    controllers: dict[str, Controller] = {}
    training: dict[str, Any] = {}
    random_speed = [0.0, 0.0]
    for name in config.controllers:
        registered = entry(name, config.controller_files)
        built = registered.build(LearningInput(recording.observations, recording.actions, train_world, spec, rule,
                                               config, _learner_seed(seed, name), seeds))
        controllers[name] = built.controller
        if registered.learned:
            training[name] = built.info
        if isinstance(built.controller, RandomController):  # the calibration the paper describes, kept per seed
            random_speed = [built.controller.mean, built.controller.spread]

    noise = _rng(seeds["noise"])
    pose_seeds = dict(zip(WORLD_NAMES, seeds["poses"].spawn(len(WORLD_NAMES))))
    worlds: dict[str, Any] = {}
    names = list(controllers)
    for w in WORLD_NAMES:
        world = test_worlds[w]
        rngs = [_rng(s) for s in pose_seeds[w].spawn(config.repetitions)]
        poses = np.stack([_start_poses(world, config.robots, r, config, spec) for r in rngs])
        runs = run_side_by_side(
            world, [controllers[c] for c in names], poses, config.steps[w], spec,
            sensor_noise=config.sensor_noise, actuator_noise=config.actuator_noise, interact=config.interact,
            rng=noise, robot_model=robot_model(config),
        )
        shape = (config.repetitions, config.robots)
        worlds[w] = {"steps": config.steps[w],
                     "controllers": {c: _measures(trajectory, world.cell_size, shape, config.stuck_window) for c, trajectory in zip(names, runs)}}
    return {
        "format": TASK_FORMAT,
        "seed": seed,
        "key": config.key(),
        "recording": {"steps": recording.steps, "examples": len(recording.observations),
                      "corner_escapes": recording.corner_escapes},
        "random_speed": random_speed,
        "training": training,
        "worlds": worlds,
        "seconds": time.perf_counter() - start,
    }
