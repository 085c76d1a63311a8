"""Robot models for the mock robots: named presets, model files, and per-robot choice and variation.

``--robot-model`` takes a preset name (:data:`PRESETS`) or a model file (TOML, as
``colony calibrate`` writes), or several joined by commas, given to the robots in turn; with a
spread each robot's continuous parameters are drawn around its model's from the seed (a
relative normal spread, the same draw for the same seed).
"""

from __future__ import annotations

import math
import os
import tomllib
from collections.abc import Mapping, Sequence
from dataclasses import fields
from pathlib import Path
from types import MappingProxyType
from typing import Any

import numpy as np

from colony import validate
from colony.errors import ConfigError
from colony.hardware.robot_physics import ModelArrays

__all__ = ["PRESETS", "PARAMETERS", "WHEEL_PARAMETERS", "model_arrays", "resolve_models", "read_model_file",
           "write_model_file", "describe"]

WHEEL_PARAMETERS = ("gain", "offset", "dead_band", "lag_s", "max_speed")
"""Parameters with a value per wheel (left, right)."""
PARAMETERS = tuple(f.name for f in fields(ModelArrays))
"""Every parameter of a model, in file order."""

_IDEAL: dict[str, Any] = {
    "gain": (1.0, 1.0), "offset": (0.0, 0.0), "dead_band": (0.0, 0.0), "lag_s": (0.0, 0.0),
    "max_speed": (2.0, 2.0), "latency": 0, "wheel_base": 0.5,
    "scale": 1.0, "exponent": 1.0, "bias": 0.0, "noise": 0.0, "dead_zone": 0.0, "ceiling": 5.0, "dropout": 0.0,
}

PRESETS = MappingProxyType({
    # The simulator's robot.
    "ideal": MappingProxyType(_IDEAL),
    # Tired motors: unequal gains and offsets, a dead band, a sluggish lag, two cycles of latency, slip in turns.
    "worn": MappingProxyType({**_IDEAL, "gain": (0.85, 0.95), "offset": (0.03, -0.02), "dead_band": (0.05, 0.08),
                              "lag_s": (0.12, 0.08), "latency": 2, "wheel_base": 0.58, "noise": 0.01}),
    # Infrared range sensors: a compressive curve, a dead zone near the sensor, a short ceiling, noise and dropouts.
    "ir-sensors": MappingProxyType({**_IDEAL, "gain": (0.95, 0.97), "lag_s": (0.05, 0.05), "latency": 1,
                                    "scale": 1.15, "exponent": 0.8, "bias": 0.05, "noise": 0.04, "dead_zone": 0.4,
                                    "ceiling": 3.0, "dropout": 0.02}),
})
"""The named robot models the mock robots run (latency in 50 Hz control cycles)."""

_MAX_FILE_BYTES = 1 << 16


def _check(params: Mapping[str, Any], where: str) -> dict[str, Any]:
    unknown = sorted(set(params) - set(PARAMETERS))
    if unknown:
        raise ConfigError(f"{where}: unknown parameter {unknown[0]!r}; the parameters are {', '.join(PARAMETERS)}")
    out = {**_IDEAL, **params}
    for name in WHEEL_PARAMETERS:
        value = out[name]
        pair = value if isinstance(value, (list, tuple)) else (value, value)
        if len(pair) != 2:
            raise ConfigError(f"{where}: {name} takes one number or [left, right], got {value!r}")
        out[name] = tuple(validate.real(v, f"{where}: {name}") for v in pair)
    for name in ("gain", "max_speed"):
        for v in out[name]:
            validate.real(v, f"{where}: {name}", above=0)
    for name in ("dead_band", "lag_s"):
        for v in out[name]:
            validate.real(v, f"{where}: {name}", low=0)
    out["latency"] = validate.integer(out["latency"], f"{where}: latency (cycles)", low=0, high=50)
    for name in ("wheel_base", "scale", "exponent", "ceiling"):
        out[name] = validate.real(out[name], f"{where}: {name}", above=0)
    for name in ("bias",):
        out[name] = validate.real(out[name], f"{where}: {name}")
    for name in ("noise", "dead_zone"):
        out[name] = validate.real(out[name], f"{where}: {name}", low=0)
    out["dropout"] = validate.real(out["dropout"], f"{where}: dropout", low=0, high=1)
    return out


def model_arrays(models: Sequence[Mapping[str, Any]]) -> ModelArrays:
    """One row per robot from per-robot parameter tables (missing parameters: the ideal robot's)."""
    checked = [_check(m, f"robot model {i}") for i, m in enumerate(models)]
    arrays = {}
    for name in PARAMETERS:
        dtype = np.int64 if name == "latency" else np.float64
        arrays[name] = np.array([m[name] for m in checked], dtype=dtype)
    return ModelArrays(**arrays)


def read_model_file(path: str | os.PathLike[str]) -> dict[str, Any]:
    """The parameters of a model file's ``[robot_model]`` table (pooled), checked."""
    name = os.fspath(path)
    text = validate.file_text(Path(name), f"robot model file {name!r}", limit=_MAX_FILE_BYTES)
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as err:
        raise ConfigError(f"robot model file {name!r} is not valid TOML: {err}") from None
    table = data.get("robot_model")
    if not isinstance(table, dict):
        raise ConfigError(f"robot model file {name!r} has no [robot_model] table; write one with colony calibrate")
    return _check(table, f"robot model file {name!r}")


def _toml_value(value: Any) -> str:
    if isinstance(value, (list, tuple)):
        return "[" + ", ".join(_toml_value(v) for v in value) + "]"
    if isinstance(value, (int, np.integer)) and not isinstance(value, bool):
        return str(int(value))
    number = float(value)
    return repr(number) if math.isfinite(number) else ("nan" if math.isnan(number) else ("inf" if number > 0 else "-inf"))


def _table(name: str, values: Mapping[str, Any]) -> list[str]:
    return [f"[{name}]", *(f"{key} = {_toml_value(v)}" for key, v in values.items()), ""]


def write_model_file(path: str | os.PathLike[str], params: Mapping[str, Any], uncertainty: Mapping[str, Any],
                     *, robots: Mapping[int, tuple[Mapping[str, Any], Mapping[str, Any]]] = MappingProxyType({}),
                     meta: Mapping[str, Any] = MappingProxyType({})) -> str:
    """The model file's text (also written to ``path``): the pooled model, its standard errors, and each
    robot's own fit (``[robot.N]`` and ``[robot.N.uncertainty]``)."""
    from colony.files import write_text

    lines = ["# colony robot model: parameters and their standard errors (colony calibrate)"]
    lines += [f"# {key}: {value}" for key, value in meta.items()]
    lines += ["", *_table("robot_model", {k: params[k] for k in PARAMETERS if k in params}),
              *_table("uncertainty", {k: uncertainty[k] for k in PARAMETERS if k in uncertainty})]
    for robot, (own, own_error) in robots.items():
        lines += _table(f"robot.{robot}", {k: own[k] for k in PARAMETERS if k in own})
        lines += _table(f"robot.{robot}.uncertainty", {k: own_error[k] for k in PARAMETERS if k in own_error})
    text = "\n".join(lines)
    write_text(path, text)
    return text


def _one(name: str) -> dict[str, Any]:
    if name in PRESETS:
        return dict(PRESETS[name])
    if Path(name).exists():
        return read_model_file(name)
    raise ConfigError(f"robot model {name!r} is neither a preset ({', '.join(PRESETS)}) nor a model file (.toml)")


def resolve_models(text: str, num_robots: int, *, seed: int = 0, spread: float = 0.0) -> ModelArrays:
    """``"worn"``, ``"worn,ideal"`` or ``"model.toml"`` for ``num_robots`` robots (a list goes round them in
    turn), each continuous parameter varied by a relative normal ``spread`` drawn from ``seed``."""
    spread = validate.real(spread, "robot model spread", low=0, high=0.5)
    names = [part.strip() for part in str(text).split(",") if part.strip()]
    if not names:
        raise ConfigError(f"--robot-model needs a preset ({', '.join(PRESETS)}) or a model file, got {text!r}")
    bases = [_one(name) for name in names]
    models = [dict(bases[i % len(bases)]) for i in range(num_robots)]
    if spread > 0:
        rng = np.random.default_rng(np.random.SeedSequence([seed, 27]))
        for model in models:
            for name in PARAMETERS:
                if name in ("latency", "max_speed", "ceiling", "dropout"):
                    continue
                value = np.asarray(model[name], dtype=np.float64)
                model[name] = tuple(value * (1 + spread * rng.standard_normal(value.shape))) if value.ndim else float(
                    value * (1 + spread * rng.standard_normal()))
    return model_arrays(models)


def describe(text: str, spread: float) -> str:
    """The models in a line: ``worn`` or ``worn, ideal (spread 5%)``."""
    names = ", ".join(part.strip() for part in str(text).split(",") if part.strip())
    return names + (f" (spread {spread:.0%})" if spread > 0 else "")
