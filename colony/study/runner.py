"""Running a study's tasks (variants x seeds): in this process, over a local process pool, or on Ray.

Every task is independent and seeded by its own seed alone, so the backend and the number of
jobs change only the wall time, never a result. Each finished task is written to
``DIR/tasks/VARIANT/seed_N.json`` (JSON with its digest, atomically: written aside and renamed)
as soon as it comes back; with ``resume`` a task whose file checks out (digest, settings,
every value: :mod:`colony.study.task_file`) is read instead of recomputed, so a killed study
loses only the tasks that were running, and a file that does not check out is recomputed and
named in :attr:`RunSummary.recomputed`.

What a digest proves: that a file is as its writer left it, or was changed by someone who
recomputed the digest. It finds damage (a torn write, a flipped bit, an edit that left the
digest alone), not a deliberate edit: the digest has no key. The proof is determinism: a task
is a function of its settings and seed, so ``verify`` recomputes that many reused tasks, drawn
at random by this run (an editor cannot know which), and refuses the reused set, naming the
files, if any differs from its file by a bit (the wall time ``seconds`` aside);
``verify_all`` recomputes every reused task and rewrites those that differ.

Interrupts: the worker processes do not see the terminal's Ctrl-C (they start with SIGINT
blocked); this process stops them. On the first Ctrl-C (or any error) it terminates the
workers, at most about a second later kills those left, and raises; Ctrl-C pressed again
meanwhile waits for that clean-up instead of breaking it. Every task file written is whole.

Workers share the thread budget (:mod:`colony.threads`): each of ``jobs`` workers starts with
``budget // jobs`` threads (at least one) in its environment, so its numba team is no larger,
and loads the compiled kernels once, on its first task, from numba's disk cache when an earlier
run filled it.
"""

from __future__ import annotations

import collections
import contextlib
import json
import multiprocessing
import os
import random
import signal
import threading
from collections.abc import Callable, Iterator, Mapping, Sequence
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from tqdm import tqdm

from colony import threads
from colony.errors import ConfigError, install_hint
from colony.study import controllers, task_file
from colony.study.config import StudyConfig, config_from_mapping
from colony.study.replicate import run_task

__all__ = ["Task", "RunSummary", "VerifyError", "run_tasks", "warm", "task_path", "default_jobs"]


@dataclass(frozen=True, slots=True)
class Task:
    """One seed of one variant."""

    variant: str
    config: StudyConfig
    seed: int


@dataclass(frozen=True, slots=True)
class RunSummary:
    """What :func:`run_tasks` did: results by (variant, seed), how many were computed and reused.

    ``recomputed`` names the task files that were there but not reused, and why (with ``resume``);
    ``verified`` the reused task files recomputed to check them (with ``verify``), and ``differed``
    those of them whose recomputation differed (rewritten with ``verify_all``).
    """

    results: dict[tuple[str, int], dict[str, Any]]
    computed: int
    reused: int
    recomputed: dict[Path, str] = field(default_factory=dict)
    verified: tuple[Path, ...] = ()
    differed: tuple[Path, ...] = ()


class VerifyError(ConfigError):
    """Reused task files that recomputing showed were not what their settings and seeds give."""


def _same(stored: Mapping[str, Any], fresh: Mapping[str, Any]) -> bool:
    """Whether a task's stored result is, bit for bit, what recomputing it gave (``seconds``, the wall time, aside)."""
    def text(result: Mapping[str, Any]) -> str:
        return json.dumps({k: v for k, v in result.items() if k not in ("seconds", "digest")}, sort_keys=True)
    return text(stored) == text(json.loads(json.dumps(fresh)))


def default_jobs() -> int:
    """One job per thread of the budget: all cores this process may use, unless ``--threads`` says less."""
    return threads.get_threads()


def task_path(out: Path, variant: str, seed: int) -> Path:
    """Where a finished task is kept (see :func:`colony.study.task_file.path`)."""
    return task_file.path(out, variant, seed)


def _run_settings(settings: dict[str, Any], seed: int) -> dict[str, Any]:
    """A worker's entry point: plain settings in (so any backend can ship them), a result out."""
    return run_task(config_from_mapping(settings), seed)


def warm() -> None:
    """Compile (or load from numba's disk cache) every kernel a task uses, with a tiny task."""
    tiny = config_from_mapping({"seeds": (0,), "robots": 2, "repetitions": 1, "world_size": 12, "train_steps": 5,
                                "steps_maze": 3, "steps_aggregate": 3, "steps_empty": 3, "resamples": 99,
                                "training": {"trials": 20}})
    run_task(tiny, 0)


def _start_worker(budget: int) -> None:
    """A pool worker's start: its share of the thread budget (its first task loads the kernels, once)."""
    threads.set_threads(budget)


@contextlib.contextmanager
def _interrupts_blocked() -> Iterator[None]:
    """SIGINT blocked in this thread while the block runs: a process started in it starts with SIGINT blocked.

    A Ctrl-C meanwhile stays pending and arrives when the block ends.
    """
    if not hasattr(signal, "pthread_sigmask"):  # pragma: no cover - Windows has no signal masks
        yield
        return
    previous = signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT})
    try:
        yield
    finally:
        signal.pthread_sigmask(signal.SIG_SETMASK, previous)


@contextlib.contextmanager
def _interrupts_deferred() -> Iterator[None]:
    """Ctrl-C waits while the block runs (workers being stopped); one that came is raised after it."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    came: list[int] = []
    previous = signal.signal(signal.SIGINT, lambda number, frame: came.append(number))
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, previous if previous is not None else signal.default_int_handler)
    if came:
        raise KeyboardInterrupt


def _ray_task(settings: dict[str, Any], seed: int, budget: int) -> dict[str, Any]:
    """A Ray worker's entry point: :func:`_run_settings` on the task's share of threads."""
    threads.set_threads(min(budget, threads.team_size()))
    return _run_settings(settings, seed)


@contextlib.contextmanager
def _environment(values: Mapping[str, str]) -> Iterator[None]:
    """``values`` in os.environ while the block runs (child processes started in it inherit them)."""
    saved = {name: os.environ.get(name) for name in values}
    os.environ.update(values)
    try:
        yield
    finally:
        for name, value in saved.items():
            if value is None:
                os.environ.pop(name, None)
            else:
                os.environ[name] = value


def run_tasks(
    tasks: Sequence[Task],
    out: Path,
    *,
    jobs: int | None = None,
    ray: bool = False,
    ray_address: str | None = None,
    resume: bool = False,
    progress: bool = True,
    meanwhile: Callable[[], object] | None = None,
    verify: int = 0,
    verify_all: bool = False,
) -> RunSummary:
    """Run ``tasks`` (or read the finished ones with ``resume``) and write each to ``out``.

    ``meanwhile`` is called once while workers run the tasks (before them when they run in this
    process): work the caller needs next, such as loading the modules of its report. With
    ``resume``, ``verify`` reused tasks drawn at random (every one with ``verify_all``) are
    recomputed and compared with their files.

    Raises:
        VerifyError: a verified task differs from its file (not with ``verify_all``, which rewrites it);
            the message names the files. The tasks computed meanwhile are written.
    """
    jobs = default_jobs() if jobs is None else jobs
    if jobs < 1:
        raise ConfigError(f"--jobs {jobs}: allowed is an integer >= 1")
    if isinstance(verify, bool) or not isinstance(verify, int) or verify < 0:
        raise ConfigError(f"--verify {verify!r}: allowed is an integer >= 0")
    for task in tasks:  # the study starts here: every controller it names must be registered
        controllers.check(task.config.controllers, f"variant {task.variant!r}: controllers",
                          task.config.controller_files)
    results: dict[tuple[str, int], dict[str, Any]] = {}
    recomputed: dict[Path, str] = {}
    todo: list[Task] = []
    for task in tasks:
        path = task_path(out, task.variant, task.seed)
        done, why = task_file.read(path, task.config, task.seed) if resume else (None, None)
        if done is not None:
            results[(task.variant, task.seed)] = done
        else:
            todo.append(task)
            if why is not None:
                recomputed[path] = why
    reused = len(results)
    reused_tasks = [t for t in tasks if (t.variant, t.seed) in results]
    checked = reused_tasks if verify_all else random.SystemRandom().sample(reused_tasks, min(verify, len(reused_tasks)))
    checking = {(t.variant, t.seed) for t in checked}
    differed: list[Path] = []
    todo += checked
    bar = tqdm(total=len(tasks) + len(checked), initial=reused, disable=not progress, unit="task", desc="replicates")

    def finish(task: Task, result: dict[str, Any]) -> None:
        path = task_path(out, task.variant, task.seed)
        if "key" in result and result["key"] != task.config.key():  # a worker read files changed since
            raise ConfigError(f"variant {task.variant!r}, seed {task.seed}: a file the study reads (robot_model, "
                              "controller_files) changed while the study ran; run it again")
        if (task.variant, task.seed) in checking and _same(results[(task.variant, task.seed)], result):
            bar.update(1)
            return
        if (task.variant, task.seed) in checking:
            differed.append(path)
            if not verify_all:  # the stored file is kept, for the user to look at
                bar.update(1)
                return
        task_file.write(path, result)
        results[(task.variant, task.seed)] = result
        bar.update(1)

    meanwhile = meanwhile if meanwhile is not None else (lambda: None)
    try:
        if not todo:
            meanwhile()
        elif ray:
            _run_ray(todo, finish, meanwhile, jobs=jobs, address=ray_address)
        elif jobs == 1 or len(todo) == 1:
            meanwhile()
            for task in todo:
                finish(task, run_task(task.config, task.seed))
        else:
            _run_pool(todo, finish, meanwhile, jobs)
    finally:
        bar.close()
    if differed and not verify_all:
        shown = ", ".join(str(p) for p in differed[:5]) + (f" and {len(differed) - 5} more" if len(differed) > 5 else "")
        raise VerifyError(f"--verify recomputed {len(checked)} of the {reused} reused tasks and {len(differed)} "
                          f"differ from their files: {shown}; those files were edited or made by other code, so no "
                          "reused task is trusted: rerun with --verify-all to recompute every one")
    ordered = {(t.variant, t.seed): results[(t.variant, t.seed)] for t in tasks}
    return RunSummary(results=ordered, computed=len(todo) - len(checked), reused=reused, recomputed=recomputed,
                      verified=tuple(task_path(out, t.variant, t.seed) for t in checked), differed=tuple(differed))


Slot = Callable[[Task], "Future[dict[str, Any]]"]
"""Starts one task somewhere (this process, a pool worker, Ray) and returns its future."""


def _here() -> Slot:
    """Tasks run in a thread of this process, the calling process being one of the jobs; its budget is the
    workers' share while they run (:func:`_run_pool`, :func:`_run_ray`).

    A daemon thread, so that an interrupted run does not wait for the task it leaves behind.
    """
    def slot(task: Task) -> Future[dict[str, Any]]:
        future: Future[dict[str, Any]] = Future()

        def run() -> None:
            if not future.set_running_or_notify_cancel():  # cancelled before it began
                return
            try:
                result = _run_settings(task.config.settings(), task.seed)
            except BaseException as err:  # handed to the waiting thread, which raises it
                future.set_exception(err)
            else:
                future.set_result(result)

        threading.Thread(target=run, name=f"colony-task-{task.seed}", daemon=True).start()
        return future

    return slot


def _run_slots(todo: Sequence[Task], slots: Sequence[Slot], finish: Callable[[Task, dict[str, Any]], None],
               meanwhile: Callable[[], object], starting: contextlib.AbstractContextManager = contextlib.nullcontext(),
               ) -> None:
    """Keep one task running on every slot until all are done, finishing each as it comes back.

    ``starting`` holds while every slot gets its first task; ``meanwhile`` runs once every task
    is handed out, beside the last ones.
    """
    queue = collections.deque(todo)
    pending: dict[Future[dict[str, Any]], tuple[Task, Slot]] = {}

    def start(slot: Slot) -> None:
        if queue:
            task = queue.popleft()
            pending[slot(task)] = (task, slot)

    with starting:
        for slot in slots:
            start(slot)
    waited = False
    try:
        while pending:
            if not waited and not queue:
                meanwhile()
                waited = True
            done, _ = wait(pending, return_when=FIRST_COMPLETED)
            for future in done:
                task, slot = pending.pop(future)
                finish(task, future.result())
                start(slot)
    except BaseException:
        for future in pending:
            future.cancel()
        raise


def _run_pool(todo: Sequence[Task], finish: Callable[[Task, dict[str, Any]], None], meanwhile: Callable[[], object],
              jobs: int) -> None:
    """``jobs`` tasks at a time: one in this process, the others in spawned worker processes."""
    jobs = min(jobs, len(todo))
    share = threads.worker_threads(jobs)
    pool = ProcessPoolExecutor(max_workers=jobs - 1, mp_context=multiprocessing.get_context("spawn"),
                               initializer=_start_worker, initargs=(share,))

    def worker(task: Task) -> Future[dict[str, Any]]:
        with _interrupts_blocked():  # a worker it starts never sees the terminal's Ctrl-C
            return pool.submit(_run_settings, task.config.settings(), task.seed)

    try:
        # The workers start at their first tasks, with their share in the environment before they import numba.
        # This process's own task runs on a share too; its main thread only waits and writes task files meanwhile.
        with threads.budget(share):
            _run_slots(todo, [_here()] + [worker] * (jobs - 1), finish, meanwhile,
                       starting=_environment(threads.worker_environment(share)))
    except BaseException:
        with _interrupts_deferred():
            _stop_pool(pool)
        raise
    # Every task is back: the workers exit on their own while this process writes its report.
    pool.shutdown(wait=False)


_GRACE_S = 1.0
"""How long a terminated worker has to exit before it is killed, s."""


def _stop_pool(pool: ProcessPoolExecutor) -> None:
    """Stop every worker now (the tasks they run are lost; the finished ones are on disk)."""
    # The pool's own table of its processes (Python 3.14 has terminate_workers() for this).
    processes = list((getattr(pool, "_processes", None) or {}).values())
    for process in processes:
        process.terminate()
    for process in processes:
        process.join(_GRACE_S)
        if process.is_alive():
            process.kill()
            process.join(_GRACE_S)
    pool.shutdown(wait=True, cancel_futures=True)


def _run_ray(todo: Sequence[Task], finish: Callable[[Task, dict[str, Any]], None], meanwhile: Callable[[], object],
             *, jobs: int, address: str | None) -> None:
    """On Ray: a local instance of ``jobs`` CPUs (this process one of the jobs), or the cluster at ``address``."""
    try:
        import ray
    except ImportError:
        raise ConfigError(f"--ray needs Ray: {install_hint('cluster')}") from None
    share = threads.worker_threads(jobs)
    started = not ray.is_initialized()
    if started:  # the job's workers start with their share of threads in their environment
        environment = {"env_vars": threads.worker_environment(share)}
        if address:
            ray.init(address=address, include_dashboard=False, log_to_driver=False, runtime_env=environment)
        else:
            ray.init(num_cpus=max(1, jobs - 1) * share, include_dashboard=False, log_to_driver=False,
                     runtime_env=environment)
    refs: list[Any] = []
    try:
        # Each Ray worker loads the kernels on its first task and keeps them for the next ones.
        remote = ray.remote(num_cpus=share)(_ray_task)

        def worker(task: Task) -> Future[dict[str, Any]]:
            refs.append(remote.remote(task.config.settings(), task.seed, share))
            return refs[-1].future()

        if address:  # the cluster decides how many run at once
            _run_slots(todo, [worker] * len(todo), finish, meanwhile)
        else:
            with threads.budget(share):
                _run_slots(todo, [_here()] + [worker] * (jobs - 1), finish, meanwhile)
    except BaseException:
        with _interrupts_deferred():
            for ref in refs:  # on a cluster the tasks would run on after this driver left
                with contextlib.suppress(Exception):
                    ray.cancel(ref, force=True)
            if started:
                ray.shutdown()
                started = False
        raise
    finally:
        if started:
            ray.shutdown()
