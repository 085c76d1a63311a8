"""colony's thread budget: how many threads its compiled kernels use, in this process and in its workers.

Numba runs a parallel kernel on a team of threads that it starts once per process, sized by
``NUMBA_NUM_THREADS`` when numba is first imported (all cores by default). On a machine shared
with other work, a team larger than the cores that are free waits at every barrier for a
thread the system has descheduled, and a process pool whose workers each start a full team
runs ``jobs x cores`` threads on ``cores`` cores. colony therefore counts threads as one budget:

* a process uses all the cores it may run on (its CPU affinity), or ``COLONY_THREADS``, or what
  :func:`set_threads` says (:func:`budget` for a block: ``--threads`` on the command line, a
  study's task run in the calling process on its share);
* a pool of ``jobs`` workers gives each ``budget // jobs`` threads (at least one), through the
  environment the worker starts with (:func:`worker_environment`), so its numba team is no larger;
* a budget of one runs the serial kernels only: no thread team is ever started.

Side effects, all before the first parallel kernel and none if one is never run: ``COLONY_THREADS``
set before colony (and numba) is imported becomes ``NUMBA_NUM_THREADS`` too (unless that is set);
the team starts on numba's tbb layer, else on OpenMP with ``OMP_WAIT_POLICY=PASSIVE`` put in the
environment (unless it is set), since OpenMP's idle threads otherwise spin for the CPU other work
wants. Numba's own last resort, workqueue, is never chosen: it aborts the process when two threads
launch kernels at once. ``NUMBA_THREADING_LAYER`` or a set ``numba.config.THREADING_LAYER`` wins.
The network's matrix products run on one BLAS thread (:func:`one_blas_thread`).
"""

from __future__ import annotations

import contextlib
import functools
import os
import sys
import threading
import warnings
from collections.abc import Iterator

from colony import validate
from colony.errors import ConfigError

__all__ = [
    "ENV_VAR",
    "budget",
    "get_threads",
    "numba_threads",
    "one_blas_thread",
    "parallel_threads",
    "set_threads",
    "team_size",
    "worker_environment",
    "worker_threads",
]

ENV_VAR = "COLONY_THREADS"
"""Environment variable with the default thread budget of a colony process."""

_process: int | None = None  # set_threads(); None: the default (ENV_VAR, else all available cores)
_team_lock = threading.Lock()
_no_team: str | None = None  # why numba's team could not start, once it failed
_team_started = False  # numba's team runs (read without the lock: once True, it stays so)


@functools.cache
def _available_cores() -> int:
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


def _within_team(n: object) -> int:
    """``n`` as a budget this process can run: a whole number from 1 to numba's team."""
    value = _check(n, "threads")
    team = team_size()
    if value > team:
        raise ConfigError(
            f"threads={value}: numba runs at most {team} threads in this process (NUMBA_NUM_THREADS={team}, "
            f"fixed when numba was imported); give 1 to {team}, or set {ENV_VAR} before starting Python"
        )
    return value


@functools.cache
def _from_environment(text: str) -> int | None:
    """``COLONY_THREADS`` as a number of threads; an unusable value is ignored, with one warning."""
    if not text.strip():
        return None
    try:
        return _check(int(text), ENV_VAR)
    except (ValueError, ConfigError):
        warnings.warn(f"{ENV_VAR}={text!r} is not a whole number of threads >= 1; it is ignored",
                      RuntimeWarning, stacklevel=3)
        return None


def set_threads(n: int | None) -> int:
    """Set how many threads colony's kernels use in this process; ``None`` restores the default.

    Returns the budget now in force.

    Raises:
        ConfigError: ``n`` is not a whole number >= 1, or exceeds numba's team in this process
            (``NUMBA_NUM_THREADS``, fixed when numba was imported).
    """
    global _process
    _process = None if n is None else _within_team(n)
    return get_threads()


def get_threads() -> int:
    """The process's budget: :func:`set_threads`', else ``COLONY_THREADS``, else all cores; never more
    than numba's team in this process."""
    if _process is not None:
        return _process
    value = _from_environment(os.environ.get(ENV_VAR, ""))
    return max(1, min(value if value is not None else _available_cores(), team_size()))


@contextlib.contextmanager
def budget(n: int | None) -> Iterator[int]:
    """The process's budget ``n`` inside the block (None: unchanged), what was set before restored after it.

    Process-wide like :func:`set_threads`: a thread the block starts (a study's task run in this
    process) runs on it too. Enter it from one thread at a time: blocks of two threads that
    overlap would each restore what the other set.

    Raises:
        ConfigError: as :func:`set_threads`.
    """
    global _process
    saved = _process
    try:
        if n is not None:
            _process = _within_team(n)
        yield get_threads()
    finally:
        _process = saved


def _start_team() -> None:
    """Start numba's team on tbb, else OpenMP with passive waiting, unless the user chose a layer."""
    import numba
    from numba.np.ufunc import parallel

    global _team_started
    with _team_lock:
        if not getattr(parallel, "_is_initialized", False):
            config = numba.config
            if "NUMBA_THREADING_LAYER" in os.environ or getattr(config, "THREADING_LAYER") != "default":
                numba.get_num_threads()  # the user's layer
            else:
                try:
                    setattr(config, "THREADING_LAYER", "tbb")
                    numba.get_num_threads()
                except (ValueError, ImportError):
                    # Read by libgomp when it loads, which is now.
                    os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")
                    setattr(config, "THREADING_LAYER", "omp")
                    numba.get_num_threads()
        _team_started = True


def parallel_threads() -> int:
    """Threads a parallel kernel launched from this thread may use: its budget, or 1 where no
    thread-safe team can start (then kernels run serially, after one warning)."""
    threads = get_threads()
    if threads == 1 or _no_team is not None:
        return 1
    return threads


class numba_threads:
    """Run the block's parallel kernels on ``count`` threads of numba's team, started if need be.

    ``with numba_threads(count) as used:`` gives the count used (1 where no team could start).
    numba's count is per calling thread; it is set back after the block, so a caller's own
    ``numba.set_num_threads`` survives colony's kernels. A class rather than a generator: the core
    enters it around each of its kernel calls, where a generator's microseconds are a measurable
    share of a step of 1,000 robots (``docs/performance.md``).
    """

    __slots__ = ("count", "_restore")

    def __init__(self, count: int) -> None:
        self.count = count
        self._restore = 0  # numba's count before the block; 0: nothing to set back

    def __enter__(self) -> int:
        global _no_team
        if self.count <= 1 or _no_team is not None:  # a serial kernel needs no team
            return 1
        if not _team_started:
            try:
                _start_team()
            except (ValueError, ImportError) as err:  # numba: "No threading layer could be loaded"
                _no_team = str(err)
                warnings.warn(f"colony runs its kernels on one thread: numba found no thread-safe threading layer "
                              f"({_no_team.splitlines()[0]}); pip install tbb", RuntimeWarning, stacklevel=2)
                return 1
        import numba

        previous = numba.get_num_threads()
        if previous != self.count:
            numba.set_num_threads(self.count)
            self._restore = previous
        return self.count

    def __exit__(self, *exc: object) -> None:
        if self._restore:
            import numba

            numba.set_num_threads(self._restore)
            self._restore = 0


def worker_threads(jobs: int) -> int:
    """Threads of each of ``jobs`` workers sharing this thread's budget: ``budget // jobs``, at least one."""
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
_blas_lock = threading.Lock()
_blas_users = 0  # blocks inside one_blas_thread, in every thread of the process
_blas_limit = None  # threadpoolctl's limiter while _blas_users > 0; it restores BLAS's own count


@contextlib.contextmanager
def one_blas_thread(work: int | None = None) -> Iterator[None]:
    """Run the matrix products of ``work`` multiply-adds inside (None: any) on one BLAS thread.

    BLAS splits a large product's sums differently on more threads, so results that must not
    depend on where they run (a study's task runs in this process or in a worker of one thread)
    come from one. Products too small for BLAS to thread skip the limit (setting it costs about
    15 us). The limit is BLAS's own, for the whole process, so it is counted across threads: the
    first block in sets it, the last one out lifts it, and a block in one thread never lifts it
    under another's.
    """
    global _blas, _blas_users, _blas_limit
    if work is not None and work < _BLAS_MIN_WORK:
        yield
        return
    with _blas_lock:
        if _blas_users == 0:
            if _blas is None:
                from threadpoolctl import ThreadpoolController

                _blas = ThreadpoolController().select(user_api="blas")
            _blas_limit = _blas.limit(limits=1)
        _blas_users += 1
    try:
        yield
    finally:
        with _blas_lock:
            _blas_users -= 1
            if _blas_users == 0 and _blas_limit is not None:
                _blas_limit.restore_original_limits()
                _blas_limit = None


def _size_numba_team() -> None:
    """COLONY_THREADS set before numba is imported sizes numba's team too."""
    if "numba" in sys.modules or "NUMBA_NUM_THREADS" in os.environ:
        return
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # said when the budget is first read, where the caller sees it
        value = _from_environment.__wrapped__(os.environ.get(ENV_VAR, ""))
    if value is not None:
        os.environ["NUMBA_NUM_THREADS"] = str(value)


_size_numba_team()
