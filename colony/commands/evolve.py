"""``colony evolve``: evolve the paper's network on a fitness measured in the world (cells visited by default).

Writes, beside the weights file ``NAME.npz``: ``NAME.curve.csv`` (one row per generation, the
columns of :data:`colony.learning.evolution.CURVE_COLUMNS`), ``NAME.curve.png`` (its plot),
``NAME.state.npz`` (what ``--resume`` continues from; no pickle) and ``NAME.evolve.json`` (the
settings and how the network and the rule controller do in unseen layouts).
"""

from __future__ import annotations

import argparse
import csv
import json
from pathlib import Path

from colony.commands.arguments import (add_rerun_flags, add_threads_flag, check_output_file, check_rerun, count,
                                      natural, positive_number)
from colony.errors import ConfigError
from colony.files import OutputLock, atomic_output, write_text

__all__ = ["add_parser", "run", "output_paths"]


def add_parser(sub: argparse._SubParsersAction) -> None:
    from colony.learning.evolution_config import EvolutionConfig, Fitness, Optimizer
    from colony.sim.worldgen import WORLD_NAMES

    default = EvolutionConfig()
    p = sub.add_parser("evolve", help="evolve an MLP controller on a fitness measured in the world (CMA-ES or the "
                                      "paper's mutation)")
    p.add_argument("--out", required=True, help="weights file to write (.npz); required")
    p.add_argument("--world", choices=WORLD_NAMES, default=None,
                   help=f"world the fitness is measured in, fresh layouts every generation (default: {default.world})")
    p.add_argument("--seed", type=natural, default=None,
                   help=f"seed of the layouts, poses, initial weights and samples (default: {default.seed})")
    p.add_argument("--config", default=None,
                   help="TOML or JSON file of EvolutionConfig settings (penalties in world units, steps, "
                        "population, ...); flags given here override it (default: none, the defaults)")
    p.add_argument("--fitness", choices=sorted(f.value for f in Fitness), default=None,
                   help="what a network is scored on: grid cells visited, distance travelled less penalties, or "
                        "Floreano and Mondada's V(1-sqrt(dv))(1-i), or explore: the worst, over worlds and over distance and "
                        "cells, of the network's measure as a multiple of the rule controller's "
                        f"(default: {default.fitness.value})")
    p.add_argument("--extra-worlds", type=_world_list, default=None,
                   help="further worlds, comma-separated, whose layouts every generation adds to --world's "
                        "(e.g. aggregate) (default: none)")
    p.add_argument("--optimizer", choices=sorted(o.value for o in Optimizer), default=None,
                   help="cmaes (the cma package's CMA-ES) or mutation (the paper's eq. 6 operator as a "
                        f"(1 + lambda) strategy) (default: {default.optimizer.value})")
    p.add_argument("--generations", type=count, default=None,
                   help=f"generation budget, in generations (default: {default.generations})")
    p.add_argument("--seconds", type=positive_number, default=None,
                   help="wall-time budget, in seconds, checked between generations (default: none)")
    p.add_argument("--robot-model", default=None, metavar="FILE|PRESET",
                   help="the robots the fitness is measured on: a preset (ideal, worn, ir-sensors) or a robot model "
                        f"TOML file, e.g. from colony calibrate (default: {default.robot_model})")
    p.add_argument("--randomise", action="store_true", default=None,
                   help="domain randomisation: every evaluation episode draws each robot's model from the model's "
                        "standard errors (default: off, the model's mean)")
    p.add_argument("--eval-robot-model", default=None, metavar="FILE|PRESET",
                   help="the robots the evolved network is checked on in unseen layouts (default: --robot-model's "
                        "mean)")
    add_rerun_flags(p, resume="continue from the state file beside --out after its last finished generation",
                    force="start afresh even if --out or its state file exists, replacing them")
    add_threads_flag(p)
    p.set_defaults(run=run)


def output_paths(out: str) -> dict[str, Path]:
    """The files ``colony evolve --out OUT`` writes: weights, curve, plot, state and summary."""
    weights = Path(out)
    stem = weights.with_suffix("") if weights.suffix == ".npz" else weights
    return {
        "weights": weights,
        "curve": stem.with_name(stem.name + ".curve.csv"),
        "plot": stem.with_name(stem.name + ".curve.png"),
        "state": stem.with_name(stem.name + ".state.npz"),
        "summary": stem.with_name(stem.name + ".evolve.json"),
    }


def _world_list(text: str) -> list[str]:
    """``"aggregate,empty"`` -> the world names, each checked."""
    from colony.sim.worldgen import WORLD_NAMES

    names = [part.strip() for part in text.split(",") if part.strip()]
    unknown = [name for name in names if name not in WORLD_NAMES]
    if not names or unknown:
        raise argparse.ArgumentTypeError(f"{text!r}: give worlds from {', '.join(WORLD_NAMES)}, comma-separated")
    return names


def _config(args: argparse.Namespace):
    from colony.learning.evolution import EvolutionConfig

    flags = {"world": args.world, "seed": args.seed, "optimizer": args.optimizer, "fitness": args.fitness,
             "generations": args.generations, "max_seconds": args.seconds, "robot_model": args.robot_model,
             "randomise_robot_model": args.randomise, "extra_worlds": args.extra_worlds}
    given = {k: v for k, v in flags.items() if v is not None}
    if args.config is not None:
        return EvolutionConfig.load(args.config, **given)
    return EvolutionConfig.from_mapping(given)


def _write_curve(path: Path, curve) -> None:
    from colony.learning.evolution import CURVE_COLUMNS

    with atomic_output(path) as aside, aside.open("w", newline="", encoding="utf-8") as handle:
        writer = csv.writer(handle)
        writer.writerow(CURVE_COLUMNS)
        for row in curve:
            writer.writerow([int(row[0])] + [f"{v:.6g}" for v in row[1:]])


def _plot_curve(path: Path, curve, optimizer: str) -> None:
    from matplotlib.figure import Figure

    figure = Figure(figsize=(6.0, 3.6), layout="constrained")
    ax = figure.subplots()
    gens = curve[:, 0]
    ax.plot(gens, curve[:, 2], label="best candidate", color="#55a868")
    ax.plot(gens, curve[:, 3], label="mean candidate", color="#8c8c8c")
    ax.plot(gens, curve[:, 4], label="kept network", color="#dd8452")
    ax.plot(gens, curve[:, 6], label="rule controller (distance)", color="#4c72b0", linestyle="--")
    ax.set_xlabel("generation")
    ax.set_ylabel("fitness, world units")
    ax.set_title(f"colony evolve ({optimizer})")
    ax.legend(fontsize="small")
    with atomic_output(path) as aside:
        figure.savefig(aside, dpi=110)


def run(args: argparse.Namespace) -> int:
    from colony.learning.evolution import evolve, held_out

    check_output_file(args.out)
    paths = output_paths(args.out)
    check_rerun(args, "state")
    config = _config(args)
    if args.eval_robot_model is not None:
        from colony.sim.robot_model import resolve_robot_model

        resolve_robot_model(args.eval_robot_model, name="--eval-robot-model")  # refused before the run
    with OutputLock.file(paths["weights"]):  # the run's claim on all its files
        if not args.resume and not args.force:
            present = [str(p) for key, p in paths.items() if key in ("weights", "state") and p.exists()]
            if present:
                raise ConfigError(f"{present[0]!r} exists; --resume to continue that run, or --force to start afresh")
        result = evolve(config, state_path=paths["state"], resume=args.resume, progress=not args.quiet)
        result.controller.save(paths["weights"])
        _write_curve(paths["curve"], result.curve)
        _plot_curve(paths["plot"], result.curve, config.optimizer.value)
        check = held_out(config, result.controller, robot_model=args.eval_robot_model)
        summary = {"config": config.to_dict(), "generations": result.generations,
                   "eval_robot_model": args.eval_robot_model or config.robot_model,
                   "resumed_from": result.resumed_from,
                   "seconds": float(result.curve[-1, 1]) if len(result.curve) else 0.0, "held_out": check}
        write_text(paths["summary"], json.dumps(summary, indent=2) + "\n")
    print(f"evolved {result.generations} generations ({config.optimizer.value}, {config.fitness.value} fitness); "
          f"weights in {paths['weights']}")
    print(f"unseen {config.world} layouts, {check['robots']} robots ({args.eval_robot_model or config.robot_model} "
          f"model), {config.steps} steps: network "
          f"{check['network_distance']:.1f} world units, {check['network_cells']:.1f} cells, "
          f"{check['network_stuck']} stuck; rule controller {check['rule_distance']:.1f}, "
          f"{check['rule_cells']:.1f} cells, {check['rule_stuck']} stuck")
    return 0
