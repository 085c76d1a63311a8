"""How robust the reproduced findings are: each of the paper's claims over many seeds.

Runs the study on ``colony reproduce``'s settings over seeds 0 .. N-1 and prints, per claim,
its verdict, effect size with interval, and on how many seeds it held; then the seeds on which
the neural controller's training set held few corner escapes. Run:
``python benchmarks/bench_findings.py [--seeds 20] [--jobs N]``.
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

from colony.study.config import StudyConfig
from colony.study.report import finding_line, variant_report
from colony.study.runner import Task, run_tasks


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=20, help="root seeds 0 .. N-1 (default 20)")
    parser.add_argument("--jobs", type=int, default=None, help="worker processes (default: all cores)")
    args = parser.parse_args(argv)
    config = StudyConfig(seeds=tuple(range(args.seeds)))
    start = time.perf_counter()
    with tempfile.TemporaryDirectory() as out:
        summary = run_tasks([Task("default", config, s) for s in config.seeds], Path(out), jobs=args.jobs)
    results = list(summary.results.values())
    report = variant_report(config, results)
    print(f"{args.seeds} seeds in {time.perf_counter() - start:.0f} s")
    for finding in report["findings"]:
        print("  " + finding_line(finding))
    few = [r["seed"] for r in results if r["recording"]["corner_escapes"] < 3]
    print(f"seeds whose training set held fewer than 3 corner escapes: {few or 'none'}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
