"""Do evolved networks explore? ``colony evolve`` on defaults over seeds, measured in unseen mazes against the rule controller.

For each seed, the network ``colony evolve --seed S [--fitness F]`` makes on its defaults
(weights kept in ``OUT/FITNESS/seed_S.npz``, reused when present), then ten robots for 1000
steps in each of ten unseen mazes, ``parallel_env(world="maze")`` reset with seeds 901-910,
the rule controller from the same poses. Per seed: mean distance (world units), cells visited
per robot, start-to-end displacement, robots stuck at the end, and whether the network covers
at least as many cells and travels at least as far as the rule controller. Run from the
repository root::

    python studies/evolved_networks.py [--fitness coverage] [--seeds 0-9] [--jobs 2] [--out results/evolved]

The figures are written to ``OUT/FITNESS/summary.json`` as well.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path
from typing import Any

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

RESET_SEEDS = tuple(range(901, 911))
"""The unseen mazes: ``parallel_env(world="maze").reset(seed=s)`` for these seeds (no evolution draws them)."""
ROBOTS, STEPS = 10, 1000


def unseen_mazes() -> list[tuple[Any, np.ndarray]]:
    """(world, (ROBOTS, 3) poses) of every reset seed, as the PettingZoo env draws them."""
    import colony

    cases = []
    for seed in RESET_SEEDS:
        env = colony.parallel_env(world="maze", num_robots=ROBOTS, max_cycles=STEPS)
        _, infos = env.reset(seed=seed)
        cases.append((env.world, np.stack([infos[a]["pose"] for a in env.possible_agents])))
    return cases


def measures(results: list[Any]) -> dict[str, float]:
    """Mean distance, cells, displacement and stuck robots over every robot of the mazes' population runs."""
    return {
        "distance": float(np.mean([r.distance for r in results])),
        "cells": float(np.mean([r.cells for r in results])),
        "displacement": float(np.mean([r.displacement for r in results])),
        "stuck": int(sum(int(r.stuck.sum()) for r in results)),
        "stuck_fraction": float(np.mean([r.stuck_steps / r.steps for r in results])),
    }


def evolved(fitness: str | None, seed: int, out: Path, threads: int) -> tuple[Path, float]:
    """The weights file of ``colony evolve --seed SEED [--fitness F]`` on defaults, evolved unless present."""
    import colony
    from colony.learning.evolution import EvolutionConfig, evolve

    path = out / f"seed_{seed}.npz"
    settings = {"seed": seed, **({"fitness": fitness} if fitness else {})}
    config = EvolutionConfig.from_mapping(settings)
    stamp = out / f"seed_{seed}.json"
    if path.exists() and stamp.exists() and json.loads(stamp.read_text())["config"] == config.to_dict():
        return path, float(json.loads(stamp.read_text())["seconds"])
    colony.set_threads(threads)
    start = time.perf_counter()
    result = evolve(config)
    seconds = time.perf_counter() - start
    result.controller.save(path)
    stamp.write_text(json.dumps({"config": config.to_dict(), "seconds": seconds}) + "\n")
    return path, seconds


def measure(path: Path) -> dict[str, float]:
    """The network of ``path`` in the unseen mazes."""
    from colony.control.mlp import MLPController
    from colony.learning.population import evaluate_networks

    net = MLPController.load(path)
    runs = [evaluate_networks(w, net.to_chromosome()[None], p, STEPS, n_hidden=net.n_hidden, bias=net.bias,
                              input_scale=net.input_scale, output_scale=net.output_scale) for w, p in unseen_mazes()]
    return measures(runs)


def main(argv: list[str] | None = None) -> int:
    from colony.study.config import format_seeds, parse_seeds

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--fitness", default=None, help="colony evolve --fitness (default: colony evolve's default)")
    parser.add_argument("--seeds", default="0-9", help="evolution seeds (default: 0-9)")
    parser.add_argument("--jobs", type=int, default=1, help="networks evolved at once, sharing the cores (default: 1)")
    parser.add_argument("--out", default=str(ROOT / "results" / "evolved"), help="folder of the networks")
    args = parser.parse_args(argv)
    from colony import threads
    from colony.learning.evolution import EvolutionConfig
    from colony.learning.population import evaluate_rule

    seeds = parse_seeds(args.seeds)
    fitness = args.fitness or EvolutionConfig().fitness.value
    out = Path(args.out) / fitness
    out.mkdir(parents=True, exist_ok=True)
    share = max(1, threads.get_threads() // args.jobs)
    start = time.perf_counter()
    with ProcessPoolExecutor(max_workers=args.jobs) as pool:
        made = list(pool.map(evolved, [fitness] * len(seeds), seeds, [out] * len(seeds), [share] * len(seeds)))
    rule = measures([evaluate_rule(w, p, STEPS) for w, p in unseen_mazes()])
    rows = {}
    print(f"colony evolve on defaults, --fitness {fitness}, seeds {format_seeds(seeds)}; {ROBOTS} robots x {STEPS} "
          f"steps in {len(RESET_SEEDS)} unseen mazes (reset seeds {RESET_SEEDS[0]}-{RESET_SEEDS[-1]})")
    print(f"{'controller':<14} {'distance':>9} {'cells':>7} {'displ.':>7} {'stuck':>6} {'evolve s':>9}  covers & travels")
    print(f"{'rule':<14} {rule['distance']:>9.1f} {rule['cells']:>7.1f} {rule['displacement']:>7.1f} "
          f"{rule['stuck']:>6}")
    for seed, (path, seconds) in zip(seeds, made):
        m = measure(path)
        m["passes"] = bool(m["cells"] >= rule["cells"] and m["distance"] >= rule["distance"])
        m["evolve_seconds"] = seconds
        rows[seed] = m
        print(f"{f'seed {seed}':<14} {m['distance']:>9.1f} {m['cells']:>7.1f} {m['displacement']:>7.1f} "
              f"{m['stuck']:>6} {seconds:>9.0f}  {'yes' if m['passes'] else 'no'}")
    passes = sum(m["passes"] for m in rows.values())
    print(f"{passes} of {len(rows)} networks cover at least as many cells and travel at least as far as the rule "
          f"controller ({time.perf_counter() - start:.0f} s)")
    summary = {"fitness": fitness, "reset_seeds": list(RESET_SEEDS), "robots": ROBOTS, "steps": STEPS, "rule": rule,
               "networks": {str(s): m for s, m in rows.items()}, "passes": passes}
    (out / "summary.json").write_text(json.dumps(summary, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
