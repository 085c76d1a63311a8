"""Speed and quality of the genetic training against an L-BFGS-trained network of the same shape.

Prints, for about 500 examples with 7 inputs and 2 outputs and hidden sizes 5, 10 and 20: trials
per second (one trial = one mutation plus the evaluation deciding on it), the final training
and held-out errors after a fixed trial budget, and the same errors for scikit-learn's
``MLPRegressor(solver="lbfgs", activation="logistic", alpha=1e-3)`` (best training error of
three restarts). Errors are eq. 5 in scaled output units (``actions / max_wheel_speed``).
Then the two acceptance criteria compared at the same budget.

The synthetic set is shaped like the paper's: seven ranges uniform in ``[0, max_range]``;
left wheel ``gain * (r0 + r1 + r2)``, right wheel ``gain * (r4 + r5 + r6)`` with
``gain = max_wheel_speed / (3 * max_range)``, and the right wheel reversed when the sum of all
seven is below ``0.45 * 7 * max_range`` (about a third of the examples), a discontinuity
neither learner fits exactly. ``--data PATH`` uses a recorded dataset instead.

Trials per second are also measured beside ``--neighbours`` CPU-bound processes (default 1),
after another process filled numba's cache with every kernel (``load.py``).

Run: ``python benchmarks/bench_training.py`` (about a minute) or ``--quick``; ``--neighbours K``.
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import tempfile
import time
import warnings
from collections.abc import Sequence

import numpy as np

from colony.control.mlp import DEFAULT_MAX_RANGE, DEFAULT_MAX_WHEEL_SPEED
from colony.learning.training import Acceptance, TrainingConfig, train
from load import add_arguments, columns, header, quiet_and_loaded, row


def rule_dataset(n: int, seed: int, max_range: float, max_speed: float) -> tuple[np.ndarray, np.ndarray]:
    """(n, 7) float32 ranges, cells, and (n, 2) float32 wheel speeds, cells/s, from the two rules."""
    rng = np.random.default_rng(seed)
    x = rng.uniform(0.0, max_range, (n, 7)).astype(np.float32)
    gain = max_speed / (3 * max_range)
    left = gain * x[:, 0:3].sum(1)
    right = gain * x[:, 4:7].sum(1)
    right = np.where(x.sum(1) < 0.45 * 7 * max_range, -right, right)
    return x, np.stack([left, right], axis=1).astype(np.float32)


def recorded_dataset(path: str, seed: int) -> tuple[tuple[np.ndarray, np.ndarray], tuple[np.ndarray, np.ndarray]]:
    """A recorded dataset split at random into 80% training and 20% held-out rows."""
    from colony import load_dataset

    x, y = load_dataset(path).training_arrays()
    order = np.random.default_rng(seed).permutation(len(x))
    cut = int(0.8 * len(x))
    return (x[order[:cut]], y[order[:cut]]), (x[order[cut:]], y[order[cut:]])


def lbfgs_reference(xs, ys, xvs, yvs, hidden: int, max_iter: int) -> tuple[float, float, float]:
    """(train error, held-out error, seconds) of the best of three L-BFGS restarts, scaled units."""
    from sklearn.neural_network import MLPRegressor

    best = (np.inf, np.inf)
    start = time.perf_counter()
    for restart in range(3):
        model = MLPRegressor(
            hidden_layer_sizes=(hidden,), solver="lbfgs", activation="logistic", alpha=1e-3,
            max_iter=max_iter, random_state=restart,
        )
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # ConvergenceWarning when max_iter is reached
            model.fit(xs, ys)
        err = float(np.mean((model.predict(xs) - ys) ** 2))
        if err < best[0]:
            best = (err, float(np.mean((model.predict(xvs) - yvs) ** 2)))
    return best[0], best[1], time.perf_counter() - start


def main(argv: Sequence[str] | None = None) -> int:
    """Run the benchmark and print its tables; returns the exit status."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="small budgets (a few seconds)")
    parser.add_argument("--data", help="recorded dataset file to use instead of the synthetic set")
    parser.add_argument("--trials", type=int, help="trial budget per run (default 4,000,000; quick 400,000)")
    parser.add_argument("--hidden", type=int, nargs="+", default=[5, 10, 20])
    parser.add_argument("--examples", type=int, default=500)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--max-range", type=float, default=DEFAULT_MAX_RANGE)
    parser.add_argument("--max-speed", type=float, default=DEFAULT_MAX_WHEEL_SPEED)
    add_arguments(parser)
    args = parser.parse_args(argv)
    try:
        import sklearn  # noqa: F401  (the L-BFGS reference)
    except ImportError:
        print("bench_training needs scikit-learn for its L-BFGS reference: "
              "python -m pip install -e '.[bench]'", file=sys.stderr)
        return 2
    trials = args.trials or (400_000 if args.quick else 4_000_000)
    lbfgs_iter = 1_000 if args.quick else 5_000

    if args.data:
        (x, y), (xv, yv) = recorded_dataset(args.data, args.seed)
        source = args.data
    else:
        x, y = rule_dataset(args.examples, args.seed, args.max_range, args.max_speed)
        xv, yv = rule_dataset(args.examples, args.seed + 1, args.max_range, args.max_speed)
        source = "synthetic two-rule set"
    scales = dict(input_scale=1.0 / args.max_range, output_scale=args.max_speed)
    xs, ys = x / args.max_range, y / args.max_speed
    xvs, yvs = xv / args.max_range, yv / args.max_speed
    print(f"data: {source}; {len(x)} training and {len(xv)} held-out examples, {x.shape[1]} inputs, "
          f"{y.shape[1]} outputs; budget {trials:,} trials per run\n")

    header("colony training benchmark", args.neighbours)
    # Compile (or load the cached kernels) before timing anything.
    for acceptance in Acceptance:
        train(x[:20], y[:20], TrainingConfig(hidden=2, trials=100, acceptance=acceptance), **scales)

    def rate() -> float:
        result = train(x, y, TrainingConfig(hidden=10, trials=trials // 10, seed=args.seed), **scales)
        return result.trials / result.elapsed

    print(columns(args.neighbours))
    print(row(f"hidden 10, {trials // 10:,} trials", *quiet_and_loaded(rate, args.neighbours), "trials/s"))
    print()

    header = (f"{'hidden':>6} {'weights':>7} {'trials/s':>10} {'GA train':>10} {'GA held':>10} "
              f"{'LBFGS train':>11} {'LBFGS held':>10} {'ratio':>6} {'GA s':>6} {'LBFGS s':>7}")
    print(header)
    print("-" * len(header))
    for hidden in args.hidden:
        config = TrainingConfig(hidden=hidden, trials=trials, seed=args.seed)
        result = train(x, y, config, **scales, validation=(xv, yv))
        ref_train, ref_held, ref_s = lbfgs_reference(xs, ys, xvs, yvs, hidden, lbfgs_iter)
        print(f"{hidden:>6} {result.controller.n_weights:>7} {result.trials / result.elapsed:>10,.0f} "
              f"{result.train_error:>10.5f} {result.validation_error:>10.5f} {ref_train:>11.5f} "
              f"{ref_held:>10.5f} {result.train_error / ref_train:>6.2f} {result.elapsed:>6.1f} {ref_s:>7.1f}")
    print("ratio = GA training error / L-BFGS training error\n")

    budget = trials // 4 if args.quick else trials // 2
    print(f"acceptance criteria, hidden 10, {budget:,} trials, seeds 0-2 (training error):")
    means = {}
    for acceptance in Acceptance:
        errors = []
        for seed in range(3):
            config = TrainingConfig(hidden=10, trials=budget, acceptance=acceptance, seed=seed)
            errors.append(train(x, y, config, **scales).train_error)
        means[acceptance] = float(np.mean(errors))
        print(f"  {acceptance.value:>8}: " + "  ".join(f"{e:.5f}" for e in errors) + f"   mean {means[acceptance]:.5f}")
    ratio = means[Acceptance.EXAMPLE] / means[Acceptance.DATASET]
    print(f"  example / dataset = {ratio:.1f}x")
    print(f"\ncolony reproduce (whole study, fresh process): {reproduce_seconds():.1f} s wall time")
    return 0


def reproduce_seconds() -> float:
    """Wall time of ``colony reproduce`` on its defaults, in a new process, as a user runs it."""
    with tempfile.TemporaryDirectory() as out:
        start = time.perf_counter()
        subprocess.run([sys.executable, "-m", "colony.cli", "reproduce", "--out", out, "--quiet"],
                       check=True, capture_output=True)
        return time.perf_counter() - start


if __name__ == "__main__":
    raise SystemExit(main())
