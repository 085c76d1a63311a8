"""How robust the reproduced findings are: the paper's study over many root seeds.

For each seed, runs the whole study (``colony reproduce`` without writing files) and prints
the Maze and Aggregate ratios and which of the paper's findings fail; then how often each
finding held. Run: ``python benchmarks/bench_findings.py [--seeds 10]``.
"""

from __future__ import annotations

import argparse
import collections
import tempfile
import time

from colony.learning.experiment import ExperimentConfig, check_findings, run_experiment


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=10, help="root seeds 0 .. N-1 (default 10)")
    args = parser.parse_args(argv)
    failures: collections.Counter[str] = collections.Counter()
    start = time.perf_counter()
    print(f"{'seed':>4} {'maze neural/rule':>16} {'aggregate neural/rule':>21} {'maze neural stuck':>17}  findings not met")
    with tempfile.TemporaryDirectory() as workdir:
        for seed in range(args.seeds):
            result = run_experiment(ExperimentConfig(seed=seed), workdir=workdir)
            d = result.distance
            failed = check_findings(d)
            failures.update(failed)
            print(f"{seed:>4} {d['maze']['neural']['mean'] / d['maze']['rule']['mean']:>16.2f} "
                  f"{d['aggregate']['neural']['mean'] / d['aggregate']['rule']['mean']:>21.2f} "
                  f"{d['maze']['neural']['stuck']:>17}  {'; '.join(failed) or '-'}")
    print(f"\n{args.seeds} seeds in {time.perf_counter() - start:.0f} s; findings that failed:")
    for claim, count in failures.most_common():
        print(f"  {count:>2} of {args.seeds}: {claim}")
    if not failures:
        print("  none")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
