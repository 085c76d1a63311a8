"""Population evaluation and fitness evolution speed: compiled controllers against the numpy loop.

Prints, in one run:

1. agent-steps/s of :func:`colony.sim.population.evaluate_networks` at P=64 networks x R=10
   robots x T=1000 steps in a 64x64 maze, beside the batched core (``colony.Swarm``) driven by
   the rule controller in numpy between steps over the same 640 robots, and the rule
   controller compiled into the population loop;
2. the batched core's scaling: agent-steps/s of the compiled rule loop at 100,000 robots with
   1 and 2 threads (and of the numpy loop, for comparison);
3. generations per second of ``colony evolve`` at its defaults, and the wall time until the
   evolved network's Maze distance (on that generation's fresh layouts) reaches the rule
   controller's on the same layouts, with the final check on unseen layouts.

Run: ``python benchmarks/bench_evolve.py`` (``--quick`` for short runs).
"""

from __future__ import annotations

import argparse
import os
import time

import numba
import numpy as np

import colony
from colony.control.controllers import RuleController
from colony.learning.evolution import EvolutionConfig, evolve, held_out
from colony.sim.population import evaluate_networks, evaluate_rule


def _best_of(repeats: int, run) -> float:
    """Shortest wall time of ``repeats`` runs, seconds (the machine is shared: the least disturbed)."""
    best = float("inf")
    for _ in range(repeats):
        start = time.perf_counter()
        run()
        best = min(best, time.perf_counter() - start)
    return best


def _numpy_rule_loop(world, poses, steps: int) -> None:
    swarm = colony.Swarm(world, poses)
    rule = RuleController()
    for _ in range(steps):
        swarm.step(rule.act(swarm.sense()))


def bench_population(steps: int, repeats: int) -> None:
    world = colony.make_world("maze", 64, seed=0)
    rng = np.random.default_rng(0)
    chromosomes = rng.normal(0.0, 0.7, (64, 102))
    chromosomes[:, -2:] = 0.5
    poses = np.stack([colony.random_poses(world, 10, rng) for _ in range(64)])
    evaluate_networks(world, chromosomes, poses, 2)  # compile
    evaluate_rule(world, poses, 2)
    work = 640 * steps
    mlp = work / _best_of(repeats, lambda: evaluate_networks(world, chromosomes, poses, steps))
    fused_rule = work / _best_of(repeats, lambda: evaluate_rule(world, poses, steps))
    loop = work / _best_of(repeats, lambda: _numpy_rule_loop(world, poses.reshape(-1, 3), steps))
    print(f"Population evaluation, P=64 x R=10 = 640 robots, T={steps}, maze 64x64, "
          f"{numba.get_num_threads()} threads")
    print(f"  compiled MLP networks          : {mlp:>12,.0f} agent-steps/s")
    print(f"  compiled rule controller       : {fused_rule:>12,.0f} agent-steps/s")
    print(f"  Swarm + RuleController (numpy) : {loop:>12,.0f} agent-steps/s  (MLP {mlp / loop:.1f}x)")


def bench_scaling(robots: int, steps: int, repeats: int) -> None:
    world = colony.make_world("maze", 64, seed=0)
    poses = colony.random_poses(world, robots, np.random.default_rng(1))
    evaluate_rule(world, poses[:16], 2)
    threads = numba.get_num_threads()
    print(f"Batched core scaling, {robots:,} robots, rule controller, maze 64x64")
    rates = {}
    try:
        for n in sorted({1, min(2, numba.config.NUMBA_NUM_THREADS)}):
            numba.set_num_threads(n)
            fused = robots * steps / _best_of(repeats, lambda: evaluate_rule(world, poses, steps))
            loop = robots * max(steps // 5, 2) / _best_of(
                repeats, lambda: _numpy_rule_loop(world, poses, max(steps // 5, 2)))
            rates[n] = (fused, loop)
            print(f"  {n} thread(s): compiled {fused:>12,.0f} agent-steps/s   numpy loop {loop:>12,.0f} agent-steps/s")
    finally:
        numba.set_num_threads(threads)
    if 2 in rates:
        print(f"  2 threads / 1 thread: compiled {rates[2][0] / rates[1][0]:.2f}x, "
              f"numpy loop {rates[2][1] / rates[1][1]:.2f}x")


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
    args = parser.parse_args(argv)
    print(f"colony evolution benchmark ({os.cpu_count()} cores, numba threads: {numba.get_num_threads()}, "
          f"load average {os.getloadavg()[0]:.1f})")
    bench_population(200 if args.quick else 1000, 1 if args.quick else 3)
    bench_scaling(100_000, 20 if args.quick else 50, 1 if args.quick else 2)
    bench_evolve(20 if args.quick else None)
    print(f"load average at the end {os.getloadavg()[0]:.1f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
