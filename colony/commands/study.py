"""``colony study CONFIG``: a grid of variants x seeds, every variant's findings side by side."""

from __future__ import annotations

import argparse
import time


__all__ = ["add_parser", "run"]


def add_parser(sub: argparse._SubParsersAction) -> None:
    from colony.commands.study_flags import add_run_flags, add_setting_flags

    p = sub.add_parser(
        "study", help="run a grid of variants x seeds from a TOML config and compare their findings",
        description="CONFIG holds base settings (the keys of `colony reproduce --config`) and [variants.NAME] "
                    "tables of overrides. Flags override the base of every variant. Writes study.json, "
                    "study.md (the side-by-side table), robots.csv, variants.png, a transfer heatmap when "
                    "variants differ in train_world, and each variant's results under variants/NAME/.",
    )
    p.add_argument("config", help="study TOML file (see studies/)")
    p.add_argument("--out", required=True, help="results folder, created if missing")
    p.add_argument("--baseline", default=None,
                   help="variant every other is contrasted with, claim by claim on shared seeds (default: the first)")
    add_run_flags(p)
    add_setting_flags(p)
    p.set_defaults(run=run)


def _report_modules() -> None:
    """Load the comparison's modules (scipy.stats, matplotlib: about a second) while the last tasks run."""
    import colony.study.comparison  # noqa: F401


def run(args: argparse.Namespace) -> int:
    from colony.study.config import config_from_mapping, layered
    from colony.commands.study_flags import config_from_args, print_tasks, study_output
    from colony.study.runner import Task, run_tasks

    start = time.perf_counter()
    base, variants = config_from_args(args, allow_variants=True)
    if not variants:
        variants = {"base": {}}
    configs = {name: config_from_mapping(layered(base, over), where=f"{args.config} [variants.{name}]")
               for name, over in variants.items()}
    with study_output(args.out, "study.json", args) as out:
        tasks = [Task(name, config, s) for name, config in configs.items() for s in config.seeds]
        summary = run_tasks(tasks, out, jobs=args.jobs, ray=args.ray, ray_address=args.ray_address,
                            resume=args.resume, progress=not args.quiet, meanwhile=_report_modules,
                            verify=args.verify, verify_all=args.verify_all)
        by_variant = {name: [summary.results[(name, s)] for s in config.seeds] for name, config in configs.items()}
        from colony.study.comparison import write_study

        table, written = write_study(configs, by_variant, out, baseline=args.baseline)
    print(table)
    print_tasks(summary, out, "study")
    print(f"Wrote {', '.join(p.name for p in written)} to {out} in {time.perf_counter() - start:.1f} s")
    return 0
