"""How fast the study runs: tasks per second with 1 and 2 jobs, Ray beside the local pool, and the default reproduce.

Prints, in one run:
1. tasks per second on the default task (one seed of ``colony reproduce``'s settings) with
   ``--jobs 1`` and ``--jobs 2`` (target: at least 1.8x with 2);
2. seconds per task on a local Ray instance (2 CPUs) beside the local pool on the same tasks
   (target: within 10%), when Ray is installed;
3. the wall time of ``colony reproduce --out DIR`` on defaults, cold (an empty numba cache, so
   every kernel compiles) and warm (target: under 60 s warm).
CPU seconds are printed beside wall seconds: on a shared machine the wall time says as much
about the other load as about the study.

Run: ``python benchmarks/bench_study.py [--tasks 4] [--skip-reproduce]``.
"""

from __future__ import annotations

import argparse
import os
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from colony.study.config import StudyConfig
from colony.study.runner import Task, run_tasks, warm


def _cpu() -> float:
    own = resource.getrusage(resource.RUSAGE_SELF)
    kids = resource.getrusage(resource.RUSAGE_CHILDREN)
    return own.ru_utime + own.ru_stime + kids.ru_utime + kids.ru_stime


def _timed(label: str, tasks: list[Task], **kwargs) -> float:
    with tempfile.TemporaryDirectory() as out:
        wall, cpu = time.perf_counter(), _cpu()
        run_tasks(tasks, Path(out), progress=False, **kwargs)
        wall, cpu = time.perf_counter() - wall, _cpu() - cpu
    print(f"  {label:<28} {len(tasks) / wall:6.3f} tasks/s  {wall / len(tasks):6.2f} s/task  "
          f"({wall:.1f} s wall, {cpu:.1f} s CPU in this process and its pool)")
    return wall


def _reproduce(label: str, env: dict[str, str]) -> None:
    with tempfile.TemporaryDirectory() as out:
        wall = time.perf_counter()
        before = resource.getrusage(resource.RUSAGE_CHILDREN)
        subprocess.run([sys.executable, "-m", "colony.cli", "reproduce", "--out", out, "--quiet"], env=env,
                       check=True, stdout=subprocess.DEVNULL)
        after = resource.getrusage(resource.RUSAGE_CHILDREN)
        wall = time.perf_counter() - wall
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    print(f"  colony reproduce, {label:<5}  {wall:6.1f} s wall  ({cpu:.1f} s CPU)")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--tasks", type=int, default=4, help="default tasks per measurement (default: 4)")
    parser.add_argument("--skip-reproduce", action="store_true", help="leave out the cold/warm reproduce runs")
    args = parser.parse_args(argv)
    config = StudyConfig(seeds=tuple(range(args.tasks)))
    tasks = [Task("default", config, s) for s in config.seeds]
    print(f"load average at start: {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores")
    warm()
    print(f"Default task (trials {config.trials:,}, {config.robots} robots x {config.repetitions} repetitions):")
    one = _timed("local, --jobs 1", tasks, jobs=1)
    two = _timed("local pool, --jobs 2", tasks, jobs=2)
    print(f"  speed-up with 2 jobs: {one / two:.2f}x (target >= 1.8x)")
    try:
        import ray  # noqa: F401
    except ImportError:
        print("  Ray: not installed (pip install -e '.[cluster]')")
    else:
        on_ray = _timed("Ray, local instance, 2 CPUs", tasks, jobs=2, ray=True)
        print(f"  Ray / local pool time per task: {on_ray / two:.2f} (target <= 1.10)")
    if not args.skip_reproduce:
        with tempfile.TemporaryDirectory() as cache:
            env = {**os.environ, "NUMBA_CACHE_DIR": cache}
            _reproduce("cold", env)
            _reproduce("warm", env)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
