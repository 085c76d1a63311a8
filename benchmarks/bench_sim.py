"""Simulator speed: PettingZoo dict API and the batched core, with peak memory and compile cost.

Run: ``python benchmarks/bench_sim.py`` (``--quick`` for a short run).
"""

from __future__ import annotations

import argparse
import os
import resource
import subprocess
import sys
import tempfile
import time

import numpy as np

import colony
from colony import Swarm, make_world, random_poses


def _rate(run, seconds: float) -> tuple[float, int]:
    run()  # warm up (and compile)
    count = 0
    start = time.perf_counter()
    while (elapsed := time.perf_counter() - start) < seconds:
        run()
        count += 1
    return count / elapsed, count


def bench_env(num_robots: int, seconds: float) -> float:
    env = colony.parallel_env(world="maze", num_robots=num_robots, max_cycles=10**9)
    env.reset(seed=0)
    rng = np.random.default_rng(0)
    actions = {a: rng.uniform(-2, 2, 2).astype(np.float32) for a in env.agents}
    rate, _ = _rate(lambda: env.step(actions), seconds)
    return rate


def bench_core(num_robots: int, seconds: float) -> float:
    world = make_world("maze", 64, seed=0)
    rng = np.random.default_rng(0)
    swarm = Swarm(world, random_poses(world, num_robots, rng))
    actions = rng.uniform(-2, 2, size=(num_robots, 2))

    def step() -> None:
        swarm.sense()
        swarm.step(actions)

    rate, _ = _rate(step, seconds)
    return rate * num_robots


_FIRST_RUN = (
    "import time; t = time.perf_counter(); import numpy as np, colony;"
    "w = colony.make_world('maze', 20, seed=0);"
    "s = colony.Swarm(w, colony.random_poses(w, 600, np.random.default_rng(0)));"
    "s.sense(); s.step(np.zeros((600, 2))); s = colony.Swarm(w, s.poses[:2]); s.sense(); s.step(np.zeros((2, 2)));"
    "print(time.perf_counter() - t)"
)


def first_run_seconds(cache_dir: str | None) -> float:
    """Wall time of import + first sense/step (serial and parallel kernels) in a new process."""
    env = dict(os.environ)
    if cache_dir is not None:
        env["NUMBA_CACHE_DIR"] = cache_dir
    out = subprocess.run([sys.executable, "-c", _FIRST_RUN], env=env, capture_output=True, text=True, check=True)
    return float(out.stdout.strip().splitlines()[-1])


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--quick", action="store_true", help="short measurement windows")
    args = parser.parse_args(argv)
    seconds = 0.5 if args.quick else 3.0

    print(f"colony simulator benchmark ({os.cpu_count()} cores, numba threads: "
          f"{__import__('numba').config.NUMBA_NUM_THREADS})")
    with tempfile.TemporaryDirectory() as cold:
        print(f"first run, cold numba cache : {first_run_seconds(cold):7.2f} s (compiles every kernel)")
    print(f"first run, warm numba cache : {first_run_seconds(None):7.2f} s")
    print()
    print("PettingZoo dict API (maze 40x40)")
    for n in (10, 100):
        rate = bench_env(n, seconds)
        print(f"  {n:>6} robots: {rate:>12,.0f} env-steps/s  {rate * n:>14,.0f} agent-steps/s")
    print("Batched core, sense + step (maze 64x64)")
    for n in (10, 1_000, 100_000):
        rate = bench_core(n, seconds)
        print(f"  {n:>6} robots: {rate:>14,.0f} agent-steps/s")
    peak_mib = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    print(f"peak memory (max RSS): {peak_mib:.0f} MiB")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
