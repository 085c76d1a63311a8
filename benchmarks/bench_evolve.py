"""Population evaluation and fitness evolution speed: compiled controllers against the numpy loop.

Prints, in one run, after another process filled numba's cache with every kernel (``load.py``),
each figure quiet and beside ``--neighbours`` CPU-bound processes:

1. agent-steps/s of :func:`colony.learning.population.evaluate_networks` at P=64 networks x R=10
   robots x T=1000 steps in a 64x64 maze, beside the batched core (``colony.Swarm``) driven by
   the rule controller in numpy between steps over the same 640 robots, and the rule
   controller compiled into the population loop;
2. the batched core's scaling: agent-steps/s of the compiled rule loop at 100,000 robots with
   1 and 2 threads (and of the numpy loop, for comparison);
3. generations per second of ``colony evolve`` at its defaults, and the wall time until the
   evolved network's Maze distance (on that generation's fresh layouts) reaches the rule
   controller's on the same layouts, with the final check on unseen layouts (quiet only: a
   quality figure; generations per second are also measured beside the neighbours).

Targets on 2 cores: population evaluation beside one neighbour never below 0.9x of its quiet
single-thread rate; quiet, 2 threads over 1 at least 1.8x at 100,000 robots.

Run: ``python benchmarks/bench_evolve.py [--quick] [--neighbours K]``.
"""

from __future__ import annotations

import argparse
import os
import time

import numpy as np

import colony
from colony.control.controllers import RuleController
from colony.learning.evolution import EvolutionConfig, evolve, held_out
from colony.learning.population import evaluate_networks, evaluate_rule
from load import add_arguments, columns, header, on_threads, quiet_and_loaded, row, thread_scaling


def _rate(work: int, run):
    """A measurement: ``work`` agent-steps over the wall time of one ``run()``."""
    def measure() -> float:
        start = time.perf_counter()
        run()
        return work / (time.perf_counter() - start)
    return measure


def _numpy_rule_loop(world, poses, steps: int) -> None:
    swarm = colony.Swarm(world, poses)
    rule = RuleController()
    for _ in range(steps):
        swarm.step(rule.act(swarm.sense()))


def bench_population(steps: int, k: int) -> None:
    world = colony.make_world("maze", 64, seed=0)
    rng = np.random.default_rng(0)
    chromosomes = rng.normal(0.0, 0.7, (64, 102))
    chromosomes[:, -2:] = 0.5
    poses = np.stack([colony.random_poses(world, 10, rng) for _ in range(64)])
    evaluate_networks(world, chromosomes, poses, 2)  # compile or load
    evaluate_rule(world, poses, 2)
    work = 640 * steps
    print(f"Population evaluation, P=64 x R=10 = 640 robots, T={steps}, maze 64x64")
    print(columns(k))
    mlp = _rate(work, lambda: evaluate_networks(world, chromosomes, poses, steps))
    one = quiet_and_loaded(on_threads(1, mlp), 0)[0]
    print(row("compiled MLP networks, 1 thread", one, None, "agent-steps/s"))
    figures = quiet_and_loaded(mlp, k)
    print(row(f"compiled MLP networks, {colony.get_threads()} threads", *figures, "agent-steps/s"))
    if figures[1] is not None:
        print(f"  beside {k} neighbour(s) / quiet 1 thread: {figures[1] / one:.2f}x (target >= 0.9x)")
    fused = quiet_and_loaded(_rate(work, lambda: evaluate_rule(world, poses, steps)), k)
    print(row("compiled rule controller", *fused, "agent-steps/s"))
    loop = quiet_and_loaded(_rate(work, lambda: _numpy_rule_loop(world, poses.reshape(-1, 3), steps)), k, rounds=1)
    print(row("Swarm + RuleController (numpy)", *loop, "agent-steps/s"))
    print(f"  quiet, compiled MLP / numpy loop: {figures[0] / loop[0]:.1f}x")


def bench_scaling(robots: int, steps: int, k: int) -> None:
    world = colony.make_world("maze", 64, seed=0)
    poses = colony.random_poses(world, robots, np.random.default_rng(1))
    evaluate_rule(world, poses[:16], 2)
    print(f"Batched core scaling, {robots:,} robots, rule controller compiled in, maze 64x64")
    print(columns(k))
    thread_scaling(_rate(robots * steps, lambda: evaluate_rule(world, poses, steps)), k, "agent-steps/s")


def generations_per_second(generations: int, k: int) -> None:
    config = EvolutionConfig(generations=generations)

    def measure() -> float:
        start = time.perf_counter()
        evolve(config)
        return generations / (time.perf_counter() - start)

    measure()  # compile or load
    rate = quiet_and_loaded(measure, k, rounds=1)
    print(columns(k))
    print(row(f"colony evolve, {generations} generations", *rate, "generations/s", spec=".2f"))


def bench_evolve(generations: int | None) -> None:
    config = EvolutionConfig() if generations is None else EvolutionConfig(generations=generations)
    rows = []
    start = time.perf_counter()
    result = evolve(config, on_generation=lambda row, _: rows.append(row))
    wall = time.perf_counter() - start
    curve = result.curve
    print(f"colony evolve defaults ({config.optimizer.value}, P={config.population}, {config.worlds} x "
          f"{config.robots} robots, T={config.steps}, {config.world} {config.world_size}x{config.world_size})")
    print(f"  {result.generations} generations in {wall:.1f} s (first-call compile included): "
          f"{result.generations / wall:.2f} generations/s")
    reached = np.flatnonzero(curve[:, 5] >= curve[:, 6])
    if len(reached):
        g = int(reached[0])
        print(f"  kept network's distance reaches the rule controller's at generation {g}, "
              f"{curve[g, 1]:.1f} s: {curve[g, 5]:.1f} vs {curve[g, 6]:.1f} world units")
    else:
        print(f"  kept network's distance never reached the rule controller's in the budget "
              f"(last: {curve[-1, 5]:.1f} vs {curve[-1, 6]:.1f})")
    check = held_out(config, result.controller)
    print(f"  unseen layouts ({check['robots']} robots): network {check['network_distance']:.1f} world units, "
          f"{check['network_stuck']} stuck; rule {check['rule_distance']:.1f}, {check['rule_stuck']} stuck")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="short runs (T=200, 20 generations)")
    add_arguments(parser)
    args = parser.parse_args(argv)
    header("colony evolution benchmark", args.neighbours)
    bench_population(200 if args.quick else 1000, args.neighbours)
    print()
    bench_scaling(100_000, 20 if args.quick else 50, args.neighbours)
    print()
    generations_per_second(5 if args.quick else 10, args.neighbours)
    bench_evolve(20 if args.quick else None)
    print(f"load average at the end {os.getloadavg()[0]:.1f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
