"""How fast the study runs: tasks on 1 and 2 jobs, Ray beside the local pool, and colony reproduce.

Prints, in one run, after another process filled numba's cache with every kernel (``load.py``),
each figure quiet and beside ``--neighbours`` CPU-bound processes:

1. seconds per task on the default task (one seed of ``colony reproduce``'s settings) with
   ``--jobs 1`` and ``--jobs 2`` (this process one of the jobs), and on a local Ray instance of
   2 CPUs already running, as on a cluster (target: Ray within 10% of the local pool);
2. the wall time of ``colony reproduce`` on defaults (all cores) beside ``--jobs 1``, each a new
   process as a user runs it (targets on 2 cores: at least 1.6x faster quiet, never slower
   beside a CPU-bound process);
3. ``colony reproduce`` on a cold numba cache (every kernel compiles) and a warm one.

Run: ``python benchmarks/bench_study.py [--tasks 4] [--neighbours K] [--skip-reproduce]``.
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from colony.study.config import StudyConfig
from colony.study.runner import Task, run_tasks, warm
from load import add_arguments, columns, header, quiet_and_loaded, row


def _per_task(tasks: list[Task], **kwargs):
    def measure() -> float:
        with tempfile.TemporaryDirectory() as out:
            start = time.perf_counter()
            run_tasks(tasks, Path(out), progress=False, **kwargs)
            return (time.perf_counter() - start) / len(tasks)
    return measure


def _reproduce(*flags: str, env: dict[str, str] | None = None):
    def measure() -> float:
        with tempfile.TemporaryDirectory() as out:
            start = time.perf_counter()
            subprocess.run([sys.executable, "-m", "colony.cli", "reproduce", "--out", out, "--quiet", *flags],
                           env=env, check=True, stdout=subprocess.DEVNULL)
            return time.perf_counter() - start
    return measure


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--tasks", type=int, default=4, help="default tasks per measurement (default: 4)")
    parser.add_argument("--skip-reproduce", action="store_true", help="leave out the colony reproduce runs")
    add_arguments(parser)
    args = parser.parse_args(argv)
    k = args.neighbours
    header("colony study benchmark", k)
    config = StudyConfig(seeds=tuple(range(args.tasks)))
    tasks = [Task("default", config, s) for s in config.seeds]
    warm()
    print(f"Default task (trials {config.training.trials:,}, {config.robots} robots x {config.repetitions} repetitions), "
          f"{len(tasks)} tasks per run")
    print(columns(k))
    one = quiet_and_loaded(_per_task(tasks, jobs=1), k, rounds=2)
    print(row("local, --jobs 1", *one, "s/task", spec=".2f"))
    two = quiet_and_loaded(_per_task(tasks, jobs=2), k, rounds=2)
    print(row("local, --jobs 2", *two, "s/task", spec=".2f"))
    print(f"  quiet, --jobs 2 speed-up: {one[0] / two[0]:.2f}x")
    try:
        import ray
    except ImportError:
        print("  Ray: not installed (pip install -e '.[cluster]')")
    else:
        ray.init(num_cpus=1, include_dashboard=False, log_to_driver=False)  # running before, as a cluster is
        try:
            on_ray = quiet_and_loaded(_per_task(tasks, jobs=2, ray=True), k, rounds=2)
        finally:
            ray.shutdown()
        print(row("Ray, running instance", *on_ray, "s/task", spec=".2f"))
        print(f"  quiet, Ray / local pool time per task: {on_ray[0] / two[0]:.2f} (target <= 1.10)")
    if args.skip_reproduce:
        return 0
    print("\ncolony reproduce on defaults (10 seeds), a new process each")
    print(columns(k))
    jobs1 = quiet_and_loaded(_reproduce("--jobs", "1"), k, rounds=2)
    print(row("--jobs 1", *jobs1, "s wall", spec=".1f"))
    default = quiet_and_loaded(_reproduce(), k, rounds=2)
    print(row(f"default ({os.cpu_count()} cores)", *default, "s wall", spec=".1f"))
    print(f"  quiet, default / --jobs 1 speed-up: {jobs1[0] / default[0]:.2f}x (target >= 1.6x)")
    if default[1] is not None and jobs1[1] is not None:
        print(f"  beside {k} neighbour(s): {jobs1[1] / default[1]:.2f}x (target >= 1.0x)")
    with tempfile.TemporaryDirectory() as cache:
        env = {**os.environ, "NUMBA_CACHE_DIR": cache}
        cold = _reproduce(env=env)()
        warm_s = _reproduce(env=env)()
    print(f"  default, cold numba cache {cold:.1f} s, warm {warm_s:.1f} s (quiet)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
