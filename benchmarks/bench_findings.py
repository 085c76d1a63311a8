"""How robust the reproduced findings are: each of the paper's claims over many seeds.

Runs the study on ``colony reproduce``'s settings over seeds 0 .. N-1 and prints, per claim,
its verdict, effect size with interval, and on how many seeds it held; then the seeds on which
the neural controller's training set held few corner escapes. The study runs quiet and again
beside ``--neighbours`` CPU-bound processes: the wall times side by side, and a check that the
findings are the same (a busy machine changes how long a seed takes, never its result). Run:
``python benchmarks/bench_findings.py [--seeds 20] [--jobs N] [--neighbours K]``.
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

from colony.study.config import StudyConfig
from colony.study.report import finding_line, variant_report
from colony.study.runner import Task, run_tasks
from load import add_arguments, header, neighbours


def _study(config: StudyConfig, jobs: int | None) -> tuple[float, list[dict]]:
    start = time.perf_counter()
    with tempfile.TemporaryDirectory() as out:
        summary = run_tasks([Task("default", config, s) for s in config.seeds], Path(out), jobs=jobs, progress=False)
    results = list(summary.results.values())
    for r in results:
        r.pop("seconds")  # the only value that depends on the machine
    return time.perf_counter() - start, results


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=20, help="root seeds 0 .. N-1 (default 20)")
    parser.add_argument("--jobs", type=int, default=None, help="worker processes (default: all cores)")
    add_arguments(parser)
    args = parser.parse_args(argv)
    header("colony findings benchmark", args.neighbours)
    config = StudyConfig(seeds=tuple(range(args.seeds)))
    quiet, results = _study(config, args.jobs)
    print(f"{args.seeds} seeds in {quiet:.0f} s quiet")
    if args.neighbours:
        with neighbours(args.neighbours):
            loaded, again = _study(config, args.jobs)
        print(f"{args.seeds} seeds in {loaded:.0f} s beside {args.neighbours} neighbour(s) ({loaded / quiet:.2f}x); "
              f"results {'identical' if again == results else 'DIFFERENT'} to the quiet run's")
    report = variant_report(config, results)
    for finding in report["findings"]:
        print("  " + finding_line(finding))
    few = [r["seed"] for r in results if r["recording"]["corner_escapes"] < 3]
    print(f"seeds whose training set held fewer than 3 corner escapes: {few or 'none'}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
