"""Numba's disk cache keeps serial kernels serial, whatever an earlier process compiled."""

import importlib
import json
import os
import pkgutil
import subprocess
import sys
import textwrap

import numba
import pytest
from numba.core.registry import CPUDispatcher

import colony
from colony.sim import dispatch, kernels


def _dispatchers():
    """Every compiled function defined at module level in the colony package."""
    found = {}
    for info in pkgutil.walk_packages(colony.__path__, "colony."):
        module = importlib.import_module(info.name)
        for name, value in vars(module).items():
            if isinstance(value, CPUDispatcher):  # one entry per dispatcher, under the first name seen
                found.setdefault(id(value), (f"{module.__name__}.{name}", value))
    return list(found.values())


def test_every_cached_kernel_is_compiled_from_a_function_of_its_own():
    # numba's cache names an entry by module, qualified name and first line of the Python
    # function, and keys it by signature: two dispatchers of one function share one entry.
    owners: dict[tuple[str, str, int], list[str]] = {}
    dispatchers = _dispatchers()
    for name, dispatcher in dispatchers:
        if type(dispatcher._cache).__name__ == "NullCache":  # not cached on disk
            continue
        code = dispatcher.py_func.__code__
        key = (dispatcher.py_func.__module__, dispatcher.py_func.__qualname__, code.co_firstlineno)
        owners.setdefault(key, []).append(name)
    shared = {key: names for key, names in owners.items() if len(set(names)) > 1}
    assert not shared, f"dispatchers share one cache entry: {shared}"
    # The walk found the kernels it is meant to guard.
    names = {name for name, _ in dispatchers}
    assert {"colony.sim.kernels._sense_serial", "colony.sim.kernels._sense_parallel",
            "colony.learning.population_loops.independent_serial", "colony.learning.training_kernels.full_eval"} <= names


_FILL = """
import numpy as np, colony
from colony import threads
from colony.sim import kernels
from colony.learning.population import evaluate_rule
n = kernels.PARALLEL_THRESHOLD
world = colony.make_world("maze", 40, seed=0)
poses = colony.random_poses(world, n, np.random.default_rng(0), min_separation=0.5)
swarm = colony.Swarm(world, poses, interact=True)
out, new, travelled = np.empty((n, 7), np.float32), np.empty((n, 3)), np.empty(n)
with threads.numba_threads(2):  # the core's parallel kernels themselves, whatever the dispatcher would choose
    for robots in (False, True):
        kernels._SENSE.parallel(swarm._solid, 1.0, swarm._poses, swarm._cos_a, swarm._sin_a, 5.0, 0.25, robots, out)
    kernels._MOVE.parallel(swarm._solid, 1.0, swarm._poses, np.ones((n, 2)), 0.5, 0.1, 2.0, new, travelled)
    kernels._BLOCK.parallel(swarm._poses, new, travelled, 0.25, np.empty(n, dtype=np.bool_))
colony.set_threads(2)
evaluate_rule(world, poses[:n], 3)
evaluate_rule(world, poses[:n], 3, interact=True)
"""

_SMALL = """
import json, os, time
import numba, numpy as np
import colony
from colony.sim import kernels

def threads():
    return len(os.listdir("/proc/self/task"))

numba.njit(lambda x: x + 1)(1)  # the first compilation of a process starts a thread of LLVM's
before = threads()
world = colony.make_world("maze", 40, seed=0)
poses = colony.random_poses(world, 10, np.random.default_rng(0), min_separation=0.5)
swarms = [colony.Swarm(world, poses, interact=interact) for interact in (False, True)]
for swarm in swarms:
    for _ in range(20):
        swarm.step(np.ones((10, 2)) + swarm.sense()[:, :2])
after = threads()
try:
    layer = numba.threading_layer()
except ValueError:  # "Threading layer is not initialized": no team was started
    layer = None

# The cached serial kernel against a fresh compilation of the same function, in turns, on the
# arguments the swarm gives it.
cached, captured = kernels._SENSE.serial, []
kernels._SENSE.serial = lambda *args: captured.append(args)
swarms[0].sense()
kernels._SENSE.serial = cached
args = captured[0]
fresh = numba.njit(nogil=True)(cached.py_func)
fresh(*args)
best = {"cached": float("inf"), "fresh": float("inf")}
for _ in range(15):
    for name, kernel in (("cached", cached), ("fresh", fresh)):
        start = time.perf_counter()
        for _ in range(2000):
            kernel(*args)
        best[name] = min(best[name], time.perf_counter() - start)
print(json.dumps({"before": before, "after": after, "layer": layer, "ratio": best["fresh"] / best["cached"]}))
"""


@pytest.mark.skipif(not os.path.isdir("/proc/self/task"), reason="counts the process's threads in /proc")
def test_small_swarms_stay_serial_after_another_process_cached_the_parallel_kernels(tmp_path):
    env = {**os.environ, "NUMBA_CACHE_DIR": str(tmp_path), "NUMBA_NUM_THREADS": "2"}
    env.pop("COLONY_THREADS", None)
    run = dict(env=env, capture_output=True, text=True, timeout=600, check=True)
    subprocess.run([sys.executable, "-c", textwrap.dedent(_FILL)], **run)
    for name in ("_sense_parallel", "_move_parallel", "_block_parallel", "independent_parallel",
                 "interacting_parallel"):
        assert any(tmp_path.rglob(f"*.{name}-*.nbi")), f"the first process cached no {name}"
    out = subprocess.run([sys.executable, "-c", textwrap.dedent(_SMALL)], **run)
    seen = json.loads(out.stdout.strip().splitlines()[-1])
    assert seen["layer"] is None, f"small swarms started numba's {seen['layer']} thread team"
    assert seen["after"] == seen["before"], f"the thread count grew from {seen['before']} to {seen['after']}"
    # The same code either way: only a parallel kernel loaded in its place (a thread team's start
    # per call) would take several times as long. Best of 15 turns, so a busy machine does not decide.
    assert seen["ratio"] > 0.5, f"the cached serial kernel ran at {seen['ratio']:.2f} of a fresh compilation"


def test_a_budget_of_one_thread_never_calls_the_parallel_kernels(monkeypatch):
    import numpy as np

    from colony.sim.dispatch import Dispatch

    calls = []
    for name in ("_SENSE", "_MOVE", "_BLOCK"):
        real = getattr(kernels, name)
        monkeypatch.setattr(kernels, name, Dispatch(real.serial, lambda *args, _name=name: calls.append(_name)))
    world = colony.make_world("empty", 40, seed=0)
    n = kernels.PARALLEL_THRESHOLD
    swarm = colony.Swarm(world, colony.random_poses(world, n, np.random.default_rng(0), min_separation=0.6),
                         interact=True)
    colony.set_threads(1)
    try:
        swarm.step(np.ones((n, 2)) + swarm.sense()[:, :2])
        assert calls == []
        if numba.config.NUMBA_NUM_THREADS > 1:  # the same swarm on two threads takes the parallel kernels
            colony.set_threads(2)
            swarm.sense()
            assert "_SENSE" in calls
    finally:
        colony.set_threads(None)


def test_population_runs_serial_kernels_on_a_budget_of_one_thread(monkeypatch):
    import numpy as np

    from colony.learning import population, population_loops

    world = colony.make_world("maze", 64, seed=0)
    poses = colony.random_poses(world, dispatch.PARALLEL_THRESHOLD, np.random.default_rng(1), min_separation=0.6)
    expected = {interact: population.evaluate_rule(world, poses, 30, interact=interact) for interact in (False, True)}
    for name in ("independent_parallel", "interacting_parallel"):
        monkeypatch.setattr(population_loops, name, lambda *args, _name=name: pytest.fail(f"{_name} ran on one thread"))
    colony.set_threads(1)
    try:
        for interact in (False, True):
            got = population.evaluate_rule(world, poses, 30, interact=interact)
            # The same numbers as on the whole budget: a robot's arithmetic does not depend on the thread.
            np.testing.assert_array_equal(got.distance, expected[interact].distance)
            np.testing.assert_array_equal(got.stuck, expected[interact].stuck)
            np.testing.assert_array_equal(got.refused, expected[interact].refused)
    finally:
        colony.set_threads(None)
