"""The choice between a kernel's serial and parallel compilations follows their measured speed."""

import contextlib
import numpy as np
import pytest

import colony
from colony.sim import dispatch, kernels
from colony.sim.dispatch import PARALLEL_THRESHOLD, RECHECK, Dispatch


class Clock:
    """A clock that kernels advance by their cost."""

    def __init__(self):
        self.now = 0.0

    def __call__(self):
        return self.now


def fake_kernels(clock, cost):
    """A serial and a parallel kernel that take ``cost[name]`` seconds and log their calls."""
    calls = []

    def make(name):
        def kernel(*args):
            calls.append(name)
            clock.now += cost[name]
        return kernel

    return make("serial"), make("parallel"), calls


@pytest.fixture
def two_threads(monkeypatch):
    monkeypatch.setattr(dispatch.threads, "parallel_threads", lambda: 2)
    monkeypatch.setattr(dispatch.threads, "get_threads", lambda: 2)
    monkeypatch.setattr(dispatch.threads, "numba_threads", lambda count: contextlib.nullcontext(count))


def test_the_faster_variant_runs_and_the_other_is_timed_again_every_recheck(two_threads):
    clock = Clock()
    cost = {"serial": 2.0, "parallel": 1.0}
    serial, parallel, calls = fake_kernels(clock, cost)
    chooser = Dispatch(serial, parallel, clock)
    n = PARALLEL_THRESHOLD
    for _ in range(4):  # each variant loads (untimed), then is timed once
        chooser(n)
    assert calls == ["serial", "serial", "parallel", "parallel"]
    calls.clear()
    for _ in range(3 * (RECHECK + 1)):
        chooser(n)
    assert calls.count("serial") == 3 and calls.count("parallel") == 3 * RECHECK
    assert chooser.choice(n) == "parallel"


def test_the_choice_follows_the_load_as_it_comes_and_goes(two_threads):
    clock = Clock()
    cost = {"serial": 2.0, "parallel": 1.0}
    serial, parallel, calls = fake_kernels(clock, cost)
    chooser = Dispatch(serial, parallel, clock)
    n = 4 * PARALLEL_THRESHOLD
    for _ in range(4 + RECHECK):
        chooser(n)
    cost["parallel"] = 5.0  # a neighbour takes a core: the threads wait on each other
    for _ in range(3):
        chooser(n)
    assert chooser.choice(n) == "serial"
    calls.clear()
    for _ in range(RECHECK):
        chooser(n)
    assert calls.count("parallel") <= 1
    cost["parallel"] = 1.0  # the neighbour is gone: the next recheck finds the threads fast again
    for _ in range(RECHECK + 2):
        chooser(n)
    assert chooser.choice(n) == "parallel"


def test_sizes_are_timed_apart(two_threads):
    clock = Clock()
    cost = {"serial": 1.0, "parallel": 1.5}
    serial, parallel, calls = fake_kernels(clock, cost)
    chooser = Dispatch(serial, parallel, clock)
    for _ in range(4):
        chooser(PARALLEL_THRESHOLD)
    assert chooser.choice(PARALLEL_THRESHOLD) == "serial"
    assert chooser.choice(64 * PARALLEL_THRESHOLD) == "parallel"  # not measured yet: no verdict carried over


def test_small_swarms_and_a_budget_of_one_never_ask_for_threads(monkeypatch):
    clock = Clock()
    serial, parallel, calls = fake_kernels(clock, {"serial": 1.0, "parallel": 0.1})
    chooser = Dispatch(serial, parallel, clock)
    claimed = []
    monkeypatch.setattr(dispatch.threads, "parallel_threads", lambda: claimed.append(1) or 1)
    for _ in range(10):
        chooser(PARALLEL_THRESHOLD - 1)
    assert claimed == [] and set(calls) == {"serial"}
    for _ in range(10):
        chooser(PARALLEL_THRESHOLD)
    assert len(claimed) == 10 and set(calls) == {"serial"}


@pytest.mark.parametrize("interact", [False, True])
def test_serial_and_parallel_kernels_agree_to_the_bit(interact):
    # The dispatcher may change its choice between two steps: both must give the same run.
    world = colony.make_world("maze", 48, seed=3)
    n = 2 * PARALLEL_THRESHOLD
    poses = colony.random_poses(world, n, np.random.default_rng(4), min_separation=0.55 if interact else 0.0)
    runs = []
    for pick in ("serial", "parallel"):
        swarm = colony.Swarm(world, poses, interact=interact)
        trace = []
        for _ in range(30):
            out = np.empty((n, 7), np.float32)
            getattr(kernels._SENSE, pick)(swarm._solid, world.cell_size, swarm._poses, swarm._cos_a, swarm._sin_a,
                                          swarm.spec.max_range, swarm.spec.radius, interact, out)
            new, travelled = np.empty_like(swarm._poses), np.empty(n)
            spec = swarm.spec
            getattr(kernels._MOVE, pick)(swarm._solid, world.cell_size, swarm._poses, 0.4 * out[:, [6, 0]],
                                         spec.wheel_base, spec.dt, spec.max_wheel_speed, new, travelled)
            blocked = np.zeros(n, bool)
            if interact:
                getattr(kernels._BLOCK, pick)(swarm._poses, new, travelled, 4 * spec.radius ** 2, blocked)
            swarm._poses = new
            trace.append((out, new.copy(), travelled, blocked))
        runs.append(trace)
    for (o1, p1, t1, b1), (o2, p2, t2, b2) in zip(*runs):
        np.testing.assert_array_equal(o1, o2)
        np.testing.assert_array_equal(p1, p2)
        np.testing.assert_array_equal(t1, t2)
        np.testing.assert_array_equal(b1, b2)
    assert any(b.any() for *_, b in runs[0]) or not interact  # the blocking pass had robots to hold back
