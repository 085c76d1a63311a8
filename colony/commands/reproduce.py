"""``colony reproduce``: the paper's whole experiment (Figure 4) and its outputs."""

from __future__ import annotations

import argparse
import time

from colony.commands.arguments import count, natural, output_dir

__all__ = ["add_parser", "run"]


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("reproduce", help="run the paper's whole experiment (Figure 4) and write its outputs")
    p.add_argument("--out", default="results", help="results folder, created if missing (default: results)")
    p.add_argument("--seed", type=natural, default=0, help="root seed of the whole experiment (default: 0)")
    p.add_argument("--trials", type=count, default=1_000_000,
                   help="genetic training budget, in trials (one mutation each; default: 1000000)")
    p.add_argument("--quiet", action="store_true", help="no progress bars (default: shown)")
    p.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    from colony.learning.experiment import (
        ExperimentConfig, check_findings, format_table, rule2_examples, run_experiment, write_outputs,
    )
    from colony.learning.training import TrainingConfig

    start = time.perf_counter()
    training = TrainingConfig(max_trials=args.trials)
    config = ExperimentConfig(seed=args.seed, training=training)
    output_dir(args.out)
    result = run_experiment(config, workdir=args.out, progress=not args.quiet)
    paths = write_outputs(result, args.out)
    print(format_table(result.distance))
    failed = check_findings(result.distance)
    print()
    if failed:
        print("Findings of the paper NOT reproduced by this run:")
        for claim in failed:
            print(f"  - {claim}")
    else:
        print("All findings of the paper checked here are reproduced.")
    print(f"Training: {result.training.trials:,} trials, error {result.training.base_error:.3g} -> "
          f"{result.training.train_error:.3g} in {result.training.elapsed:.1f} s")
    corners = rule2_examples(result)
    print(f"Training set: {len(result.dataset)} examples, {corners} of them with Rule 2 (corner escape) firing")
    if corners < 3:
        print("  Too few corner escapes were recorded for the network to learn them; expect neural robots "
              "to get stuck (try another --seed).")
    print(f"Wrote {', '.join(p.name for p in paths.values())} to {args.out} in {time.perf_counter() - start:.1f} s")
    return 0
