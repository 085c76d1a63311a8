"""Distance and cells visited of the PPO study's controllers in its unseen layouts, with statistics over seeds.

Run after ``colony study studies/ppo.toml --out DIR``: ``python studies/ppo_cells.py DIR``. For
every seed it rebuilds each controller from the study's task file (the rule controller; the
networks from their chromosomes; PPO's policy from its layers), reruns the study's test runs
(its unseen layouts and starting poses, derived as :mod:`colony.study.replicate` documents) and
checks that every robot's distance equals what the study recorded. Prints a Markdown table per
world: per controller the mean over seeds of distance per robot-step and of distinct cells each
robot entered, and PPO against each other controller as a ratio with a 95% bootstrap interval
over seeds, a sign-flip test's p-value and the seeds on which PPO is ahead.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np
from scipy import stats

from colony.control.controllers import Controller, RuleController
from colony.control.mlp import MLPController
from colony.control.rollout import run_side_by_side
from colony.rl.ppo import PolicyController
from colony.sim.robot import RobotSpec
from colony.sim.swarm import random_poses
from colony.study.config import WORLDS, StudyConfig, config_from_mapping, load_toml
from colony.study.replicate import task_worlds
from colony.study.stats import sign_flip_p

ROOT = Path(__file__).resolve().parent.parent


def controllers(config: StudyConfig, task: dict, spec: RobotSpec) -> dict[str, Controller]:
    """Every controller of one seed, rebuilt from its task file."""
    out: dict[str, Controller] = {"rule": RuleController(threshold=config.rule_threshold)}
    for name, info in task["training"].items():
        if "layers" in info:
            out[name] = PolicyController([(np.array(w), np.array(b)) for w, b in info["layers"]], spec.max_wheel_speed)
        else:
            out[name] = MLPController.from_chromosome(
                info["chromosome"], n_inputs=spec.num_sensors, n_hidden=info["n_hidden"], bias=info["bias"],
                input_scale=1.0 / spec.max_range, output_scale=spec.max_wheel_speed)
    return out


def cells_visited(poses: np.ndarray, cell_size: float, columns: int) -> np.ndarray:
    """(N,) distinct cells each robot's (T+1, N, 3) poses entered."""
    cells = np.floor(poses[..., 1] / cell_size).astype(np.int64) * columns + np.floor(poses[..., 0] / cell_size).astype(np.int64)
    ordered = np.sort(cells, axis=0)
    return 1 + (np.diff(ordered, axis=0) != 0).sum(axis=0)


def measure(config: StudyConfig, task: dict) -> dict[str, dict[str, np.ndarray]]:
    """{world: {controller: (2,) distance per robot-step and cells visited, means over robots}} of one seed."""
    spec = RobotSpec()
    seed = task["seed"]
    named = controllers(config, task, spec)
    _, worlds = task_worlds(config, seed)
    # replicate.py's seeding: child 4 of SeedSequence(seed) seeds the test poses, one child per world.
    pose_seeds = dict(zip(WORLDS, np.random.SeedSequence(seed).spawn(7)[4].spawn(len(WORLDS))))
    names = [c for c in task["worlds"]["maze"]["controllers"]]
    out: dict[str, dict[str, np.ndarray]] = {}
    for w in WORLDS:
        world = worlds[w]
        rngs = [np.random.default_rng(s) for s in pose_seeds[w].spawn(config.repetitions)]
        poses = np.stack([random_poses(world, config.robots, r) for r in rngs])
        runs = run_side_by_side(world, [named[c] for c in names], poses, config.steps[w], spec)
        out[w] = {}
        for c, trajectory in zip(names, runs):
            recorded = np.asarray(task["worlds"][w]["controllers"][c]["distance"]).ravel()
            if not np.allclose(trajectory.distance, recorded, rtol=0, atol=1e-9):
                raise SystemExit(f"seed {seed}, {w}, {c}: the rerun's distances differ from the study's")
            cells = cells_visited(trajectory.poses, world.cell_size, world.solid.shape[1])
            out[w][c] = np.array([trajectory.distance.mean() / config.steps[w], cells.mean()])
    return out


def compare(ppo: np.ndarray, other: np.ndarray, seed: int) -> str:
    """PPO / other over seeds: ratio of means [95% bootstrap interval], sign-flip p, seeds PPO is ahead."""
    ratio = ppo.mean() / other.mean()
    low, high = stats.bootstrap((ppo, other), lambda a, b, axis: a.mean(axis=axis) / b.mean(axis=axis),
                                paired=True, vectorized=True, n_resamples=9999, method="percentile",
                                rng=np.random.default_rng(seed)).confidence_interval
    p = sign_flip_p(ppo - other, "two-sided", 9999, seed)
    return f"{ratio:.2f} [{low:.2f}, {high:.2f}], p={p:.3f}, {int((ppo > other).sum())}/{len(ppo)}"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("out", help="the study's --out folder")
    parser.add_argument("--config", default=str(ROOT / "studies" / "ppo.toml"), help="the study's TOML")
    args = parser.parse_args(argv)
    base, variants = load_toml(args.config)
    (variant, overrides), = variants.items()
    config = config_from_mapping({**base, **overrides})
    tasks = [json.loads(p.read_text()) for p in sorted(Path(args.out, "tasks", variant).glob("seed_*.json"))]
    if not tasks:
        raise SystemExit(f"no task files under {args.out}/tasks/{variant}")
    results = [measure(config, task) for task in tasks]
    names = list(results[0]["maze"])
    print(f"{len(tasks)} seeds ({', '.join(str(t['seed']) for t in tasks)}), {config.robots} robots x "
          f"{config.repetitions} repetitions per world, unseen layouts; means over seeds\n")
    for w in WORLDS:
        print(f"{w} ({config.steps[w]} steps)\n")
        print("| controller | distance / robot-step | cells visited | PPO / it, distance | PPO / it, cells |")
        print("| --- | --- | --- | --- | --- |")
        values = {c: np.array([r[w][c] for r in results]) for c in names}  # (seeds, 2)
        for c in names:
            cmp = ["", ""] if c == "ppo" else [compare(values["ppo"][:, k], values[c][:, k], k) for k in range(2)]
            print(f"| {c} | {values[c][:, 0].mean():.3f} | {values[c][:, 1].mean():.1f} | {cmp[0]} | {cmp[1]} |")
        print()
    return 0


if __name__ == "__main__":
    sys.exit(main())
