"""Measuring as users run colony: quiet and beside CPU-bound neighbours, on a kernel cache another run filled.

Every benchmark script takes ``--neighbours K`` (default 1) and prints each figure twice from one
run: quiet, and with K processes spinning on the CPU beside it. Before measuring, a separate
process runs every compiled kernel, the parallel variants last, so that the measured process
loads whatever that run left in numba's disk cache rather than a cache of its own making.
"""

from __future__ import annotations

import argparse
import contextlib
import os
import statistics
import subprocess
import sys
import textwrap
import time
from collections.abc import Callable, Iterator

__all__ = [
    "add_arguments", "columns", "header", "neighbours", "on_threads", "prime_kernel_cache", "quiet_and_loaded", "row",
    "thread_scaling",
]

_SPIN = "import sys; sys.stdout.write('spinning\\n'); sys.stdout.flush()\nwhile True: pass"

_PRIME = """
import numpy as np, colony
from colony import threads
from colony.sim import kernels
from colony.learning.population import evaluate_networks, evaluate_rule
world = colony.make_world("maze", 64, seed=0)
rng = np.random.default_rng(0)
n = max(kernels.PARALLEL_THRESHOLD, 2000)
for budget in (1, colony.get_threads()):  # serial kernels first, the parallel ones last
    colony.set_threads(budget)
    for interact in (False, True):
        poses = colony.random_poses(world, n, rng, min_separation=0.6 if interact else 0.0)
        swarm = colony.Swarm(world, poses, interact=interact)
        swarm.step(swarm.sense()[:, :2])
        evaluate_rule(world, poses[:640], 2, interact=interact)
    evaluate_networks(world, rng.normal(0.0, 0.5, (64, 102)), np.stack([poses[:10]] * 64), 2)
    modelled = colony.Swarm(world, poses, robot_model=colony.sim.robot_model.preset("worn"), rng=rng)
    modelled.step(modelled.sense()[:, :2])
# The parallel variants of the core run last, whatever the budget.
out = np.empty((n, 7), np.float32)
with threads.numba_threads(max(1, colony.get_threads())):
    kernels._SENSE.parallel(swarm._solid, 1.0, swarm._poses, swarm._cos_a, swarm._sin_a, 5.0, 0.25, True, out)
    new, travelled = np.empty_like(swarm._poses), np.empty(n)
    kernels._MOVE.parallel(swarm._solid, 1.0, swarm._poses, np.ones((n, 2)), 0.5, 0.1, 2.0, new, travelled)
    kernels._BLOCK.parallel(swarm._poses, new, travelled, 0.25, np.empty(n, dtype=np.bool_))
"""


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """``--neighbours K``: CPU-bound processes beside the loaded measurement (0: quiet only)."""
    parser.add_argument("--neighbours", type=int, default=1, metavar="K",
                        help="CPU-bound processes running beside the loaded measurement (default: 1; 0: quiet only)")


@contextlib.contextmanager
def neighbours(count: int) -> Iterator[None]:
    """``count`` processes that spin on the CPU for as long as the block runs (started before it begins)."""
    procs = [subprocess.Popen([sys.executable, "-c", _SPIN], stdout=subprocess.PIPE, text=True)
             for _ in range(count)]
    try:
        for proc in procs:  # each is spinning before the measurement starts
            if proc.stdout is not None:
                proc.stdout.readline()
        yield
    finally:
        for proc in procs:
            proc.kill()
        for proc in procs:
            proc.wait()


def quiet_and_loaded(measure: Callable[[], float], count: int, *, rounds: int = 3) -> tuple[float, float | None]:
    """Median of ``rounds`` measurements quiet and beside ``count`` neighbours, taken in turns."""
    quiet, loaded = [], []
    for _ in range(rounds):
        quiet.append(measure())
        if count > 0:
            with neighbours(count):
                loaded.append(measure())
    return statistics.median(quiet), statistics.median(loaded) if loaded else None


def on_threads(threads: int, measure: Callable[[], float]) -> Callable[[], float]:
    """``measure`` run on a thread budget of ``threads`` (the default budget restored after)."""
    import colony

    def run() -> float:
        with colony.threads.budget(threads):
            return measure()

    return run


def thread_scaling(measure: Callable[[], float], count: int, unit: str) -> None:
    """``measure`` on 1 and 2 threads, quiet and loaded, with the ratios the targets are stated in."""
    import colony

    rates = {}
    for threads in sorted({1, min(2, colony.threads.team_size())}):
        rates[threads] = quiet_and_loaded(on_threads(threads, measure), count)
        print(row(f"{threads} thread{'s' if threads > 1 else ''}", *rates[threads], unit))
    if 2 in rates:
        print(f"  quiet, 2 threads / 1 thread: {rates[2][0] / rates[1][0]:.2f}x (target >= 1.8x)")
        loaded = rates[2][1]
        if loaded is not None:
            print(f"  beside {count} neighbour(s), 2 threads / quiet 1 thread: {loaded / rates[1][0]:.2f}x "
                  "(target >= 0.9x)")


def prime_kernel_cache() -> float:
    """Run every kernel in a separate process (the parallel variants last); returns its wall time, s."""
    start = time.perf_counter()
    subprocess.run([sys.executable, "-c", textwrap.dedent(_PRIME)], check=True)
    return time.perf_counter() - start


def header(title: str, count: int) -> None:
    """What was measured on, and the cache run, before the figures."""
    import numba

    import colony

    primed = prime_kernel_cache()
    team = colony.threads.parallel_threads()
    if team > 1:
        with colony.threads.numba_threads(team):
            layer = numba.threading_layer()
    else:
        layer = "none (one thread)"
    print(f"{title}: {os.cpu_count()} cores, colony threads {colony.get_threads()}, numba team "
          f"{numba.config.NUMBA_NUM_THREADS}, threading layer {layer}, load average {os.getloadavg()[0]:.1f}")
    print(f"kernel cache: filled by another process running every kernel, parallel last ({primed:.1f} s)")
    if count > 0:
        print(f"loaded: beside {count} CPU-bound neighbour process{'es' if count > 1 else ''}")
    print()


def row(label: str, quiet: float, loaded: float | None, unit: str, *, width: int = 38, spec: str = ",.0f") -> str:
    """``label  quiet unit  loaded unit  loaded/quiet``, aligned; ``spec`` formats the figures."""
    text = f"  {label:<{width}} {format(quiet, spec):>14} {unit:<14}"
    if loaded is not None:
        text += f" {format(loaded, spec):>14} {unit:<14} {loaded / quiet:>6.2f}x"
    return text


def columns(count: int, *, width: int = 38) -> str:
    """The heading of :func:`row`'s columns."""
    text = f"  {'':<{width}} {'quiet':>14} {'':<14}"
    if count > 0:
        text += f" {f'{count} neighbour' + ('s' if count > 1 else ''):>14} {'':<14} {'loaded/quiet':>6}"
    return text
