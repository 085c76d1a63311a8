"""``colony reproduce``: the paper's experiment (Figure 4) as independent replicates, with each claim's statistics."""

from __future__ import annotations

import argparse
import time
from pathlib import Path

from colony.commands.arguments import count, natural

__all__ = ["add_parser", "run"]


def add_parser(sub: argparse._SubParsersAction) -> None:
    from colony.commands.study_flags import add_run_flags, add_setting_flags

    p = sub.add_parser(
        "reproduce", help="run the paper's experiment over independent seeds and test each of its claims",
        description="Each seed is one replicate: its own worlds, recording, training and test. Writes "
                    "results.json, robots.csv, figure4_distance.png, findings.png and the first seed's network.",
    )
    p.add_argument("--out", default="results", help="results folder, created if missing (default: results)")
    p.add_argument("--config", default=None, help="TOML file of settings (keys as the flags below, with _)")
    p.add_argument("--seed", type=natural, default=None, help="a single seed (same as --seeds N)")
    add_run_flags(p)
    add_setting_flags(p)
    for action in p._actions:  # --trials keeps its message for a bad count
        if action.dest == "trials":
            action.type = count
    p.set_defaults(run=run)


def _report_modules() -> None:
    """Load the report's modules (scipy.stats, matplotlib: about a second) while the last tasks run."""
    import colony.study.figures
    import colony.study.report  # noqa: F401


def run(args: argparse.Namespace) -> int:
    from colony.commands.study_flags import config_from_args, print_tasks, study_output
    from colony.study.config import config_from_mapping
    from colony.study.runner import Task, run_tasks

    start = time.perf_counter()
    if args.seed is not None and args.seeds is None:
        args.seeds = (args.seed,)
    base, _ = config_from_args(args)
    config = config_from_mapping(base)
    with study_output(args.out, "results.json", args) as out:
        tasks = [Task("default", config, s) for s in config.seeds]
        summary = run_tasks(tasks, out, jobs=args.jobs, ray=args.ray, ray_address=args.ray_address,
                            resume=args.resume, progress=not args.quiet, meanwhile=_report_modules,
                            verify=args.verify, verify_all=args.verify_all)
        from colony.study.figures import effects_figure, figure4
        from colony.study.report import summary_lines, variant_report, write_results, write_robots_csv

        results = list(summary.results.values())
        report = variant_report(config, results)
        written = [
            write_results(report, out / "results.json"),
            write_robots_csv({"default": results}, out / "robots.csv"),
            figure4(report, out / "figure4_distance.png"),
            effects_figure(report["findings"], out / "findings.png",
                           title=f"Effect sizes over {len(results)} seeds"),
        ]
        written += _first_networks(config, results[0], out)
    print(format_table(report["distance"]))
    print()
    print("\n".join(summary_lines(report)))
    print_tasks(summary, out, "reproduce")
    print(f"Wrote {', '.join(p.name for p in written)} to {out} in {time.perf_counter() - start:.1f} s")
    return 0


def _first_networks(config, result, out: Path) -> list[Path]:
    """The first seed's trained networks as weights files (``neural_controller.npz`` for the paper's)."""
    import numpy as np

    from colony.control.mlp import MLPController
    from colony.sim.robot import RobotSpec

    spec = RobotSpec()
    paths = []
    for name, info in result["training"].items():
        if "chromosome" not in info:
            continue
        net = MLPController.from_chromosome(
            np.asarray(info["chromosome"]), n_inputs=spec.num_sensors, n_hidden=info["n_hidden"], n_outputs=2,
            bias=info["bias"], input_scale=1.0 / spec.max_range, output_scale=spec.max_wheel_speed,
        )
        path = out / f"{name}_controller.npz"
        net.save(path)
        paths.append(path)
    return paths


def format_table(distance) -> str:
    """The pooled distance table as aligned text."""
    lines = [f"{'world':<10} {'controller':<10} {'steps':>6} {'mean':>9} {'std':>9} {'stuck':>6}"]
    for world, row in distance.items():
        for name, cell in row.items():
            lines.append(f"{world:<10} {name:<10} {cell['steps']:>6} {cell['mean']:>9.2f} {cell['std']:>9.2f} "
                         f"{cell['stuck']:>6}")
    return "\n".join(lines)
