"""numba's threading layers for colony's kernels: speed quiet and beside neighbours, and thread safety.

For each layer (workqueue, omp, tbb) a fresh process measures, on 2 threads and on 1:
agent-steps/s of the batched core (``Swarm.sense`` + ``Swarm.step``) at 1,000 and 100,000 robots
and of population evaluation (64 networks x 10 robots, 200 steps), quiet and beside
``--neighbours`` CPU-bound processes; then whether two Python threads may step large swarms at
once (the mock colony and the hardware env call kernels from threads of their own). colony runs
on ``threadsafe`` (tbb where installed, else OpenMP with passive waiting), never on workqueue.

Run: ``python benchmarks/bench_threads.py [--neighbours K] [--quick]``.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time

import numpy as np

from load import add_arguments, prime_kernel_cache, quiet_and_loaded

LAYERS = ("workqueue", "omp", "tbb")


def _core(n: int, seconds: float):
    """agent-steps/s of the core's sense and move kernels, the parallel ones on the budget's threads
    (called directly: the dispatcher would pick the serial ones where they are faster)."""
    import colony
    from colony import threads
    from colony.sim import kernels

    world = colony.make_world("maze", 64, seed=0)
    rng = np.random.default_rng(0)
    swarm = colony.Swarm(world, colony.random_poses(world, n, rng))
    actions = rng.uniform(-2, 2, size=(n, 2))
    out, new, travelled = np.empty((n, 7), np.float32), np.empty((n, 3)), np.empty(n)
    spec = swarm.spec

    def step() -> None:
        count = threads.get_threads()
        sense, move = (kernels._SENSE.parallel, kernels._MOVE.parallel) if count > 1 else \
            (kernels._SENSE.serial, kernels._MOVE.serial)
        with threads.numba_threads(count):
            sense(swarm._solid, 1.0, swarm._poses, swarm._cos_a, swarm._sin_a, spec.max_range, spec.radius, False, out)
            move(swarm._solid, 1.0, swarm._poses, actions, spec.wheel_base, spec.dt, spec.max_wheel_speed, new,
                 travelled)

    def measure() -> float:
        step()
        count, start = 0, time.perf_counter()
        while time.perf_counter() - start < seconds:
            step()
            count += 1
        return count * n / (time.perf_counter() - start)

    return measure


def _population(steps: int):
    import colony
    from colony.learning.population import evaluate_networks

    world = colony.make_world("maze", 64, seed=0)
    rng = np.random.default_rng(0)
    chromosomes = rng.normal(0.0, 0.7, (64, 102))
    poses = np.stack([colony.random_poses(world, 10, rng) for _ in range(64)])

    def measure() -> float:
        start = time.perf_counter()
        evaluate_networks(world, chromosomes, poses, steps)
        return 640 * steps / (time.perf_counter() - start)

    measure()
    return measure


def _concurrent() -> str:
    """Two Python threads stepping 2,000-robot swarms at once, in a process of its own."""
    code = (
        "import threading, numpy as np, colony\n"
        "w = colony.make_world('maze', 64, seed=0)\n"
        "def run(seed):\n"
        "    s = colony.Swarm(w, colony.random_poses(w, 2000, np.random.default_rng(seed)))\n"
        "    for _ in range(200): s.step(s.sense()[:, :2])\n"
        "ts = [threading.Thread(target=run, args=(i,)) for i in range(2)]\n"
        "[t.start() for t in ts]; [t.join() for t in ts]; print('ok')\n"
    )
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=os.environ)
    if proc.returncode == 0 and proc.stdout.strip() == "ok":
        return "safe"
    last = (proc.stderr.strip().splitlines() or ["no message"])[-1]
    return f"FAILED (exit {proc.returncode}: {last[:70]})"


def measure_layer(neighbours: int, seconds: float, steps: int) -> dict:
    """This process's figures on the layer numba was told to use (NUMBA_THREADING_LAYER)."""
    import numba

    import colony

    figures = {}
    for name, make in (("core 1,000", lambda: _core(1_000, seconds)), ("core 100,000", lambda: _core(100_000, seconds)),
                       ("population", lambda: _population(steps))):
        measure = make()
        colony.set_threads(1)
        one, _ = quiet_and_loaded(measure, 0)
        colony.set_threads(min(2, colony.threads.team_size()))
        two, loaded = quiet_and_loaded(measure, neighbours)
        colony.set_threads(None)
        figures[name] = {"one": one, "two": two, "loaded": loaded}
    return {"layer": numba.threading_layer(), "figures": figures, "concurrent": _concurrent()}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="short measurement windows")
    parser.add_argument("--layer", choices=LAYERS, help=argparse.SUPPRESS)  # one layer, in a child process
    add_arguments(parser)
    args = parser.parse_args(argv)
    seconds, steps = (0.4, 100) if args.quick else (1.5, 200)
    if args.layer:
        print(json.dumps(measure_layer(args.neighbours, seconds, steps)))
        return 0
    primed = prime_kernel_cache()
    print(f"numba threading layers: {os.cpu_count()} cores, load average {os.getloadavg()[0]:.1f}; kernel cache "
          f"filled by another process ({primed:.1f} s); loaded = beside {args.neighbours} CPU-bound process(es)")
    print("agent-steps/s, millions: 1 thread quiet | 2 threads quiet | 2 threads loaded | loaded / 1 thread quiet")
    for layer in LAYERS:
        env = {**os.environ, "NUMBA_THREADING_LAYER": layer}
        proc = subprocess.run([sys.executable, __file__, "--layer", layer, "--neighbours", str(args.neighbours),
                               *(["--quick"] if args.quick else [])], env=env, capture_output=True, text=True)
        if proc.returncode != 0:
            print(f"{layer:<10} not available: {(proc.stderr.strip().splitlines() or ['?'])[-1][:90]}")
            continue
        result = json.loads(proc.stdout.strip().splitlines()[-1])
        cells = []
        for name, f in result["figures"].items():
            loaded = f"{f['loaded'] / 1e6:5.2f} | {f['loaded'] / f['one']:4.2f}x" if f["loaded"] else "-"
            cells.append(f"{name}: {f['one'] / 1e6:5.2f} | {f['two'] / 1e6:5.2f} | {loaded}")
        print(f"{layer:<10} " + "   ".join(cells) + f"   two threads at once: {result['concurrent']}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
