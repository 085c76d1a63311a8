"""The thread budget: set, read from the environment, shared out to workers, applied to numba."""

import os
import subprocess
import sys

import numba
import pytest

import colony
from colony import threads
from colony.errors import ConfigError


@pytest.fixture(autouse=True)
def default_budget(monkeypatch):
    monkeypatch.delenv(threads.ENV_VAR, raising=False)
    yield
    colony.set_threads(None)


@pytest.mark.parametrize("bad", [0, -1, 1.5, True, "2", None.__class__])
def test_a_budget_is_a_whole_number_of_threads(bad):
    with pytest.raises(ConfigError, match="whole number of threads"):
        colony.set_threads(bad)


def test_a_budget_beyond_numbas_team_says_how_to_get_one():
    team = numba.config.NUMBA_NUM_THREADS
    with pytest.raises(ConfigError, match=f"at most {team} threads.*NUMBA_NUM_THREADS"):
        colony.set_threads(team + 1)


def test_the_default_is_every_core_and_set_threads_none_restores_it():
    default = colony.get_threads()
    assert default == min(len(os.sched_getaffinity(0)), numba.config.NUMBA_NUM_THREADS)
    assert colony.set_threads(1) == 1 == colony.get_threads()
    assert colony.set_threads(None) == default


def test_the_environment_variable_sets_the_default(monkeypatch):
    monkeypatch.setenv(threads.ENV_VAR, "1")
    assert colony.get_threads() == 1
    colony.set_threads(min(2, numba.config.NUMBA_NUM_THREADS))  # set_threads wins over the variable
    assert colony.get_threads() == min(2, numba.config.NUMBA_NUM_THREADS)
    colony.set_threads(None)
    monkeypatch.setenv(threads.ENV_VAR, "many")
    with pytest.warns(RuntimeWarning, match="COLONY_THREADS='many' is not a whole number of threads"):
        assert colony.get_threads() == min(len(os.sched_getaffinity(0)), numba.config.NUMBA_NUM_THREADS)


def test_the_environment_variable_sizes_numbas_team_in_a_new_process():
    env = {k: v for k, v in os.environ.items() if k != "NUMBA_NUM_THREADS"}
    env[threads.ENV_VAR] = "1"
    code = "import colony, numba; print(numba.config.NUMBA_NUM_THREADS, colony.get_threads())"
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, check=True)
    assert out.stdout.split() == ["1", "1"]


def test_workers_share_the_budget():
    colony.set_threads(1)
    assert [threads.worker_threads(j) for j in (1, 2, 3)] == [1, 1, 1]
    if numba.config.NUMBA_NUM_THREADS >= 2:
        colony.set_threads(2)
        assert [threads.worker_threads(j) for j in (1, 2, 3)] == [2, 1, 1]
    env = threads.worker_environment(3)
    assert {env[name] for name in ("COLONY_THREADS", "NUMBA_NUM_THREADS", "OMP_NUM_THREADS",
                                   "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS")} == {"3"}


def test_budget_is_restored_after_the_block():
    colony.set_threads(1)
    with threads.budget(None) as inside:
        assert inside == 1
    if numba.config.NUMBA_NUM_THREADS >= 2:
        with threads.budget(2):
            assert colony.get_threads() == 2
        assert colony.get_threads() == 1
    with pytest.raises(ConfigError), threads.budget(0):
        pass
    assert colony.get_threads() == 1


def test_kernels_run_on_the_budget_and_leave_numbas_count_as_it_was():
    colony.set_threads(1)
    assert threads.parallel_threads() == 1
    colony.set_threads(2)
    assert threads.parallel_threads() == 2
    with threads.numba_threads(2):
        pass  # starts the team
    numba.set_num_threads(1)  # a caller's own setting, made before colony's next kernels
    with threads.numba_threads(2) as count:
        assert count == 2 and numba.get_num_threads() == 2
    assert numba.get_num_threads() == 1
    numba.set_num_threads(numba.config.NUMBA_NUM_THREADS)
    assert numba.threading_layer() in ("tbb", "omp")  # thread-safe: never workqueue


def test_a_budget_block_holds_for_the_threads_it_starts_and_is_set_back():
    import threading

    colony.set_threads(1)
    seen = {}
    with threads.budget(2):
        worker = threading.Thread(target=lambda: seen.setdefault("other", colony.get_threads()))
        worker.start()
        worker.join(30)
        assert colony.get_threads() == 2
    assert seen["other"] == 2 and colony.get_threads() == 1


def test_a_budget_block_beyond_numbas_team_says_how_to_get_one():
    team = numba.config.NUMBA_NUM_THREADS
    with pytest.raises(ConfigError, match=f"at most {team} threads.*NUMBA_NUM_THREADS"), threads.budget(team + 1):
        pass
    assert colony.get_threads() == min(len(os.sched_getaffinity(0)), team)


def _blas_threads():
    from threadpoolctl import threadpool_info

    return {lib["num_threads"] for lib in threadpool_info() if lib["user_api"] == "blas"}


class _Limits:
    """A stand-in for threadpoolctl's BLAS controller: the limit in force, as one process-wide value."""

    def __init__(self):
        self.threads = 2
        self.calls = []

    def limit(self, limits):
        self.calls.append(("limit", limits))
        original, self.threads = self.threads, limits
        return _Restore(self, original)


class _Restore:
    def __init__(self, owner, original):
        self.owner, self.original = owner, original

    def restore_original_limits(self):
        self.owner.calls.append(("restore", self.original))
        self.owner.threads = self.original


def test_two_threads_never_lift_each_others_blas_limit(monkeypatch):
    import threading

    blas = _Limits()
    monkeypatch.setattr(threads, "_blas", blas)
    first_in, second_in, first_out = threading.Event(), threading.Event(), threading.Event()
    seen = {}

    def first():
        with threads.one_blas_thread():
            first_in.set()
            second_in.wait(30)
        first_out.set()

    def second():
        first_in.wait(30)
        with threads.one_blas_thread():
            second_in.set()
            first_out.wait(30)
            seen["after the first left"] = blas.threads  # the first thread's block ended: still limited
        seen["after both left"] = blas.threads

    workers = [threading.Thread(target=first), threading.Thread(target=second)]
    for worker in workers:
        worker.start()
    for worker in workers:
        worker.join(30)
    assert seen == {"after the first left": 1, "after both left": 2}
    assert blas.calls == [("limit", 1), ("restore", 2)]  # set by the first block in, lifted by the last out


def test_one_blas_thread_limits_the_real_blas_and_restores_it(monkeypatch):
    import numpy as np

    np.ones((2, 2)) @ np.ones((2, 2))  # BLAS loaded
    monkeypatch.setattr(threads, "_blas", None)  # the libraries loaded now
    before = _blas_threads()
    with threads.one_blas_thread():
        assert _blas_threads() == {1}
    assert _blas_threads() == before


class _Recorder:
    def __init__(self):
        self.limits = []

    def limit(self, limits):
        self.limits.append(limits)
        return self

    def restore_original_limits(self):
        pass


def test_large_network_products_run_on_one_blas_thread(monkeypatch):
    import numpy as np

    from colony.control.mlp import MLPController

    recorder = _Recorder()
    monkeypatch.setattr(threads, "_blas", recorder)
    net = MLPController.from_chromosome(np.zeros(MLPController.chromosome_length(7, 10, 2)), n_inputs=7,
                                        n_hidden=10, n_outputs=2)
    small = np.ones((10, 7), np.float32)
    large = np.ones((4096, 7), np.float32)
    net.act(small)
    assert recorder.limits == []  # below what BLAS would thread, the limit is not worth its cost
    np.testing.assert_array_equal(net.act(large)[:10], net.act(small))
    assert recorder.limits == [1]
    net.loss_and_gradient(net.to_chromosome(), large.astype(float) / 5, np.zeros((4096, 2)))
    assert recorder.limits == [1, 1]
