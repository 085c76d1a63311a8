"""Simulator speed: PettingZoo dict API and the batched core, quiet and beside CPU-bound neighbours.

Prints, in one run, after another process filled numba's cache with every kernel (``load.py``):
the first-run cost with a cold and a warm cache; env-steps/s of the dict API; agent-steps/s of
the batched core (``Swarm.sense`` + ``Swarm.step``) on the default thread budget; and at 100,000
robots the core on 1 and 2 threads; the core with a robot model (worn actuators and IR sensors:
lag, latency, dead band, response curve, noise, dropout) beside the ideal one. Targets on 2 cores: the dict API at 10 robots keeps at least
40% of its quiet rate beside one neighbour; the core beside one neighbour never falls below 0.9x
of its quiet single-thread rate; quiet, 2 threads over 1 is at least 1.8x at 100,000 robots; with a robot model the core keeps at
least 0.7x of the ideal model's agent-steps/s, quiet and beside the neighbours.

Run: ``python benchmarks/bench_sim.py [--quick] [--neighbours K] [--only robot-model]``.
"""

from __future__ import annotations

import argparse
import os
import resource
import statistics
import subprocess
import sys
import tempfile
import time

import numpy as np

import colony
from colony import Swarm, make_world, random_poses
from colony.sim.robot_model import preset
from load import add_arguments, columns, header, neighbours, quiet_and_loaded, row, thread_scaling


def _rate(run, seconds: float) -> float:
    run()  # warm up (and compile)
    count = 0
    start = time.perf_counter()
    while (elapsed := time.perf_counter() - start) < seconds:
        run()
        count += 1
    return count / elapsed


def env_rate(num_robots: int, seconds: float) -> float:
    """env-steps/s of ``parallel_env`` stepped with fixed actions (maze 40x40)."""
    env = colony.parallel_env(world="maze", num_robots=num_robots, max_cycles=10**9)
    env.reset(seed=0)
    rng = np.random.default_rng(0)
    actions = {a: rng.uniform(-2, 2, 2).astype(np.float32) for a in env.agents}
    return _rate(lambda: env.step(actions), seconds)


FULL_MODEL = preset("worn").replace(**{name: getattr(preset("ir-sensors"), name) for name in (
    "response_distance_wu", "response_reading_wu", "noise_sd_wu", "dead_zone_wu", "ceiling_wu",
    "dropout_probability")}, name="worn + ir-sensors")
"""Every part of the robot model at work: the worn preset's actuators and the ir-sensors preset's sensors."""


def core_rate(num_robots: int, seconds: float, robot_model=None) -> float:
    """agent-steps/s of ``Swarm.sense`` + ``Swarm.step`` (maze 64x64), with ``robot_model`` if given."""
    world = make_world("maze", 64, seed=0)
    rng = np.random.default_rng(0)
    swarm = Swarm(world, random_poses(world, num_robots, rng), robot_model=robot_model, rng=rng)
    actions = rng.uniform(-2, 2, size=(num_robots, 2))

    def step() -> None:
        swarm.sense()
        swarm.step(actions)

    return _rate(step, seconds) * num_robots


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


def robot_model_rates(seconds: float, k: int, rounds: int = 3) -> None:
    """The core ideal and with :data:`FULL_MODEL`, quiet and beside ``k`` neighbours, and the ratios (target >= 0.7x).

    The two are measured in turns within each round, so both meet the same load; medians of ``rounds``.
    """
    print(f"Batched core with a robot model ({FULL_MODEL.name}), {colony.get_threads()} threads")
    for n in (1_000, 100_000):
        rates: dict[tuple[str, bool], list[float]] = {}
        for _ in range(rounds):
            for loaded in (False, True) if k > 0 else (False,):
                with neighbours(k if loaded else 0):
                    rates.setdefault(("ideal", loaded), []).append(core_rate(n, seconds))
                    rates.setdefault(("model", loaded), []).append(core_rate(n, seconds, FULL_MODEL))
        median = {key: statistics.median(values) for key, values in rates.items()}
        for kind in ("ideal", "model"):
            print(row(f"{n:>7} robots, {kind}", median[(kind, False)], median.get((kind, True)), "agent-steps/s"))
        ratio = f"  model / ideal at {n:,} robots: quiet {median[('model', False)] / median[('ideal', False)]:.2f}x"
        if k > 0:
            ratio += f", beside {k} neighbour(s) {median[('model', True)] / median[('ideal', True)]:.2f}x"
        print(ratio + " (target >= 0.7x)")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="short measurement windows")
    parser.add_argument("--only", choices=["robot-model"], default=None,
                        help="measure only the core with and without a robot model")
    add_arguments(parser)
    args = parser.parse_args(argv)
    seconds = 0.5 if args.quick else 2.0
    k = args.neighbours

    header("colony simulator benchmark", k)
    if args.only == "robot-model":
        print(columns(k))
        robot_model_rates(seconds, k)
        return 0
    with tempfile.TemporaryDirectory() as cold:
        print(f"first run, cold numba cache : {first_run_seconds(cold):7.2f} s (compiles every kernel)")
    print(f"first run, warm numba cache : {first_run_seconds(None):7.2f} s\n")
    print(columns(k))
    print("PettingZoo dict API (maze 40x40)")
    for n in (10, 100):
        quiet, loaded = quiet_and_loaded(lambda: env_rate(n, seconds), k)
        print(row(f"{n:>7} robots", quiet, loaded, "env-steps/s"))
    print(f"Batched core, sense + step (maze 64x64), {colony.get_threads()} threads")
    for n in (10, 1_000, 100_000):
        quiet, loaded = quiet_and_loaded(lambda: core_rate(n, seconds), k)
        print(row(f"{n:>7} robots", quiet, loaded, "agent-steps/s"))
    print("Batched core at 100,000 robots by thread budget")
    thread_scaling(lambda: core_rate(100_000, seconds), k, "agent-steps/s")
    robot_model_rates(seconds, k)
    peak_mib = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    print(f"peak memory (max RSS): {peak_mib:.0f} MiB")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
