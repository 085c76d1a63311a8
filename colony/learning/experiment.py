"""The paper's experiment (Sections IV-V, Figure 4), end to end.

1. Record 50 steps of 10 rule-controlled robots in Maze World.
2. Train the MLP controller on that data with the paper's genetic algorithm.
3. Run the rule, random and neural controllers with 10 robots in Maze, Aggregate and Empty
   World, from the same initial poses for every controller in a world, for 1000, 1000 and
   100 steps, 3 repetitions each.
4. Report mean and standard deviation of distance travelled, and how many robots end stuck.

This is one seed of the experiment, kept for scripts that use it. ``colony reproduce`` runs
the study in :mod:`colony.study` instead: independent replicates over many seeds on the
paper's settings, with each claim's statistics.
"""

from __future__ import annotations

import csv
import json
import os
from collections.abc import Mapping
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np
from tqdm import tqdm

from colony.learning import plots
from colony.control.controllers import Controller, RandomController, RuleController
from colony.learning.dataset import Dataset, DatasetWriter, load_dataset
from colony.errors import ConfigError
from colony.sim.robot import RobotSpec
from colony.control.rollout import recording_metadata, rule_speed_stats, run
from colony.sim.swarm import Swarm, random_poses
from colony.learning.training import TrainingConfig, TrainingResult, train
from colony.sim.world import World
from colony.sim.worldgen import DEFAULT_WORLD_SIZE, make_world

__all__ = [
    "WORLDS",
    "CONTROLLERS",
    "PAPER_STEPS",
    "ExperimentConfig",
    "ExperimentResult",
    "run_experiment",
    "write_outputs",
    "check_findings",
    "format_table",
    "rule2_examples",
]

WORLDS = ("maze", "aggregate", "empty")
CONTROLLERS = ("rule", "random", "neural")
PAPER_STEPS = {"maze": 1000, "aggregate": 1000, "empty": 100}
"""Simulation length per world in the paper's Section V."""


@dataclass(frozen=True, slots=True)
class ExperimentConfig:
    """Everything the study depends on; the defaults are the paper's setting.

    Attributes:
        seed: root seed; every world, pose set, controller and the trainer derive from it.
        num_robots: robots per simulation (paper: 10).
        repetitions: simulations per world and controller (paper: 3).
        world_size: side of each generated world, cells.
        train_steps: steps recorded in Maze World for the training set (paper: 50).
        steps: steps per world (paper: 1000 Maze and Aggregate, 100 Empty).
        robot: robot parameters.
        rule: the rule controller whose behaviour is captured.
        training: the genetic training's hyperparameters.
    """

    seed: int = 0
    num_robots: int = 10
    repetitions: int = 3
    world_size: int = DEFAULT_WORLD_SIZE
    train_steps: int = 50
    steps: Mapping[str, int] = field(default_factory=lambda: dict(PAPER_STEPS))
    robot: RobotSpec = field(default_factory=RobotSpec)
    rule: RuleController = field(default_factory=RuleController)
    training: TrainingConfig = field(default_factory=lambda: TrainingConfig(max_trials=1_000_000))

    def __post_init__(self) -> None:
        for name in ("num_robots", "repetitions", "train_steps", "world_size"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or value < 1:
                raise ConfigError(f"ExperimentConfig.{name} must be a positive integer, got {value!r}")
        unknown = set(self.steps) - set(WORLDS)
        if unknown or any(int(v) < 1 for v in self.steps.values()):
            raise ConfigError(
                f"ExperimentConfig.steps must map worlds among {WORLDS} to positive step counts, got {dict(self.steps)}"
            )
        if isinstance(self.seed, bool) or not isinstance(self.seed, int) or self.seed < 0:
            raise ConfigError(f"ExperimentConfig.seed must be an integer >= 0, got {self.seed!r}")


@dataclass(frozen=True, slots=True)
class ExperimentResult:
    """What :func:`run_experiment` produced.

    Attributes:
        distance: ``{world: {controller: {"mean", "std", "steps", "stuck"}}}``, distances in
            world units over all robots of all repetitions; ``stuck`` counts robots.
        config: the configuration that produced it.
        worlds: the generated worlds by name.
        dataset: the recorded training data.
        training: the trainer's result (the neural controller and its curve).
        random_speed: (mean, spread) of the random controller, measured from the rule one.
        initial_poses: ``{world: (repetitions, N, 3)}`` shared by all controllers.
        dataset_path: where the training recording was written.
    """

    distance: dict[str, dict[str, dict[str, float]]]
    config: ExperimentConfig
    worlds: dict[str, World]
    dataset: Dataset
    training: TrainingResult
    random_speed: tuple[float, float]
    initial_poses: dict[str, np.ndarray]
    dataset_path: Path


def _rng(seq: np.random.SeedSequence) -> np.random.Generator:
    return np.random.default_rng(seq)


def record_training_data(
    world: World, rule: Controller, spec: RobotSpec, num_robots: int, steps: int, rng: np.random.Generator,
    path: str | os.PathLike[str], *, seed: int
) -> Dataset:
    """Record ``steps`` steps of rule-driven robots into a ``.cds`` file and load it back."""
    poses = random_poses(world, num_robots, rng)
    meta = recording_metadata(world, rule, spec, seed=seed, purpose="training")
    with DatasetWriter(path, meta) as writer:
        run(world, rule, poses, steps, spec, writer=writer)
    return load_dataset(path)


def run_experiment(
    config: ExperimentConfig | None = None, *, workdir: str | os.PathLike[str], progress: bool = False
) -> ExperimentResult:
    """Run the whole study; the training dataset is written to ``workdir/dataset.cds``."""
    config = config if config is not None else ExperimentConfig()
    spec = config.robot
    workdir = Path(workdir)
    workdir.mkdir(parents=True, exist_ok=True)
    root = np.random.SeedSequence(config.seed)
    s_worlds, s_train, s_speed, s_random, s_poses, s_trainer = root.spawn(6)
    world_seeds = dict(zip(WORLDS, s_worlds.spawn(len(WORLDS))))
    worlds = {
        name: make_world(name, config.world_size, seed=_rng(world_seeds[name])) for name in WORLDS
    }

    dataset = record_training_data(
        worlds["maze"], config.rule, spec, config.num_robots, config.train_steps, _rng(s_train),
        workdir / "dataset.cds", seed=config.seed,
    )
    x, y = dataset.training_arrays()
    # The trainer's seed is drawn from the root too, so one seed fixes the whole study.
    trainer = replace(config.training, seed=int(s_trainer.generate_state(1)[0]))
    training = train(
        x, y, trainer, input_scale=1.0 / spec.max_range, output_scale=spec.max_wheel_speed,
        progress=progress,
    )
    mean, spread = rule_speed_stats(worlds["maze"], config.rule, spec, num_robots=config.num_robots,
                                    steps=config.steps.get("maze", PAPER_STEPS["maze"]), rng=_rng(s_speed))
    controllers: dict[str, Controller] = {
        "rule": config.rule,
        "random": RandomController(mean, spread, _rng(s_random)),
        "neural": training.controller,
    }

    pose_seeds = dict(zip(WORLDS, s_poses.spawn(len(WORLDS))))
    initial = {
        name: np.stack([random_poses(worlds[name], config.num_robots, _rng(seq))
                        for seq in pose_seeds[name].spawn(config.repetitions)])
        for name in WORLDS
    }
    distance: dict[str, dict[str, dict[str, float]]] = {}
    runs = [(w, c) for w in WORLDS for c in CONTROLLERS]
    for world_name, name in tqdm(runs, desc="simulating", disable=not progress, unit="run"):
        world = worlds[world_name]
        steps = int(config.steps.get(world_name, PAPER_STEPS[world_name]))
        travelled, stuck = [], 0
        for poses in initial[world_name]:
            trajectory = run(world, controllers[name], poses, steps, spec)
            travelled.append(trajectory.distance)
            stuck += int(trajectory.stuck(world.cell_size).sum())
        values = np.concatenate(travelled)
        distance.setdefault(world_name, {})[name] = {
            "mean": float(values.mean()),
            "std": float(values.std()),
            "steps": steps,
            "stuck": stuck,
        }
    return ExperimentResult(
        distance=distance, config=config, worlds=worlds, dataset=dataset, training=training,
        random_speed=(mean, spread), initial_poses=initial, dataset_path=workdir / "dataset.cds",
    )


def check_findings(distance: Mapping[str, Mapping[str, Mapping[str, float]]]) -> list[str]:
    """The paper's findings (Section VI) as (claim, holds) checks; returns the claims that fail."""
    d = {w: {c: distance[w][c]["mean"] for c in distance[w]} for w in distance}
    speed = {w: d[w]["rule"] / distance[w]["rule"]["steps"] for w in d}
    claims = {
        "Maze: rule travels far more than random (> 2x)": d["maze"]["rule"] > 2 * d["maze"]["random"],
        "Maze: neural travels far more than random (> 2x)": d["maze"]["neural"] > 2 * d["maze"]["random"],
        "Maze: neural comes close to rule (within 25%)": d["maze"]["neural"] >= 0.75 * d["maze"]["rule"],
        "Aggregate: rule > neural": d["aggregate"]["rule"] > d["aggregate"]["neural"],
        "Aggregate: neural > random": d["aggregate"]["neural"] > d["aggregate"]["random"],
        "Empty: all three controllers move": all(v > 0 for v in d["empty"].values()),
        "Empty: rule travels faster than in Maze": speed["empty"] > speed["maze"],
    }
    return [claim for claim, holds in claims.items() if not holds]


def format_table(distance: Mapping[str, Mapping[str, Mapping[str, float]]]) -> str:
    """The results table as aligned text."""
    lines = [f"{'world':<10} {'controller':<10} {'steps':>6} {'mean':>9} {'std':>9} {'stuck':>6}"]
    for world, row in distance.items():
        for name, cell in row.items():
            lines.append(
                f"{world:<10} {name:<10} {cell['steps']:>6} {cell['mean']:>9.2f} {cell['std']:>9.2f} {cell['stuck']:>6}"
            )
    return "\n".join(lines)


def _jsonable(value: Any) -> Any:
    if isinstance(value, Mapping):
        return {str(k): _jsonable(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_jsonable(v) for v in value]
    if hasattr(value, "value") and not isinstance(value, (int, float, str)):
        return value.value
    return value


def rule2_examples(result: ExperimentResult) -> int:
    """Training examples in which the rule controller's Rule 2 (escape a corner) fired.

    A network trained on a set with none has never seen a corner escape and gets stuck.
    """
    x, _ = result.dataset.training_arrays()
    return int((x.sum(axis=1) < result.config.rule.threshold).sum())


def write_outputs(result: ExperimentResult, out: str | os.PathLike[str]) -> dict[str, Path]:
    """Write results.json, results.csv, the figures and the trained weights into ``out``."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    paths: dict[str, Path] = {}
    config = result.config
    summary = {
        "distance": result.distance,
        "findings_not_met": check_findings(result.distance),
        "random_controller": {"mean": result.random_speed[0], "spread": result.random_speed[1]},
        "training": {
            "examples": len(result.dataset),
            "rule2_examples": rule2_examples(result),
            "trials": result.training.trials,
            "accepted": result.training.accepted,
            "base_error": result.training.base_error,
            "final_error": result.training.train_error,
            "seconds": result.training.elapsed,
            "stop_reason": str(result.training.stop_reason),
        },
        "config": _jsonable(
            {
                "seed": config.seed,
                "num_robots": config.num_robots,
                "repetitions": config.repetitions,
                "world_size": config.world_size,
                "train_steps": config.train_steps,
                "steps": dict(config.steps),
                "robot": asdict(config.robot),
                "rule": config.rule.params(),
                "training": asdict(config.training),
            }
        ),
        "units": "distance in cells (world units); stuck = robots (of num_robots x repetitions) that stayed within one cell of their final position for the last 100 steps",
    }
    paths["json"] = out / "results.json"
    paths["json"].write_text(json.dumps(summary, indent=2) + "\n")
    paths["csv"] = out / "results.csv"
    with paths["csv"].open("w", newline="") as handle:
        writer = csv.writer(handle)
        writer.writerow(["world", "controller", "steps", "mean_distance", "std_distance", "stuck"])
        for world, row in result.distance.items():
            for name, cell in row.items():
                writer.writerow([world, name, cell["steps"], f"{cell['mean']:.6f}", f"{cell['std']:.6f}", cell["stuck"]])
    paths["figure4"] = plots.distance_bars(result.distance, out / "figure4_distance.png")
    paths["figure2"] = plots.worlds_figure([result.worlds[w] for w in WORLDS], out / "figure2_worlds.png")
    maze = result.worlds["maze"]
    pose = result.initial_poses["maze"][0, 0]
    readings = Swarm(maze, pose[None, :], config.robot).sense()[0]
    paths["figure1"] = plots.robot_figure(maze, pose, readings, config.robot, out / "figure1_robot.png")
    paths["curve"] = plots.training_curve_figure(result.training.curve, out / "training_curve.png")
    paths["weights"] = out / "neural_controller.npz"
    result.training.controller.save(paths["weights"])
    paths["dataset"] = result.dataset_path
    for name in WORLDS:
        result.worlds[name].save(out / f"world_{name}.txt")
    return paths


def quick_config(seed: int = 0) -> ExperimentConfig:
    """The paper's study with a smaller training budget (300,000 trials), for tests and smoke runs."""
    return replace(
        ExperimentConfig(seed=seed),
        training=TrainingConfig(max_trials=300_000),
    )
