"""The state file of a fitness-evolution run: config, curve, every generation's candidates and fitness.

An ``.npz`` (no pickle) written whole after each generation, with a SHA-256 digest of its
members; :func:`load_state` checks everything before ``colony evolve --resume`` uses it.
"""

from __future__ import annotations

import hashlib
import json
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from colony.control.mlp import MLPController
from colony.errors import ConfigError
from colony.files import atomic_output
from colony.learning.evolution_config import EvolutionConfig, Optimizer
from colony.npz import Archive, read_archive
from colony.sim.robot import RobotSpec

__all__ = ["CURVE_COLUMNS", "save_state", "load_state"]

CURVE_COLUMNS = ("generation", "seconds", "best", "mean", "centre", "centre_distance", "rule_distance")
"""Columns of the curve: generation, wall seconds since the run began (summed over resumed
sessions), best and mean
candidate fitness, fitness and mean distance of the network kept (CMA-ES mean or parent), and
the rule controller's mean distance on the same layouts and poses (world units)."""

_STATE_KEYS = ("config", "curve", "candidates", "fitness")
_MAX_STATE_CONFIG = 4096
"""Longest config text a state file may hold, characters: the settings' JSON is a few hundred."""


def _state_digest(arrays: Mapping[str, NDArray]) -> str:
    """SHA-256 of the state's members: each one's name, dtype, shape and bytes, in a fixed order."""
    digest = hashlib.sha256()
    for key in _STATE_KEYS:
        value = np.ascontiguousarray(arrays[key])
        digest.update(f"{key}:{value.dtype.str}:{value.shape}:".encode())
        digest.update(value.tobytes())
    return "sha256:" + digest.hexdigest()


def save_state(path: Path, config: EvolutionConfig, curve, candidates, fitness) -> None:
    """The state after a generation, whole (written aside and renamed) and with the digest of its members."""
    arrays = {"config": np.array(json.dumps(config.to_dict())), "curve": np.array(curve, dtype=np.float64),
              "candidates": np.array(candidates, dtype=np.float64), "fitness": np.array(fitness, dtype=np.float64)}
    with atomic_output(path) as tmp, open(tmp, "wb") as handle:  # a file object: np.savez adds no suffix
        np.savez(handle, config=arrays["config"], curve=arrays["curve"], candidates=arrays["candidates"],
                 fitness=arrays["fitness"], digest=np.array(_state_digest(arrays)))


def load_state(path: Path, config: EvolutionConfig) -> tuple[list, list, list]:
    """The curve, candidates and fitness of a state file, every member checked before it is used.

    Checked: the archive (see :mod:`colony.npz`: sizes bounded before anything is inflated),
    the digest, which must be there (a state without one, written before digests were kept or
    with it removed, is refused: its fitness could not be told from an edited one), the saved config (a table of
    settings equal to ``config`` but for the budget), and that every member has one row per
    generation, the shapes this config gives and finite values.
    """
    name = str(path)

    def fail(problem: str) -> ConfigError:
        return ConfigError(f"cannot resume from {name!r}: {problem}; start afresh with --force")

    def read(archive: Archive) -> dict[str, Any]:
        generations = archive.shape("candidates")[0] if archive.shape("candidates") else 0
        width = config.population + (config.optimizer is Optimizer.MUTATION)  # (1 + lambda) keeps the parent
        n_w = MLPController.chromosome_length(RobotSpec().num_sensors, config.hidden, 2, config.bias)
        text = archive.array("config", "U", ())
        arrays: dict[str, Any] = {"config": text}
        for key, shape in (("curve", (generations, len(CURVE_COLUMNS))), ("candidates", (generations, width, n_w)),
                           ("fitness", (generations, width))):
            arrays[key] = archive.array(key, "f", shape).astype(np.float64, copy=False)
        if not archive.has("digest"):
            raise fail("it has no digest (written by a colony older than the digest, or the digest was removed), so "
                       "damage to its fitness or candidates could not be found")
        if str(archive.array("digest", "U", ())) != _state_digest(arrays):
            raise fail("its members do not match its digest (the file was edited or damaged)")
        return arrays

    arrays = read_archive(path, fail, read, keys=_STATE_KEYS, optional=("digest",), kind="colony evolve state",
                          itemsize=4 * _MAX_STATE_CONFIG)
    try:
        saved = json.loads(str(arrays["config"]))
    except (ValueError, RecursionError) as err:
        raise fail(f"its config is not JSON ({err})") from None
    if not isinstance(saved, dict):
        raise fail(f"its config is a {type(saved).__name__}, not a table of settings")
    budget = {"generations", "max_seconds"}
    # A setting added since the file was written (the robot model) stands at its default there.
    default = EvolutionConfig().to_dict()
    differs = sorted(k for k in config.to_dict() if k not in budget and saved.get(k, default[k]) != config.to_dict()[k])
    if differs:
        raise ConfigError(f"cannot resume from {name!r}: it was run with other settings ({', '.join(differs)}); "
                          "resume with the same config, or start afresh with --force")
    for key in ("curve", "candidates", "fitness"):
        if not np.all(np.isfinite(arrays[key])):
            raise fail(f"{key} holds NaN or infinite values")
    curve = arrays["curve"]
    if not np.array_equal(curve[:, 0], np.arange(len(curve))) or np.any(curve[:, 1] < 0) \
            or np.any(np.diff(curve[:, 1]) < 0):
        raise fail("its curve does not count generations 0, 1, ... with seconds that never decrease")
    return list(curve), list(arrays["candidates"]), list(arrays["fitness"])
