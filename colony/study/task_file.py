"""A finished task on disk, ``DIR/tasks/VARIANT/seed_N.json``: stamped with a digest, and trusted only once checked.

:func:`write` stores a task's result whole (written aside and renamed) with ``digest``, the
SHA-256 of its content, which includes ``key``, the digest of the settings that made it
(:meth:`~colony.study.config.StudyConfig.key`). :func:`read` gives a stored result back only
if its digest matches, it was made with the same settings and seed, and every value the report
pools has the shape, type and range those settings give (distances finite, from 0 to the
longest path a robot can drive); otherwise it says why, so that ``--resume`` recomputes the
task and tells the user.

The digest finds damage, not a deliberate edit (it has no key: an editor can recompute it);
what finds a forged file is recomputing it, ``--resume --verify K`` (see :mod:`colony.study.runner`).
"""

from __future__ import annotations

import json
import math
import os
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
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


@dataclass(frozen=True, slots=True)
class _Measure:
    """What a stored measure of every robot may hold: ``kind`` (``f`` floats, ``i`` integers, ``b`` booleans),
    and for numbers the range ``low(steps, longest)`` to ``high(steps, longest)``, ``longest`` a step's longest path."""

    kind: str
    low: Callable[[int, float], float] = lambda steps, longest: -math.inf
    high: Callable[[int, float], float] = lambda steps, longest: math.inf
    also: float | None = None
    """One more value allowed outside the range (``first_stuck`` = -1: never stuck)."""
    rule: str = ""


MEASURE_RULES: dict[str, _Measure] = {
    "distance": _Measure("f", lambda t, s: 0.0, lambda t, s: s * t * (1 + 1e-9),
                         rule="the longest path a robot drives in {steps} steps"),
    "stuck": _Measure("b"),
    "cells": _Measure("i", lambda t, s: 1, lambda t, s: t + 1, rule="at least 1, at most one per step and the start"),
    "displacement": _Measure("f", lambda t, s: 0.0, lambda t, s: s * t * (1 + 1e-9),
                             rule="no farther than the longest path a robot drives in {steps} steps"),
    "first_stuck": _Measure("i", lambda t, s: 1, lambda t, s: t, also=-1, rule="a step from 1 to {steps}, or -1"),
    "stuck_fraction": _Measure("f", lambda t, s: 0.0, lambda t, s: 1.0, rule="a fraction"),
    "turning": _Measure("f", lambda t, s: 0.0, lambda t, s: math.pi, rule="radians per step"),
}
"""Every measure a task stores per robot (:data:`colony.study.replicate.MEASURES`), as the report pools it."""

TRAINING_FACTS: dict[str, tuple[str, float]] = {
    "trials": ("count", 0), "accepted": ("count", 0), "generations": ("count", 0), "n_hidden": ("count", 1),
    "base_error": ("number", 0.0), "final_error": ("number", 0.0), "held_out_action_error": ("number", 0.0),
    "mutation_sigma": ("number", 0.0), "base_mutate_prob": ("number", 0.0), "final_fitness": ("number", -math.inf),
    "bias": ("flag", 0), "agent_steps": ("count", 0), "timesteps": ("count", 0),
    "curve": ("curve", 0), "settings": ("settings", 0), "layers": ("layers", 0),
}
"""The training facts the learners report and results.json copies: their kind and least value; any other fact
must be a finite number, a flag, a short text or null."""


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
    if isinstance(result.get("seed"), bool) or result.get("seed") != seed:
        raise _Refused(f"holds seed {result.get('seed')!r}, not {seed}")
    _table(result, "the result", ("format", "seed", "key", "recording", "random_speed", "training", "worlds",
                                  "seconds", "digest"), exact=True)
    _number(result.get("seconds"), "seconds", low=0.0)
    recording = _table(result.get("recording"), "recording", ("steps", "examples", "corner_escapes"), exact=True)
    for key, value in recording.items():
        if isinstance(value, bool) or not isinstance(value, int) or value < 0:
            raise _Refused(f"recording.{key} = {value!r} is not a count")
    speed = result.get("random_speed")
    if not isinstance(speed, list) or len(speed) != 2:
        raise _Refused("random_speed is not [mean, spread]")
    _number(speed[0], "random_speed mean")
    _number(speed[1], "random_speed spread", low=0.0)
    training = _table(result.get("training"), "training", learned(config.controllers, config.controller_files), exact=True)
    for name, info in training.items():
        _training(info, f"training.{name}")
    worlds = _table(result.get("worlds"), "worlds", [str(w) for w in WORLD_NAMES], exact=True)
    longest = RobotSpec().max_step
    shape = (config.repetitions, config.robots)
    for world, entry in worlds.items():
        entry = _table(entry, f"worlds.{world}", ("steps", "controllers"), exact=True)
        steps = config.steps[world]
        if isinstance(entry["steps"], bool) or entry["steps"] != steps:
            raise _Refused(f"worlds.{world}.steps = {entry['steps']!r}; the settings give {steps}")
        cells = _table(entry["controllers"], f"worlds.{world}.controllers", config.controllers, exact=True)
        for name, cell in cells.items():
            where = f"worlds.{world}.controllers.{name}"
            cell = _table(cell, where, (*MEASURE_RULES, "speed_mean", "speed_std"), exact=True)
            for measure, rule in MEASURE_RULES.items():
                values = _array(cell[measure], f"{where}.{measure}", rule.kind, shape)
                if rule.kind == "b":
                    continue
                low, high = rule.low(steps, longest), rule.high(steps, longest)
                inside = (values >= low) & (values <= high)
                if rule.also is not None:
                    inside |= values == rule.also
                if not inside.all():
                    bad = values[~inside].flat[0].item()
                    raise _Refused(f"{where}.{measure} holds a value outside {low:g} to {high:g} ({bad!r}: "
                                   f"{rule.rule.format(steps=steps)})")
            _number(cell["speed_mean"], f"{where}.speed_mean")
            _number(cell["speed_std"], f"{where}.speed_std", low=0.0)


def _table(value: Any, where: str, keys: Sequence[str], *, exact: bool = False) -> dict[str, Any]:
    """``value`` if it is a JSON object holding ``keys`` (and, if ``exact``, nothing else)."""
    if not isinstance(value, dict):
        raise _Refused(f"{where} is not a table")
    missing = [key for key in keys if key not in value]
    if missing:
        raise _Refused(f"{where} lacks {missing[0]!r}")
    extra = [key for key in value if key not in keys]
    if exact and extra:
        raise _Refused(f"{where} holds {extra[0]!r}, which this colony does not write there")
    return value


def _number(value: Any, where: str, *, low: float | None = None) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value) \
            or (low is not None and value < low):
        raise _Refused(f"{where} = {value!r} is not a finite number" + (f" >= {low:g}" if low is not None else ""))
    return float(value)


def _array(value: Any, where: str, kind: str, shape: tuple[int, ...] | None) -> np.ndarray:
    """``value`` as an array of ``kind`` (``f`` finite numbers, ``i`` integers, ``b`` booleans) and ``shape``
    (None: any 2-D shape)."""
    try:
        array = np.asarray(value)
    except (ValueError, OverflowError):
        raise _Refused(f"{where} is ragged; the settings give shape {shape}") from None
    if (array.ndim != 2) if shape is None else (array.shape != shape):
        raise _Refused(f"{where} has shape {array.shape}; the settings give {shape}")
    allowed = {"f": "iuf", "i": "iu", "b": "b"}[kind]
    if array.dtype.kind not in allowed or (kind == "f" and not np.all(np.isfinite(array))):
        told = {"f": "finite numbers", "i": "integers", "b": "true and false"}[kind]
        raise _Refused(f"{where} holds values other than {told}")
    return array


def _training(info: Any, where: str) -> None:
    """A learned controller's facts, each of its kind; its chromosome, if kept, must build the network it names."""
    if not isinstance(info, dict):
        raise _Refused(f"{where} is not a table")
    for key, value in info.items():
        if key == "chromosome":
            continue
        kind, least = TRAINING_FACTS.get(key, ("any", 0))
        told = f"{where}.{key} = {value!r}"
        if kind == "count" and (isinstance(value, bool) or not isinstance(value, int) or value < least):
            raise _Refused(f"{told} is not a count >= {least:g}")
        if kind == "number":
            _number(value, f"{where}.{key}", low=least if math.isfinite(least) else None)
        if kind == "flag" and not isinstance(value, bool):
            raise _Refused(f"{told} is not true or false")
        if kind == "curve":  # learning-curve points: agent-steps, distance, cells, stuck fraction
            points = _array(value, f"{where}.{key}", "f", (len(value) if isinstance(value, list) else -1, 4))
            if points[:, 0].min() < 0:
                raise _Refused(f"{where}.{key} has a point at negative agent-steps")
        if kind == "settings" and not (isinstance(value, dict) and len(value) < 100 and all(
                isinstance(v, (bool, int, float)) and math.isfinite(v) for v in value.values())):
            raise _Refused(f"{where}.{key} is not a table of finite numbers and flags")
        if kind == "layers":  # a policy's [[W, b], ...]
            if not isinstance(value, list) or not value or not all(isinstance(layer, list) and len(layer) == 2
                                                                    for layer in value):
                raise _Refused(f"{where}.{key} is not a list of [weights, biases] layers")
            for i, (weights, biases) in enumerate(value):
                rows = _array(weights, f"{where}.{key}[{i}] weights", "f", None)
                _array(biases, f"{where}.{key}[{i}] biases", "f", (rows.shape[0],))
        if kind == "any" and not (value is None or isinstance(value, bool) or (isinstance(value, str) and len(value) < 200)
                                  or (isinstance(value, (int, float)) and math.isfinite(value))):
            raise _Refused(f"{told} is not a finite number, a flag, a short text or null")
    if "chromosome" not in info:
        return
    hidden, bias = info.get("n_hidden"), info.get("bias")
    if isinstance(hidden, bool) or not isinstance(hidden, int) or not 1 <= hidden <= 10_000 \
            or not isinstance(bias, bool):
        raise _Refused(f"{where} names no network (n_hidden {hidden!r}, bias {bias!r})")
    length = MLPController.chromosome_length(RobotSpec().num_sensors, hidden, 2, bias)
    _array(info["chromosome"], f"{where}.chromosome", "f", (length,))
