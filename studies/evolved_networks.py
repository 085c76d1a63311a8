"""Do evolved networks explore? ``colony evolve`` on defaults over seeds, measured in unseen layouts against the rule controller.

For each seed, the network ``colony evolve --seed S [--fitness F] [--extra-worlds W]`` makes on
its defaults (weights kept in ``OUT/NAME/seed_S.npz``, reused when present; NAME is the fitness,
``+W`` for each extra world), then ten robots for 1000 steps in each of ten unseen layouts of
every test world, ``parallel_env(world=...)`` reset with seeds 901-910 (``--reset-seeds``), the
rule controller from the same poses. Per seed and world: mean distance (world units), cells
visited per robot, start-to-end displacement, robots stuck at the end, and whether the network
covers at least as many cells and travels at least as far as the rule controller; over seeds,
the count that does so in every test world (with its Clopper-Pearson interval) and the mean
ratio network / rule of each measure with its t interval over seeds. Run from the repository
root::

    python studies/evolved_networks.py [--fitness coverage] [--extra-worlds aggregate] [--layouts 1]
        [--seeds 0-9] [--test-worlds maze,aggregate] [--reset-seeds 901-910] [--jobs 2] [--out results/evolved]

``--layouts N`` evolves with ``worlds = N`` layouts of each world per generation (NAME gains ``_N``).

The figures are written to ``OUT/NAME/summary.json`` as well (its ``rule`` and ``networks``
are the first test world's).
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path
from typing import Any

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

RESET_SEEDS = tuple(range(901, 911))
"""The unseen layouts: ``parallel_env(world=W).reset(seed=s)`` for these seeds (no evolution draws them)."""
ROBOTS, STEPS = 10, 1000


def unseen_layouts(world: str = "maze", reset_seeds: tuple[int, ...] = RESET_SEEDS) -> list[tuple[Any, np.ndarray]]:
    """(world, (ROBOTS, 3) poses) of every reset seed, as the PettingZoo env draws them."""
    import colony

    cases = []
    for seed in reset_seeds:
        env = colony.parallel_env(world=world, num_robots=ROBOTS, max_cycles=STEPS)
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


def evolved(fitness: str | None, seed: int, out: Path, threads: int, extra: tuple[str, ...] = (),
            layouts: int | None = None) -> tuple[Path, float]:
    """The weights file of ``colony evolve --seed SEED [--fitness F] [--extra-worlds W]`` on defaults (``layouts``:
    ``worlds`` layouts per world and generation instead of the default), evolved unless present."""
    import colony
    from colony.learning.evolution import EvolutionConfig, evolve

    path = out / f"seed_{seed}.npz"
    settings = {"seed": seed, **({"fitness": fitness} if fitness else {}), **({"extra_worlds": list(extra)} if extra else {}),
                **({"worlds": layouts} if layouts else {})}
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


def measure(path: Path, cases: list[tuple[Any, np.ndarray]]) -> dict[str, float]:
    """The network of ``path`` in the unseen layouts ``cases``."""
    from colony.control.mlp import MLPController
    from colony.learning.population import evaluate_networks

    net = MLPController.load(path)
    runs = [evaluate_networks(w, net.to_chromosome()[None], p, STEPS, n_hidden=net.n_hidden, bias=net.bias,
                              input_scale=net.input_scale, output_scale=net.output_scale) for w, p in cases]
    return measures(runs)


def ratio_interval(ratios: list[float]) -> dict[str, float]:
    """Mean of per-seed ratios network / rule with its 95% t interval over seeds."""
    from scipy import stats

    x = np.asarray(ratios, np.float64)
    mean = float(x.mean())
    half = float(stats.t.ppf(0.975, len(x) - 1) * x.std(ddof=1) / np.sqrt(len(x))) if len(x) > 1 else math.inf
    return {"effect": mean, "lo": mean - half, "hi": mean + half}


def count_interval(passes: int, seeds: int) -> dict[str, float]:
    """The pass count with the 95% Clopper-Pearson interval of its rate."""
    from scipy import stats

    ci = stats.binomtest(passes, seeds).proportion_ci(0.95, method="exact")
    return {"passes": passes, "seeds": seeds, "effect": passes / seeds, "lo": float(ci.low), "hi": float(ci.high)}


def main(argv: list[str] | None = None) -> int:
    from colony.study.config import format_seeds, parse_seeds

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--fitness", default=None, help="colony evolve --fitness (default: colony evolve's default)")
    parser.add_argument("--extra-worlds", default="", help="colony evolve --extra-worlds, comma-separated "
                                                          "(default: none)")
    parser.add_argument("--layouts", type=int, default=None, help="layouts of each world per generation "
                                                                  "(default: colony evolve's, 2)")
    parser.add_argument("--seeds", default="0-9", help="evolution seeds (default: 0-9)")
    parser.add_argument("--test-worlds", default="maze", help="worlds the networks are tested in, comma-separated "
                                                              "(default: maze)")
    parser.add_argument("--reset-seeds", default=format_seeds(RESET_SEEDS),
                        help=f"reset seeds of the unseen test layouts (default: {format_seeds(RESET_SEEDS)})")
    parser.add_argument("--jobs", type=int, default=1, help="networks evolved at once, sharing the cores (default: 1)")
    parser.add_argument("--out", default=str(ROOT / "results" / "evolved"), help="folder of the networks")
    args = parser.parse_args(argv)
    from colony import threads
    from colony.learning.evolution import EvolutionConfig
    from colony.learning.population import evaluate_rule

    seeds = parse_seeds(args.seeds)
    reset_seeds = parse_seeds(args.reset_seeds)
    extra = tuple(w for w in args.extra_worlds.split(",") if w)
    worlds = [w for w in args.test_worlds.split(",") if w]
    fitness = args.fitness or EvolutionConfig().fitness.value
    name = "+".join((fitness, *extra)) + (f"_{args.layouts}" if args.layouts else "")
    out = Path(args.out) / name
    out.mkdir(parents=True, exist_ok=True)
    share = max(1, threads.get_threads() // args.jobs)
    start = time.perf_counter()
    with ProcessPoolExecutor(max_workers=args.jobs) as pool:
        made = list(pool.map(evolved, [fitness] * len(seeds), seeds, [out] * len(seeds), [share] * len(seeds),
                             [extra] * len(seeds), [args.layouts] * len(seeds)))
    print(f"colony evolve on defaults, --fitness {fitness}{' --extra-worlds ' + ','.join(extra) if extra else ''}, "
          f"seeds {format_seeds(seeds)}; {ROBOTS} robots x {STEPS} steps in {len(reset_seeds)} unseen layouts "
          f"(reset seeds {format_seeds(reset_seeds)}) of {', '.join(worlds)}")
    tables: dict[str, Any] = {}
    for world in worlds:
        cases = unseen_layouts(world, reset_seeds)
        rule = measures([evaluate_rule(w, p, STEPS) for w, p in cases])
        rows = {}
        print(f"{world}")
        print(f"{'controller':<14} {'distance':>9} {'cells':>7} {'displ.':>7} {'stuck':>6} {'evolve s':>9}  covers & travels")
        print(f"{'rule':<14} {rule['distance']:>9.1f} {rule['cells']:>7.1f} {rule['displacement']:>7.1f} "
              f"{rule['stuck']:>6}")
        for seed, (path, seconds) in zip(seeds, made):
            m = measure(path, cases)
            m["passes"] = bool(m["cells"] >= rule["cells"] and m["distance"] >= rule["distance"])
            m["evolve_seconds"] = seconds
            rows[seed] = m
            print(f"{f'seed {seed}':<14} {m['distance']:>9.1f} {m['cells']:>7.1f} {m['displacement']:>7.1f} "
                  f"{m['stuck']:>6} {seconds:>9.0f}  {'yes' if m['passes'] else 'no'}")
        passes = sum(m["passes"] for m in rows.values())
        ratios = {k: ratio_interval([m[k] / rule[k] for m in rows.values()]) for k in ("distance", "cells")}
        print(f"{passes} of {len(rows)} networks cover at least as many cells and travel at least as far as the rule "
              f"controller; network / rule: distance {ratios['distance']['effect']:.3f} "
              f"[{ratios['distance']['lo']:.3f}, {ratios['distance']['hi']:.3f}], cells {ratios['cells']['effect']:.3f} "
              f"[{ratios['cells']['lo']:.3f}, {ratios['cells']['hi']:.3f}]")
        tables[world] = {"rule": rule, "networks": {str(s): m for s, m in rows.items()}, "passes": passes,
                         "ratio": ratios}
    every = [s for s in map(str, seeds) if all(tables[w]["networks"][s]["passes"] for w in worlds)]
    overall = count_interval(len(every), len(seeds))
    print(f"{len(every)} of {len(seeds)} networks meet the rule controller on distance and cells in "
          f"{' and '.join(worlds)} (95% interval of the rate {overall['lo']:.2f} to {overall['hi']:.2f}; "
          f"{time.perf_counter() - start:.0f} s)")
    first = tables[worlds[0]]
    summary = {"fitness": fitness, "extra_worlds": list(extra), "layouts": args.layouts, "seeds": list(seeds), "reset_seeds": list(reset_seeds),
               "robots": ROBOTS, "steps": STEPS, "rule": first["rule"], "networks": first["networks"],
               "passes": first["passes"], "worlds": tables, "passes_every_world": overall, "every_world": every}
    (out / "summary.json").write_text(json.dumps(summary, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
