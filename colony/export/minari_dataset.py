"""A recording as a Minari dataset: one episode per robot (Minari has no multi-agent format).

Robot r's episode holds its rows in step order: observations (T, 7) float32 (NaN where a
reading was not valid), and the T - 1 transitions between them: actions (T - 1, 2) float32,
rewards (T - 1,) float64 (the recorded reward; NaN for a recording without one, such as the
robots', whose odometry is in the infos), terminations False and truncation True at the end.
The last row's action and reward have no next observation, so Minari cannot hold them; the
tidy table (:mod:`colony.export.table`) keeps every row. Infos per step: ``robot``, ``step``
and ``valid`` (T, 1) each, and ``pose`` (T, 3) or ``odometry`` (T, 2) where recorded. The recording's
metadata is the dataset's ``description`` (JSON). Loaded with ``minari.load_dataset(dataset_id)``
with ``MINARI_DATASETS_PATH`` set to the folder it was written to. A simulated recording carries
its env spec (:func:`recording_env_spec`: ``colony/Maze-v0`` and so on, in the recorded map), so
``dataset.recover_environment()`` gives a one-robot env of the recording's world and robot.
"""

from __future__ import annotations

import contextlib
import dataclasses
import io
import json
import os
import re
import warnings
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np

from colony.errors import ConfigError, MissingExtraError, install_hint
from colony.learning.dataset import Dataset

__all__ = ["default_dataset_id", "recording_env_spec", "robot_episodes", "write_minari"]


def default_dataset_id(dataset: Dataset, stem: str) -> str:
    """``colony/<world>/<stem>-v0``, with every character Minari refuses in a name made ``-``."""

    def clean(text: str) -> str:
        return re.sub(r"[^A-Za-z0-9_]+", "_", text).strip("_") or "recording"

    return f"colony/{clean(str(dataset.metadata.get('world', 'world')))}/{clean(stem)}-v0"


def robot_episodes(dataset: Dataset) -> list[dict[str, Any]]:
    """Each robot's rows as one episode's arrays (see the module docstring), robots in id order.

    A robot with a single row has no transition and no episode.
    """
    order = np.lexsort((dataset.step, dataset.robot))
    robots = dataset.robot[order]
    starts = np.flatnonzero(np.r_[True, robots[1:] != robots[:-1]])
    episodes = []
    for rows in np.split(order, starts[1:]):
        if len(rows) < 2:
            continue
        moves = rows[:-1]
        # (T, 1), not (T,): Minari 0.5's arrow storage cannot read back a per-step scalar info.
        infos: dict[str, np.ndarray] = {"robot": dataset.robot[rows, None], "step": dataset.step[rows, None],
                                        "valid": dataset.valid[rows, None]}
        for name, values in (("pose", dataset.poses), ("odometry", dataset.odometry)):
            if values is not None:
                infos[name] = values[rows]
        rewards = dataset.rewards[moves] if dataset.rewards is not None else np.full(len(moves), np.nan)
        episodes.append({
            "observations": dataset.observations[rows],
            "actions": dataset.actions[moves],
            "rewards": rewards,
            "terminations": np.zeros(len(moves), dtype=bool),
            "truncations": np.arange(len(moves)) == len(moves) - 1,
            "infos": infos,
        })
    return episodes


def recording_env_spec(dataset: Dataset) -> Any:
    """The Gymnasium ``EnvSpec`` of the env a simulated recording was made in, None for a robots' recording.

    The id is the recorded world's task (:func:`colony.rl.tasks.task_id`; ``colony/Maze-v0`` for a
    map of any other name) and the kwargs fix its map (``world_map``), cell size, robot, sensor
    noise and episode length (the recording's steps), so the recovered env is the recording's world.
    """
    import gymnasium

    from colony.rl.tasks import maze_v0, task_id

    meta = dataset.metadata
    if meta.get("source") != "sim" or not isinstance(meta.get("world_map"), str):
        return None
    world = str(meta.get("world", ""))
    spec = gymnasium.spec(task_id(world) or maze_v0.gym_id)
    kwargs: dict[str, Any] = {**spec.kwargs, "world_map": meta["world_map"],
                              "max_cycles": int(dataset.step.max()) + 1 if len(dataset) else 1}
    for key in ("cell_size", "sensor_noise", "robot"):
        if key in meta:
            kwargs[key] = meta[key]
    return dataclasses.replace(spec, kwargs=kwargs)


@contextlib.contextmanager
def _datasets_root(root: Path | None) -> Iterator[None]:
    """Minari's dataset folder (``MINARI_DATASETS_PATH``) set to ``root`` for the block."""
    if root is None:
        yield
        return
    before = os.environ.get("MINARI_DATASETS_PATH")
    os.environ["MINARI_DATASETS_PATH"] = str(root)
    try:
        yield
    finally:
        if before is None:
            del os.environ["MINARI_DATASETS_PATH"]
        else:
            os.environ["MINARI_DATASETS_PATH"] = before


def write_minari(dataset: Dataset, dataset_id: str, root: str | os.PathLike[str] | None = None, *,
                 force: bool = False) -> Path:
    """Write ``dataset`` as the Minari dataset ``dataset_id`` under ``root`` (Minari's default folder if None).

    Returns the dataset's folder. Stored in Minari's ``arrow`` format (pyarrow; no HDF5 needed).

    Raises:
        MissingExtraError: Minari or pyarrow is not installed.
        ConfigError: the dataset exists (unless ``force``, which replaces it), or no robot has two rows.
    """
    try:
        import gymnasium
        import minari
        import pyarrow  # noqa: F401
        from minari.data_collector import EpisodeBuffer
        from minari.storage import get_dataset_path
    except ImportError as err:
        raise MissingExtraError(f"exporting to Minari needs minari and pyarrow: {install_hint('export')} ({err})") from err
    episodes = robot_episodes(dataset)
    if not episodes:
        raise ConfigError("the recording has no robot with two or more steps: a Minari episode needs a transition")
    robot = dataset.metadata.get("robot", {})
    max_range = float(robot.get("max_range", 5.0))
    limit = float(robot.get("max_wheel_speed", 2.0))
    seed = dataset.metadata.get("seed")
    buffers = [EpisodeBuffer(id=i, seed=seed if isinstance(seed, int) else None, **episode)
               for i, episode in enumerate(episodes)]
    env_spec = recording_env_spec(dataset)
    with _datasets_root(Path(root).resolve() if root is not None else None):
        path = Path(get_dataset_path(dataset_id))
        if path.exists():
            if not force:
                raise ConfigError(f"Minari dataset {dataset_id!r} exists in {path.parent}; give --force to replace it")
            with contextlib.redirect_stdout(io.StringIO()):  # Minari prints that it deleted it
                minari.delete_dataset(dataset_id)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", UserWarning)  # Minari asks for an author email (and a robots' env spec)
            minari.create_dataset_from_buffers(
                dataset_id, buffers, env=env_spec, algorithm_name=str(dataset.metadata.get("controller", "unknown")),
                author="colony export",
                observation_space=gymnasium.spaces.Box(0.0, max_range, (dataset.observations.shape[1],), np.float32),
                action_space=gymnasium.spaces.Box(-limit, limit, (dataset.actions.shape[1],), np.float32),
                description=json.dumps(dict(dataset.metadata), sort_keys=True), data_format="arrow",
            )
    return path
