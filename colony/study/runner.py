"""Running a study's tasks (variants x seeds): in this process, over a local process pool, or on Ray.

Every task is independent and seeded by its own seed alone, so the backend and the number of
jobs change only the wall time, never a result. Each finished task is written to
``DIR/tasks/VARIANT/seed_N.json`` (JSON, atomically: written aside and renamed) as soon as it
comes back; with ``resume`` a task whose file exists and was made with the same settings is
read instead of recomputed, so a killed study loses only the tasks that were running.

Numba's compiled kernels are cached on disk (``cache=True``): :func:`warm` runs a tiny task in
the parent first, so workers load the kernels instead of each compiling them.
"""

from __future__ import annotations

import json
import multiprocessing
import os
from collections.abc import Callable, Sequence
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from tqdm import tqdm

from colony.errors import ConfigError
from colony.study.config import StudyConfig, config_from_mapping
from colony.study.replicate import TASK_FORMAT, run_task

__all__ = ["Task", "RunSummary", "run_tasks", "warm", "task_path", "default_jobs"]


@dataclass(frozen=True, slots=True)
class Task:
    """One seed of one variant."""

    variant: str
    config: StudyConfig
    seed: int


@dataclass(frozen=True, slots=True)
class RunSummary:
    """What :func:`run_tasks` did: results by (variant, seed), how many were computed and reused."""

    results: dict[tuple[str, int], dict[str, Any]]
    computed: int
    reused: int


def default_jobs() -> int:
    """All cores this process may use."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # not Linux
        return os.cpu_count() or 1


def task_path(out: Path, variant: str, seed: int) -> Path:
    """Where a finished task is kept."""
    return out / "tasks" / variant / f"seed_{seed}.json"


def _write(path: Path, result: dict[str, Any]) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    aside = path.with_suffix(".json.part")
    aside.write_text(json.dumps(result) + "\n")
    os.replace(aside, path)


def _finished(path: Path, task: Task) -> dict[str, Any] | None:
    """The task's stored result if it is complete and was made with the same settings."""
    try:
        result = json.loads(path.read_text())
    except (OSError, ValueError):
        return None
    if not isinstance(result, dict) or result.get("format") != TASK_FORMAT:
        return None
    if result.get("key") != task.config.key() or result.get("seed") != task.seed:
        return None
    return result


def _run_settings(settings: dict[str, Any], seed: int) -> dict[str, Any]:
    """A worker's entry point: plain settings in (so any backend can ship them), a result out."""
    return run_task(config_from_mapping(settings), seed)


def warm() -> None:
    """Compile (or load from numba's disk cache) every kernel a task uses, with a tiny task."""
    tiny = StudyConfig(seeds=(0,), robots=2, repetitions=1, world_size=12, train_steps=5, steps_maze=3,
                       steps_aggregate=3, steps_empty=3, trials=20, resamples=99)
    run_task(tiny, 0)


def run_tasks(
    tasks: Sequence[Task],
    out: Path,
    *,
    jobs: int | None = None,
    ray: bool = False,
    ray_address: str | None = None,
    resume: bool = False,
    progress: bool = True,
) -> RunSummary:
    """Run ``tasks`` (or read the finished ones with ``resume``) and write each to ``out``."""
    jobs = default_jobs() if jobs is None else jobs
    if jobs < 1:
        raise ConfigError(f"--jobs {jobs}: allowed is an integer >= 1")
    results: dict[tuple[str, int], dict[str, Any]] = {}
    todo: list[Task] = []
    for task in tasks:
        done = _finished(task_path(out, task.variant, task.seed), task) if resume else None
        if done is not None:
            results[(task.variant, task.seed)] = done
        else:
            todo.append(task)
    reused = len(results)
    bar = tqdm(total=len(tasks), initial=reused, disable=not progress, unit="task", desc="replicates")

    def finish(task: Task, result: dict[str, Any]) -> None:
        _write(task_path(out, task.variant, task.seed), result)
        results[(task.variant, task.seed)] = result
        bar.update(1)

    try:
        if todo and ray:
            _run_ray(todo, finish, jobs=jobs, address=ray_address)
        elif todo and (jobs == 1 or len(todo) == 1):
            for task in todo:
                finish(task, run_task(task.config, task.seed))
        elif todo:
            _run_pool(todo, finish, jobs)
    finally:
        bar.close()
    ordered = {(t.variant, t.seed): results[(t.variant, t.seed)] for t in tasks}
    return RunSummary(results=ordered, computed=len(todo), reused=reused)


def _run_pool(todo: Sequence[Task], finish: Callable[[Task, dict[str, Any]], None], jobs: int) -> None:
    warm()
    context = multiprocessing.get_context("spawn")
    with ProcessPoolExecutor(max_workers=min(jobs, len(todo)), mp_context=context) as pool:
        pending = {pool.submit(_run_settings, t.config.settings(), t.seed): t for t in todo}
        try:
            while pending:
                done, _ = wait(pending, return_when=FIRST_COMPLETED)
                for future in done:
                    finish(pending.pop(future), future.result())
        except BaseException:
            for future in pending:
                future.cancel()
            raise


def _run_ray(todo: Sequence[Task], finish: Callable[[Task, dict[str, Any]], None], *, jobs: int,
             address: str | None) -> None:
    try:
        import ray
    except ImportError:
        raise ConfigError("--ray needs Ray: pip install 'colony[cluster]'") from None
    started = not ray.is_initialized()
    if started:
        if address:
            ray.init(address=address, include_dashboard=False, log_to_driver=False)
        else:
            ray.init(num_cpus=jobs, include_dashboard=False, log_to_driver=False)
    try:
        warm()
        remote = ray.remote(num_cpus=1)(_run_settings)
        pending = {remote.remote(t.config.settings(), t.seed): t for t in todo}
        while pending:
            done, _ = ray.wait(list(pending), num_returns=1)
            for ref in done:
                finish(pending.pop(ref), ray.get(ref))
    finally:
        if started:
            ray.shutdown()
