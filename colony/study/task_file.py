"""A finished task on disk, ``DIR/tasks/VARIANT/seed_N.json``: stamped with a digest, and trusted only once checked.

:func:`write` stores a task's result whole (written aside and renamed) with ``digest``, the
SHA-256 of its content, which includes ``key``, the digest of the settings that made it
(:meth:`~colony.study.config.StudyConfig.key`). :func:`read` gives a stored result back only
if its digest matches, it was made with the same settings and seed, and every value the report
pools has the shape, type and range those settings give (distances finite, from 0 to the
longest path a robot can drive); otherwise it says why, so that ``--resume`` recomputes the
task and tells the user.
"""

from __future__ import annotations

import json
import math
import os
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from colony import validate
from colony.control.mlp import MLPController
from colony.errors import ConfigError
from colony.files import atomic_output, json_digest
from colony.sim.robot import RobotSpec
from colony.sim.worldgen import WORLD_NAMES
from colony.study.config import StudyConfig
from colony.study.controllers import learned
from colony.study.replicate import TASK_FORMAT

__all__ = ["path", "write", "read", "MAX_TASK_BYTES"]

MAX_TASK_BYTES = 1 << 28
"""Largest task file read (256 MiB): a study of 10,000 robots and 100 repetitions writes well under it."""


def path(out: Path, variant: str, seed: int) -> Path:
    """Where a finished task is kept; ``variant`` must be a single file name, so the file stays inside ``out``."""
    validate.path_component(variant, "variant name")
    return out / "tasks" / variant / f"seed_{seed}.json"


def write(target: Path, result: Mapping[str, Any]) -> None:
    """Store ``result`` at ``target`` with its digest, whole or not at all."""
    target.parent.mkdir(parents=True, exist_ok=True)
    stamped = {**result, "digest": json_digest(result)}
    with atomic_output(target) as aside:
        aside.write_text(json.dumps(stamped) + "\n", encoding="utf-8")


class _Refused(Exception):
    """Why a stored task is not reused."""


def read(source: Path, config: StudyConfig, seed: int) -> tuple[dict[str, Any] | None, str | None]:
    """``(result, None)`` if ``source`` holds this task, checked; ``(None, why)`` if it holds something else.

    ``(None, None)`` when there is no file: the task was never finished.
    """
    if not os.path.lexists(source):
        return None, None
    try:
        text = validate.file_text(source, "it", limit=MAX_TASK_BYTES, kind="a task's result")
    except ConfigError as err:
        return None, f"cannot be read ({err})"
    try:
        result = json.loads(text)
    except (ValueError, RecursionError):
        return None, "is not valid JSON (cut short or damaged)"
    try:
        _check(result, config, seed)
    except _Refused as why:
        return None, str(why)
    return {key: value for key, value in result.items() if key != "digest"}, None


def _check(result: Any, config: StudyConfig, seed: int) -> None:
    if not isinstance(result, dict):
        raise _Refused("is not a task's result")
    if result.get("format") != TASK_FORMAT:
        raise _Refused(f"has format {result.get('format')!r}; this colony writes {TASK_FORMAT}")
    if "digest" not in result:
        raise _Refused("has no digest (written by an older colony)")
    if result["digest"] != json_digest(result):
        raise _Refused("does not match its digest: it was edited or damaged")
    if result.get("key") != config.key():
        raise _Refused("was made with other settings")
    if result.get("seed") != seed:
        raise _Refused(f"holds seed {result.get('seed')!r}, not {seed}")
    _number(result.get("seconds"), "seconds", low=0.0)
    recording = _table(result.get("recording"), "recording", ("steps", "examples", "corner_escapes"))
    for key, value in recording.items():
        if isinstance(value, bool) or not isinstance(value, int) or value < 0:
            raise _Refused(f"recording.{key} = {value!r} is not a count")
    speed = result.get("random_speed")
    if not isinstance(speed, list) or len(speed) != 2:
        raise _Refused("random_speed is not [mean, spread]")
    for value in speed:
        _number(value, "random_speed")
    training = _table(result.get("training"), "training", learned(config.controllers))
    for name, info in training.items():
        _training(info, f"training.{name}")
    worlds = _table(result.get("worlds"), "worlds", [str(w) for w in WORLD_NAMES])
    longest = RobotSpec().max_step
    for world, entry in worlds.items():
        entry = _table(entry, f"worlds.{world}", ("steps", "controllers"))
        steps = config.steps[world]
        if entry["steps"] != steps:
            raise _Refused(f"worlds.{world}.steps = {entry['steps']!r}; the settings give {steps}")
        cells = _table(entry["controllers"], f"worlds.{world}.controllers", config.controllers)
        for name, cell in cells.items():
            where = f"worlds.{world}.controllers.{name}"
            cell = _table(cell, where, ("distance", "stuck", "speed_mean", "speed_std"))
            shape = (config.repetitions, config.robots)
            distance = _array(cell["distance"], f"{where}.distance", "f", shape)
            if np.any(distance < 0) or np.any(distance > longest * steps * (1 + 1e-9)):
                raise _Refused(f"{where}.distance holds a value outside 0 to {longest * steps:g}, the longest path "
                               f"a robot drives in {steps} steps")
            _array(cell["stuck"], f"{where}.stuck", "b", shape)
            _number(cell["speed_mean"], f"{where}.speed_mean")
            _number(cell["speed_std"], f"{where}.speed_std", low=0.0)


def _table(value: Any, where: str, keys: Sequence[str]) -> dict[str, Any]:
    """``value`` if it is a JSON object holding ``keys``."""
    if not isinstance(value, dict):
        raise _Refused(f"{where} is not a table")
    missing = [key for key in keys if key not in value]
    if missing:
        raise _Refused(f"{where} lacks {missing[0]!r}")
    return value


def _number(value: Any, where: str, *, low: float | None = None) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value) \
            or (low is not None and value < low):
        raise _Refused(f"{where} = {value!r} is not a finite number" + (f" >= {low:g}" if low is not None else ""))
    return float(value)


def _array(value: Any, where: str, kind: str, shape: tuple[int, ...]) -> np.ndarray:
    """``value`` as an array of ``kind`` (``f`` finite floats, ``b`` booleans) and ``shape``."""
    try:
        array = np.asarray(value)
    except ValueError:
        raise _Refused(f"{where} is ragged; the settings give shape {shape}") from None
    if array.shape != shape:
        raise _Refused(f"{where} has shape {array.shape}; the settings give {shape}")
    if array.dtype.kind != kind or (kind == "f" and not np.all(np.isfinite(array))):
        raise _Refused(f"{where} holds values other than {'finite numbers' if kind == 'f' else 'true and false'}")
    return array


def _training(info: Any, where: str) -> None:
    """A learned controller's facts; its chromosome, if kept, must build the network it names."""
    if not isinstance(info, dict):
        raise _Refused(f"{where} is not a table")
    if "chromosome" not in info:
        return
    hidden, bias = info.get("n_hidden"), info.get("bias")
    if isinstance(hidden, bool) or not isinstance(hidden, int) or not 1 <= hidden <= 10_000 \
            or not isinstance(bias, bool):
        raise _Refused(f"{where} names no network (n_hidden {hidden!r}, bias {bias!r})")
    length = MLPController.chromosome_length(RobotSpec().num_sensors, hidden, 2, bias)
    _array(info["chromosome"], f"{where}.chromosome", "f", (length,))
