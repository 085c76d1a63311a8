"""colony's thread budget: how many threads its compiled kernels use, in this process and in its workers.

Numba runs a parallel kernel on a team of threads that it starts once per process, sized by
``NUMBA_NUM_THREADS`` when numba is first imported (all cores by default). On a machine shared
with other work, a team larger than the cores that are free waits at every barrier for a
thread the system has descheduled, and a process pool whose workers each start a full team
runs ``jobs x cores`` threads on ``cores`` cores. colony therefore counts threads as one budget:

* one process uses all the cores it may run on (its CPU affinity), or ``COLONY_THREADS``, or
  what :func:`set_threads` (``--threads`` on the command line) says;
* a pool of ``jobs`` workers gives each ``budget // jobs`` threads (at least one), through the
  environment the worker starts with (:func:`worker_environment`), so its numba team is no larger;
* a budget of one thread runs the serial kernels only: no thread team is ever started.

``COLONY_THREADS`` set before colony (and numba) is imported also sizes numba's team, unless
``NUMBA_NUM_THREADS`` is set too. The network's matrix products run on one BLAS thread
(:func:`one_blas_thread`): they are small, and the sums then never depend on the thread count.
"""

from __future__ import annotations

import contextlib
import os
import sys
import warnings
from collections.abc import Iterator

from colony import validate
from colony.errors import ConfigError

__all__ = [
    "ENV_VAR",
    "available_cores",
    "claim",
    "budget",
    "get_threads",
    "one_blas_thread",
    "set_threads",
    "team_size",
    "worker_environment",
    "worker_threads",
]

ENV_VAR = "COLONY_THREADS"
"""Environment variable with the default thread budget of a colony process."""

_budget: int | None = None  # None: the default (ENV_VAR, else all available cores)


def available_cores() -> int:
    """Cores this process may run on (its CPU affinity where the system has one)."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # not Linux
        return os.cpu_count() or 1


def team_size() -> int:
    """Threads in numba's team in this process, fixed when numba was imported (NUMBA_NUM_THREADS)."""
    import numba

    return int(getattr(numba.config, "NUMBA_NUM_THREADS"))  # numba's config module is untyped


def _check(n: object, where: str) -> int:
    try:
        return validate.integer(n, where, low=1)
    except ConfigError:
        raise ConfigError(f"{where} must be a whole number of threads >= 1, got {n!r}") from None


def _from_environment() -> int | None:
    text = os.environ.get(ENV_VAR, "").strip()
    if not text:
        return None
    try:
        value = int(text)
    except ValueError:
        value = 0
    if value < 1:
        raise ConfigError(f"{ENV_VAR}={text!r}: give a whole number of threads >= 1, or unset it")
    return value


def set_threads(n: int | None) -> int:
    """Set how many threads colony's kernels use in this process; ``None`` restores the default.

    Returns the budget now in force.

    Raises:
        ConfigError: ``n`` is not a whole number >= 1, or exceeds numba's team in this process
            (``NUMBA_NUM_THREADS``, fixed when numba was imported).
    """
    global _budget
    if n is None:
        _budget = None
        return get_threads()
    value = _check(n, "threads")
    team = team_size()
    if value > team:
        raise ConfigError(
            f"threads={value}: numba runs at most {team} threads in this process (NUMBA_NUM_THREADS={team}, "
            f"fixed when numba was imported); give 1 to {team}, or set {ENV_VAR} before starting Python"
        )
    _budget = value
    return value


def get_threads() -> int:
    """The thread budget of this process: what :func:`set_threads` set, else ``COLONY_THREADS``, else all cores.

    Never more than numba's team in this process.
    """
    if _budget is not None:
        return _budget
    value = _from_environment()
    return max(1, min(value if value is not None else available_cores(), team_size()))


@contextlib.contextmanager
def budget(n: int | None) -> Iterator[int]:
    """The thread budget ``n`` inside the block, as :func:`set_threads` sets it (None: unchanged); restored after."""
    global _budget
    saved = _budget
    try:
        if n is not None:
            set_threads(n)
        yield get_threads()
    finally:
        _budget = saved


_no_team: str | None = None  # why numba's team could not start, once it failed


def _start_team() -> None:
    """Start numba's team on a thread-safe layer: tbb, else OpenMP (whose threads then sleep when idle).

    numba's own fallback, the workqueue layer, aborts the process when two threads launch kernels
    at once (the mock colony's and the hardware env's threads can), so colony never uses it
    unless NUMBA_THREADING_LAYER asks for it.
    """
    import numba
    from numba.np.ufunc import parallel

    if getattr(parallel, "_is_initialized", False):
        return
    if "NUMBA_THREADING_LAYER" not in os.environ:
        setattr(numba.config, "THREADING_LAYER", "threadsafe")  # read when the team starts
    # OpenMP's threads spin for a while after each kernel by default, taking the CPU from other
    # work on a busy machine; read when libgomp loads, so set before the first kernel.
    os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")
    numba.get_num_threads()  # starts the team


def claim() -> int:
    """The budget, applied to numba in the calling thread; call it just before a parallel kernel.

    numba's thread count is per calling thread, so a kernel launched from any thread (the mock
    colony's, a user's) runs on the budget, not on the whole team. Where no thread-safe layer
    can start (neither tbb nor OpenMP is installed), kernels run serially, with one warning.
    """
    global _no_team
    threads = get_threads()
    if threads == 1 or _no_team is not None:
        return 1
    import numba

    try:
        _start_team()
    except (ValueError, ImportError) as err:  # numba: "No threading layer could be loaded"
        _no_team = str(err)
        warnings.warn(f"colony runs its kernels on one thread: numba found no thread-safe threading layer "
                      f"({_no_team.splitlines()[0]}); pip install tbb", RuntimeWarning, stacklevel=2)
        return 1
    numba.set_num_threads(threads)
    return threads


def worker_threads(jobs: int) -> int:
    """Threads of each of ``jobs`` workers sharing this process's budget: ``budget // jobs``, at least one."""
    return max(1, get_threads() // max(1, int(jobs)))


def worker_environment(threads: int) -> dict[str, str]:
    """Environment variables that give a new worker process a budget (and thread teams) of ``threads``.

    Numba, OpenMP and the BLAS libraries size their teams from these when they load, so they
    must be in the worker's environment before it imports numpy or numba.
    """
    value = str(_check(threads, "threads"))
    return {ENV_VAR: value, "NUMBA_NUM_THREADS": value, "OMP_NUM_THREADS": value,
            "OPENBLAS_NUM_THREADS": value, "MKL_NUM_THREADS": value}


_BLAS_MIN_WORK = 65_536
"""Multiply-adds below which OpenBLAS never threads a product (its SMP_THRESHOLD_MIN)."""

_blas = None  # threadpoolctl's view of the loaded BLAS libraries, found once


@contextlib.contextmanager
def one_blas_thread(work: int) -> Iterator[None]:
    """Run the matrix products of ``work`` multiply-adds inside on one BLAS thread.

    Products too small for BLAS to thread skip the limit (setting it costs about 15 us).
    """
    global _blas
    if work < _BLAS_MIN_WORK:
        yield
        return
    if _blas is None:
        from threadpoolctl import ThreadpoolController

        _blas = ThreadpoolController().select(user_api="blas")
    with _blas.limit(limits=1):
        yield


def _size_numba_team() -> None:
    """COLONY_THREADS set before numba is imported sizes numba's team too."""
    if "numba" in sys.modules or "NUMBA_NUM_THREADS" in os.environ:
        return
    try:
        value = _from_environment()
    except ConfigError:
        return  # reported by get_threads() on first use, where the caller can say so cleanly
    if value is not None:
        os.environ["NUMBA_NUM_THREADS"] = str(value)


_size_numba_team()
