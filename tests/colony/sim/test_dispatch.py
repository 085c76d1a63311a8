"""One rule chooses between a kernel's serial and parallel compilations, and both give the same run."""

import contextlib
import threading

import numpy as np
import pytest

import colony
from colony.sim import dispatch, kernels
from colony.sim.dispatch import MIN_CHUNK_ROBOTS, PARALLEL_THRESHOLD, Dispatch


def fake_kernels():
    """A serial and a parallel kernel that log their calls."""
    calls = []
    return (lambda *args: calls.append("serial")), (lambda *args: calls.append("parallel")), calls


@pytest.fixture
def budget(monkeypatch):
    """Set the thread budget the rule sees; numba's own team is not touched."""
    value = [2]
    monkeypatch.setattr(dispatch.threads, "parallel_threads", lambda: value[0])
    monkeypatch.setattr(dispatch.threads, "numba_threads", lambda count: contextlib.nullcontext(count))
    return value


def test_the_parallel_kernel_runs_from_the_threshold_on_a_budget_above_one(budget):
    serial, parallel, calls = fake_kernels()
    chooser = Dispatch(serial, parallel)
    chooser(PARALLEL_THRESHOLD - 1)
    chooser(PARALLEL_THRESHOLD)
    assert calls == ["serial", "parallel"]
    assert chooser.choice(PARALLEL_THRESHOLD - 1) == "serial" and chooser.choice(PARALLEL_THRESHOLD) == "parallel"
    budget[0] = 1
    chooser(100 * PARALLEL_THRESHOLD)
    assert calls[-1] == "serial" and chooser.choice(100 * PARALLEL_THRESHOLD) == "serial"


def test_kernel_threads_counts_robot_steps_between_meetings_and_needs_four_chunks(budget):
    assert dispatch.kernel_threads(PARALLEL_THRESHOLD) == 2
    assert dispatch.kernel_threads(PARALLEL_THRESHOLD // 2, steps=2) == 2
    assert dispatch.kernel_threads(PARALLEL_THRESHOLD // 2, steps=1) == 1
    assert dispatch.kernel_threads(4 * MIN_CHUNK_ROBOTS, steps=1000) == 2
    assert dispatch.kernel_threads(4 * MIN_CHUNK_ROBOTS - 1, steps=1000) == 1  # too few chunks for two threads


def test_the_choice_and_the_call_agree_whatever_the_budget(budget):
    serial, parallel, calls = fake_kernels()
    chooser = Dispatch(serial, parallel)
    for threads in (1, 2, 1, 2):
        budget[0] = threads
        for n in (10, PARALLEL_THRESHOLD, 10**5):
            chooser(n)
            assert calls[-1] == chooser.choice(n), (threads, n)


def test_small_swarms_never_ask_for_threads(monkeypatch):
    serial, parallel, calls = fake_kernels()
    chooser = Dispatch(serial, parallel)
    claimed = []
    monkeypatch.setattr(dispatch.threads, "parallel_threads", lambda: claimed.append(1) or 1)
    for _ in range(10):
        chooser(PARALLEL_THRESHOLD - 1)
    assert claimed == [] and set(calls) == {"serial"}


def test_launch_hands_out_small_chunks_and_sets_them_back(monkeypatch):
    import numba

    seen = []
    monkeypatch.setattr(dispatch.threads, "numba_threads", lambda count: contextlib.nullcontext(count))
    with dispatch.launch(100_000, 2):
        seen.append(numba.get_parallel_chunksize())
    with dispatch.launch(PARALLEL_THRESHOLD, 2):  # one step between meetings: chunks of 64 robot-steps
        seen.append(numba.get_parallel_chunksize())
    with dispatch.launch(PARALLEL_THRESHOLD, 2, steps=1000):  # population runs: long robots, small chunks
        seen.append(numba.get_parallel_chunksize())
    with dispatch.launch(PARALLEL_THRESHOLD, 2, steps=4):
        seen.append(numba.get_parallel_chunksize())
    assert seen == [100_000 // (2 * 32), dispatch.MIN_CHUNK_STEPS, MIN_CHUNK_ROBOTS, dispatch.MIN_CHUNK_STEPS // 4]
    assert numba.get_parallel_chunksize() == 0


def test_two_threads_stepping_swarms_at_once_get_their_own_runs():
    # The hardware env and the mock colony step kernels from threads of their own.
    world = colony.make_world("maze", 48, seed=5)
    n = 2 * PARALLEL_THRESHOLD
    poses = colony.random_poses(world, n, np.random.default_rng(6))

    def run(out):
        swarm = colony.Swarm(world, poses)
        for _ in range(20):
            swarm.step(0.4 * swarm.sense()[:, [6, 0]])
        out.append(swarm.poses.copy())

    alone: list = []
    with colony.threads.budget(1):  # serial kernels
        run(alone)
    together: list = [[], []]
    # The budget is the process's: set once around both threads, never from two threads at once.
    with colony.threads.budget(2):
        workers = [threading.Thread(target=run, args=(together[k],)) for k in range(2)]
        for worker in workers:
            worker.start()
        for worker in workers:
            worker.join()
    for got in together:
        np.testing.assert_array_equal(got[0], alone[0])


@pytest.mark.parametrize("interact", [False, True])
def test_serial_and_parallel_kernels_agree_to_the_bit(interact):
    world = colony.make_world("maze", 48, seed=3)
    n = 2 * PARALLEL_THRESHOLD
    poses = colony.random_poses(world, n, np.random.default_rng(4), min_separation=0.55 if interact else 0.0)
    runs = []
    for pick in ("serial", "parallel"):
        swarm = colony.Swarm(world, poses, interact=interact)
        trace = []
        for _ in range(30):
            out = np.empty((n, 7), np.float32)
            with dispatch.launch(n, 2):  # two threads of numba's team, whatever the machine's cores
                getattr(kernels._SENSE, pick)(swarm._solid, world.cell_size, swarm._poses, swarm._cos_a,
                                              swarm._sin_a, swarm.spec.max_range, swarm.spec.radius, interact, out)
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
