"""``colony train``: an MLP controller trained on recordings with the paper's genetic algorithm, on its settings.

By default the network has no bias terms (eq. 3) and a mutation is kept if it lowers the
error of the example just presented (Section III), as in ``colony reproduce``; ``--bias`` and
``--acceptance dataset`` give the project's alternatives (faster to fit, not the paper's).
"""

from __future__ import annotations

import argparse
import sys

from colony.commands.arguments import add_threads_flag, count, natural, new_output, positive_number, recorded_robot

__all__ = ["add_parser", "run"]


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("train", help="train an MLP controller on recorded data with the paper's GA")
    p.add_argument("datasets", nargs="+", help="one or more .cds recordings (simulator or robots)")
    p.add_argument("--out", required=True, help="weights file to write (.npz); required")
    p.add_argument("--force", action="store_true", help="replace an existing --out (default: refuse it)")
    p.add_argument("--hidden", type=count, default=10, help="hidden units of the network (default: 10)")
    p.add_argument("--bias", action=argparse.BooleanOptionalAction, default=False,
                   help="bias terms in the hidden and output units (default: none, the paper's eq. 3)")
    p.add_argument("--acceptance", choices=("example", "dataset"), default="example",
                   help="keep a mutation if it lowers the error of the example just presented (the paper's "
                        "Section III) or of the whole set (default: example)")
    p.add_argument("--trials", type=count, default=1_000_000,
                   help="training budget, in trials (one mutation each; default: 1000000)")
    p.add_argument("--seconds", type=positive_number, default=None,
                   help="wall-time budget, in seconds (default: none, the trial budget alone)")
    p.add_argument("--seed", type=natural, default=0, help="seed of the initial weights and mutations (default: 0)")
    p.add_argument("--quiet", action="store_true", help="no progress bar (default: shown)")
    add_threads_flag(p)
    p.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    from colony.learning.dataset import load_dataset, load_notes
    from colony.learning.training import TrainingConfig, train

    with new_output(args.out, force=args.force, inputs=args.datasets):
        dataset = load_dataset(args.datasets)
        for name, part, rows in zip(args.datasets, dataset.metadata["parts"], dataset.metadata["part_rows"]):
            for note in load_notes(name, part, rows):
                print(f"colony train: {note}", file=sys.stderr)
        x, y = dataset.training_arrays()
        spec = recorded_robot(dataset.metadata)
        config = TrainingConfig.paper(hidden=args.hidden, trials=args.trials, seed=args.seed,
                                      max_seconds=args.seconds, bias=args.bias, acceptance=args.acceptance)
        result = train(x, y, config, input_scale=1.0 / spec.max_range, output_scale=spec.max_wheel_speed,
                       progress=not args.quiet)
        result.controller.period_s = spec.dt  # the period the recording's rows were taken at
        result.controller.save(args.out)  # whole or not at all: written aside and renamed
    paper = "the paper's" if not config.bias and config.acceptance == "example" else "not the paper's"
    print(f"trained on {len(x)} rows ({'with' if config.bias else 'no'} bias, {config.acceptance} acceptance: "
          f"{paper} settings): error {result.base_error:.3g} -> {result.train_error:.3g} "
          f"({result.trials:,} trials, {result.stop_reason}); weights in {args.out}")
    return 0
