"""How a real robot departs from the ideal one: its actuators, kinematics and sensors, as one frozen value.

A :class:`RobotModel` says what a wheel does with a speed command and what a range sensor
reports for a true distance; :class:`RobotModel.ideal` (the default everywhere) does nothing, so
every result of the ideal simulator stands bit for bit. The equations live in
:mod:`colony.sim.model_kernels`, which the simulator core, population evaluation and a
calibration fit all call.

Units: ``_wu`` world units (cells unless ``cell_size`` says otherwise), ``_wu_s`` world units per
second, ``_s`` seconds, ``_cycles`` control cycles (of ``period_s``, or without one the simulator
steps, ``RobotSpec.dt``, of whatever runs the model). A pair is ``(left, right)``.

Actuators, per wheel, in order: the command (clipped to ``RobotSpec.max_wheel_speed``) waits
``latency_cycles`` steps; a command smaller in size than ``dead_band_wu_s`` gives 0, any other
becomes ``gain * command + offset``, clipped to ``speed_limit_wu_s``; the wheel follows that
target with a first-order lag of time constant ``lag_s`` (exact for a command held over the
step: ``v += (1 - exp(-dt / lag_s)) * (target - v)``), starting at rest. Kinematics: the
wheels are ``wheel_base_wu`` apart in effect (larger than the geometric base when the robot slips
in turns). Sensors, per reading: a true distance at or beyond ``ceiling_wu`` (compared in
float32, as readings are kept) reads the spec's ``max_range`` (nothing seen), and so does a
reading lost to ``dropout_probability``; one nearer than ``dead_zone_wu`` reads as at the dead
zone; the reading is then the response curve (piecewise linear through ``response_distance_wu``
-> ``response_reading_wu``, flat beyond its ends; no table: the true distance), plus Gaussian
noise of ``noise_sd_wu``, clipped to ``[0, max_range]``.

Files are TOML (:meth:`RobotModelDistribution.save`, :meth:`RobotModelDistribution.load`):
tables ``[actuators]``, ``[kinematics]`` and ``[sensors]`` of the fields below, and
``[standard_error]`` with each fitted parameter's standard error (the same keys), from which
domain randomisation draws (:meth:`RobotModelDistribution.sample`); a top-level ``period_s``
says what the latency's cycles are (absent: the steps of whatever simulator runs the model).

One period: a model meets its simulator's step in :meth:`RobotModel.at_step`, which every loader
calls (the kernels' :class:`~colony.sim.model_kernels.ModelArrays`, so ``Swarm``, the envs,
population evaluation and the mock robots): a latency of ``period_s`` cycles is converted to
steps when one period is a whole multiple of the other (to a finer step exactly, to a coarser one
rounded to the nearest whole step) and refused otherwise, naming both periods.
"""

from __future__ import annotations

import dataclasses
import math
import os
import tomllib
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from colony import validate
from colony.errors import ConfigError

__all__ = [
    "RobotModel", "RobotModelDistribution", "PRESETS", "presets", "preset", "preset_distribution",
    "resolve_robot_model", "per_robot", "draw_models", "FORMAT", "VERSION", "MAX_LATENCY_CYCLES", "MAX_CURVE_POINTS",
    "GROUPS", "latency_at",
]

FORMAT = "colony.robot_model"
"""The ``format`` key of a robot model file."""
VERSION = 1
"""The ``version`` of the file format this module writes and reads."""
MAX_LATENCY_CYCLES = 64
"""Largest command-to-motion latency, cycles (6.4 s at the default 0.1 s step)."""
MAX_CURVE_POINTS = 64
"""Most points of a sensor response table."""
MAX_MODEL_BYTES = 1 << 20
"""Largest robot model file read."""

GROUPS: dict[str, tuple[str, ...]] = {
    "actuators": ("wheel_gain", "wheel_offset_wu_s", "dead_band_wu_s", "lag_s", "latency_cycles", "speed_limit_wu_s"),
    "kinematics": ("wheel_base_wu",),
    "sensors": ("response_distance_wu", "response_reading_wu", "noise_sd_wu", "dead_zone_wu", "ceiling_wu",
                "dropout_probability"),
}
"""The file's tables and the fields each holds."""
_PAIRS = ("wheel_gain", "wheel_offset_wu_s", "dead_band_wu_s", "lag_s", "speed_limit_wu_s")
_TABLES = ("response_distance_wu", "response_reading_wu")


def _pair(value: Any, name: str, **bounds: Any) -> tuple[float, float]:
    """``value`` as a (left, right) pair of numbers within ``bounds`` (one number stands for both wheels)."""
    if isinstance(value, (int, float, np.integer, np.floating)) and not isinstance(value, bool):
        value = (value, value)
    if isinstance(value, (str, bytes)) or not isinstance(value, (Sequence, np.ndarray)) or len(value) != 2:
        raise ConfigError(f"RobotModel.{name} = {value!r}: give two numbers (left, right) or one for both wheels")
    return (_number(value[0], f"RobotModel.{name}[0] (left)", **bounds),
            _number(value[1], f"RobotModel.{name}[1] (right)", **bounds))


def _number(value: Any, name: str, *, infinite: bool = False, **bounds: Any) -> float:
    """A float within ``bounds``; ``infinite`` also allows +inf (no limit)."""
    if infinite and not isinstance(value, (bool, str)) and isinstance(value, (int, float, np.number)) \
            and float(value) == math.inf:
        return math.inf
    try:
        return validate.real(value, name, **bounds)
    except ConfigError as err:
        if infinite:
            raise ConfigError(f"{err} (or inf for no limit)") from None
        raise


def _table(value: Any, name: str) -> tuple[float, ...]:
    if isinstance(value, (str, bytes)) or not isinstance(value, (Sequence, np.ndarray)):
        raise ConfigError(f"RobotModel.{name} = {value!r}: give a list of numbers (empty for no response table)")
    if len(value) > MAX_CURVE_POINTS:
        raise ConfigError(f"RobotModel.{name} has {len(value)} points; allowed are at most {MAX_CURVE_POINTS}")
    return tuple(validate.real(v, f"RobotModel.{name}[{i}]", low=0) for i, v in enumerate(value))


@dataclass(frozen=True, slots=True)
class RobotModel:
    """One robot's departures from the ideal differential-drive robot (see the module docstring for the equations).

    Attributes:
        wheel_gain: (left, right) factor from command to wheel speed, > 0.
        wheel_offset_wu_s: (left, right) speed added to a command outside the dead band, world units/s.
        dead_band_wu_s: (left, right) commands smaller in size than this give a still wheel, world units/s, >= 0.
        lag_s: (left, right) time constant of the wheel's first-order response, s, >= 0 (0: none).
        latency_cycles: steps between a command and the motion it causes, 0 to :data:`MAX_LATENCY_CYCLES`.
        speed_limit_wu_s: (left, right) largest wheel speed, world units/s, > 0 (inf: the spec's limit only).
        wheel_base_wu: effective distance between the wheels, world units, > 0; None: the spec's ``wheel_base``.
        response_distance_wu: true distances of the response table, world units, strictly increasing
            (empty: readings are the true distance).
        response_reading_wu: the reading at each of them, world units, monotone (rising or falling).
        noise_sd_wu: standard deviation of Gaussian noise on each reading, world units, >= 0.
        dead_zone_wu: true distances nearer than this read as at this distance, world units, >= 0.
        ceiling_wu: true distances at or beyond this read ``max_range`` (nothing seen), world units,
            > ``dead_zone_wu`` (inf: none).
        dropout_probability: chance that a reading is lost (reads ``max_range``), in [0, 1).
        period_s: the control period ``latency_cycles`` counts, s, > 0; None: the step of whatever simulator runs
            the model (see :meth:`at_step`).
        name: a label for reports (``"worn"``); not part of the physics.

    Raises:
        ConfigError: naming the field, the value and what is allowed.
    """

    wheel_gain: tuple[float, float] = (1.0, 1.0)
    wheel_offset_wu_s: tuple[float, float] = (0.0, 0.0)
    dead_band_wu_s: tuple[float, float] = (0.0, 0.0)
    lag_s: tuple[float, float] = (0.0, 0.0)
    latency_cycles: int = 0
    speed_limit_wu_s: tuple[float, float] = (math.inf, math.inf)
    wheel_base_wu: float | None = None
    response_distance_wu: tuple[float, ...] = ()
    response_reading_wu: tuple[float, ...] = ()
    noise_sd_wu: float = 0.0
    dead_zone_wu: float = 0.0
    ceiling_wu: float = math.inf
    dropout_probability: float = 0.0
    period_s: float | None = None
    name: str = field(default="", compare=False)

    def __post_init__(self) -> None:
        set_ = object.__setattr__
        set_(self, "wheel_gain", _pair(self.wheel_gain, "wheel_gain", above=0))
        set_(self, "wheel_offset_wu_s", _pair(self.wheel_offset_wu_s, "wheel_offset_wu_s"))
        set_(self, "dead_band_wu_s", _pair(self.dead_band_wu_s, "dead_band_wu_s", low=0))
        set_(self, "lag_s", _pair(self.lag_s, "lag_s", low=0))
        set_(self, "speed_limit_wu_s", _pair(self.speed_limit_wu_s, "speed_limit_wu_s", infinite=True, above=0))
        set_(self, "latency_cycles", validate.integer(self.latency_cycles, "RobotModel.latency_cycles", low=0,
                                                      high=MAX_LATENCY_CYCLES))
        if self.wheel_base_wu is not None:
            set_(self, "wheel_base_wu", validate.real(self.wheel_base_wu, "RobotModel.wheel_base_wu", above=0))
        distances = _table(self.response_distance_wu, "response_distance_wu")
        readings = _table(self.response_reading_wu, "response_reading_wu")
        if len(distances) != len(readings):
            raise ConfigError(f"RobotModel.response_distance_wu has {len(distances)} points and response_reading_wu "
                              f"{len(readings)}; give one reading per distance")
        if len(distances) == 1:
            raise ConfigError("RobotModel.response_distance_wu has one point; a response table needs at least two "
                              "(or none for readings equal to the true distance)")
        steps = np.diff(distances)
        if (steps <= 0).any():
            i = int(np.flatnonzero(steps <= 0)[0])
            raise ConfigError(f"RobotModel.response_distance_wu must rise strictly; point {i + 1} "
                              f"({distances[i + 1]:g}) does not exceed point {i} ({distances[i]:g})")
        rises = np.diff(readings)
        if (rises < 0).any() and (rises > 0).any():
            raise ConfigError(f"RobotModel.response_reading_wu = {list(readings)} rises and falls; a response curve "
                              "must be monotone (one reading per distance, rising or falling throughout)")
        set_(self, "response_distance_wu", distances)
        set_(self, "response_reading_wu", readings)
        set_(self, "noise_sd_wu", validate.real(self.noise_sd_wu, "RobotModel.noise_sd_wu", low=0))
        set_(self, "dead_zone_wu", validate.real(self.dead_zone_wu, "RobotModel.dead_zone_wu", low=0))
        set_(self, "ceiling_wu", _number(self.ceiling_wu, "RobotModel.ceiling_wu", infinite=True,
                                         above=self.dead_zone_wu))
        set_(self, "dropout_probability", validate.real(self.dropout_probability, "RobotModel.dropout_probability",
                                                        low=0, below=1))
        if self.period_s is not None:
            set_(self, "period_s", validate.real(self.period_s, "RobotModel.period_s", above=0))
        if not isinstance(self.name, str):
            raise ConfigError(f"RobotModel.name = {self.name!r}: give a string")

    @classmethod
    def ideal(cls) -> RobotModel:
        """The ideal robot: wheels do as told at once, sensors read the true distance. Every default."""
        return cls(name="ideal")

    @property
    def is_ideal(self) -> bool:
        """True when the model changes nothing (the simulator then runs its ideal kernels); its period aside."""
        return self == _IDEAL or (self.period_s is not None and dataclasses.replace(self, period_s=None) == _IDEAL)

    @property
    def is_random(self) -> bool:
        """True when readings draw random numbers (noise or dropout)."""
        return self.noise_sd_wu > 0 or self.dropout_probability > 0

    def at_step(self, step_s: float) -> RobotModel:
        """This model in a simulator stepping ``step_s``: its latency counted in those steps (see the module
        docstring); itself when it states no period or ``step_s`` is it.

        Raises:
            ConfigError: neither period is a whole multiple of the other (naming both, and what to do), or the
                latency in the finer steps exceeds :data:`MAX_LATENCY_CYCLES`.
        """
        step = validate.real(step_s, "step_s", above=0)
        if self.period_s is None or math.isclose(self.period_s, step, rel_tol=_SAME_PERIOD):
            return self
        where = f"robot model {self.name!r}" if self.name else "the robot model"
        latency = latency_at(self.latency_cycles, self.period_s, step, where=where)
        return dataclasses.replace(self, latency_cycles=latency, period_s=step)

    def replace(self, **changes: Any) -> RobotModel:
        """A copy with ``changes`` applied and validated."""
        return dataclasses.replace(self, **changes)

    def to_dict(self) -> dict[str, dict[str, Any]]:
        """The model as the file's tables (``[actuators]``, ``[kinematics]``, ``[sensors]``) of plain values."""
        out: dict[str, dict[str, Any]] = {}
        for group, names in GROUPS.items():
            table = {}
            for name in names:
                value = getattr(self, name)
                if value is None:  # TOML has no null: an absent key is the default
                    continue
                table[name] = list(value) if isinstance(value, tuple) else value
            out[group] = table
        return out

    @classmethod
    def from_dict(cls, tables: Mapping[str, Any], *, where: str = "robot model", name: str = "") -> RobotModel:
        """A model from the file's tables; an unknown table or key is refused, naming it."""
        return cls(**_fields(tables, where), name=name)

    def save(self, path: str | os.PathLike[str]) -> None:
        """Write the model as TOML with no uncertainty (every standard error 0)."""
        RobotModelDistribution(self).save(path)

    @classmethod
    def load(cls, path: str | os.PathLike[str]) -> RobotModel:
        """The model of a TOML file (its uncertainty aside: :meth:`RobotModelDistribution.load` keeps it)."""
        return RobotModelDistribution.load(path).mean

    def sample(self, rng: np.random.Generator, standard_error: Mapping[str, Any]) -> RobotModel:
        """A model drawn about this one with ``standard_error`` per field (see :class:`RobotModelDistribution`)."""
        return RobotModelDistribution(self, standard_error).sample(rng)


_IDEAL = RobotModel()
_SAME_PERIOD = 1e-6
"""Relative tolerance within which two periods are one (0.1 / 0.02 is 5.000000000000001)."""


def _whole(ratio: float) -> int:
    """``ratio`` as a whole number >= 1, or 0 when it is not one."""
    k = round(ratio)
    return int(k) if k >= 1 and math.isclose(ratio, k, rel_tol=_SAME_PERIOD) else 0


def latency_at(cycles: int, period_s: float, step_s: float, *, where: str = "the robot model") -> int:
    """A latency of ``cycles`` periods of ``period_s`` in steps of ``step_s``: times k for a step k times finer,
    divided by k and rounded to the nearest whole step (half to even) for one k times coarser.

    Raises:
        ConfigError: neither period is a whole multiple of the other, or the result exceeds
            :data:`MAX_LATENCY_CYCLES`; the message names both periods and what to do.
    """
    coarser, finer = _whole(step_s / period_s), _whole(period_s / step_s)
    if coarser:
        return int(round(cycles / coarser))
    if finer:
        if cycles * finer > MAX_LATENCY_CYCLES:
            raise ConfigError(f"{where}: its latency of {cycles} cycles of {period_s:g} s is {cycles * finer} steps "
                              f"of {step_s:g} s, beyond the {MAX_LATENCY_CYCLES} a model holds; run the simulator "
                              "at a coarser step")
        return cycles * finer
    raise ConfigError(f"{where}: its latency counts cycles of {period_s:g} s, but it runs in steps of {step_s:g} s, "
                      f"and neither is a whole multiple of the other; run the simulator at a step that is (e.g. "
                      f"{period_s:g} s or {period_s * max(2, round(step_s / period_s)):g} s), or write the model "
                      "at this step (colony calibrate --step-s)")


_KNOWN = tuple(name for names in GROUPS.values() for name in names)


def _fields(tables: Mapping[str, Any], where: str) -> dict[str, Any]:
    """The fields of ``[actuators]``, ``[kinematics]`` and ``[sensors]`` tables, every key checked."""
    if not isinstance(tables, Mapping):
        raise ConfigError(f"{where}: give tables {', '.join(GROUPS)}")
    values: dict[str, Any] = {}
    for group, table in tables.items():
        if group not in GROUPS:
            raise ConfigError(f"{where}: unknown table [{group}]; known tables are "
                              f"{', '.join('[' + g + ']' for g in GROUPS)}")
        if not isinstance(table, Mapping):
            raise ConfigError(f"{where}: [{group}] must be a table of {', '.join(GROUPS[group])}")
        for key, value in table.items():
            if key not in GROUPS[group]:
                raise ConfigError(f"{where}: unknown key {key!r} in [{group}]; known keys are "
                                  f"{', '.join(GROUPS[group])}")
            values[key] = value
    return values


@dataclass(frozen=True, slots=True)
class RobotModelDistribution:
    """A robot model and each parameter's standard error: what a calibration gives, what randomisation draws from.

    Attributes:
        mean: the fitted (or chosen) model.
        standard_error: field name -> standard error, in the field's units and shape (a pair for a
            pair, one per point for a response table); an absent field is exact.

    :meth:`sample` draws each uncertain parameter from a normal distribution about the mean, then
    keeps it in its allowed range (gains, limits and bases above a small floor, a probability
    below 1, latency rounded to whole cycles, a response curve kept monotone as the mean's).
    """

    mean: RobotModel = field(default_factory=RobotModel.ideal)
    standard_error: Mapping[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        if not isinstance(self.mean, RobotModel):
            raise ConfigError(f"mean = {self.mean!r}: give a RobotModel")
        checked: dict[str, Any] = {}
        for name, value in dict(self.standard_error).items():
            if name not in _KNOWN:
                raise ConfigError(f"standard_error: unknown parameter {name!r}; known are {', '.join(_KNOWN)}")
            where = f"standard_error.{name}"
            if name in _PAIRS:
                checked[name] = _pair(value, name, low=0)
            elif name in _TABLES:
                table = _table(value, name)
                if len(table) != len(getattr(self.mean, name)):
                    raise ConfigError(f"{where} has {len(table)} values for {len(getattr(self.mean, name))} points; "
                                      "give one per point")
                checked[name] = table
            else:
                checked[name] = validate.real(value, where, low=0)
        object.__setattr__(self, "standard_error", checked)

    @property
    def is_exact(self) -> bool:
        """True when no parameter is uncertain (every draw is the mean)."""
        return all(not np.any(np.asarray(v, dtype=float)) for v in self.standard_error.values())

    def sample(self, rng: np.random.Generator) -> RobotModel:
        """One model drawn from ``rng``; the same generator state gives the same model."""
        if self.is_exact:
            return self.mean
        changes: dict[str, Any] = {}
        for name in _KNOWN:  # a fixed order, so a seed gives the same draws whatever the mapping's order
            if name not in self.standard_error:
                continue
            sd = np.asarray(self.standard_error[name], dtype=np.float64)
            if not sd.any():
                continue
            mean = getattr(self.mean, name)
            if mean is None:  # wheel_base_wu None: the spec's base is not known here, so it is exact
                continue
            drawn = rng.normal(np.asarray(mean, dtype=np.float64), sd)
            changes[name] = _keep_valid(name, drawn, self.mean)
        dead_zone = changes.get("dead_zone_wu", self.mean.dead_zone_wu)
        if changes.get("ceiling_wu", self.mean.ceiling_wu) <= dead_zone:  # the ceiling stays beyond the dead zone
            changes["ceiling_wu"] = dead_zone * 1.01 + 1e-6
        return self.mean.replace(**changes)

    def at_step(self, step_s: float) -> RobotModelDistribution:
        """The distribution in a simulator stepping ``step_s`` (:meth:`RobotModel.at_step`; a latency's standard
        error scaled alike)."""
        mean = self.mean.at_step(step_s)
        if mean is self.mean:
            return self
        errors = dict(self.standard_error)
        if "latency_cycles" in errors:
            errors["latency_cycles"] = errors["latency_cycles"] * self.mean.period_s / mean.period_s
        return RobotModelDistribution(mean, errors)

    def samples(self, rng: np.random.Generator, count: int) -> tuple[RobotModel, ...]:
        """``count`` models drawn in turn from ``rng``."""
        return tuple(self.sample(rng) for _ in range(validate.integer(count, "count", low=0)))

    def to_toml(self) -> str:
        """The distribution as the text of a robot model file."""
        import tomli_w

        document: dict[str, Any] = {"format": FORMAT, "version": VERSION}
        if self.mean.name:
            document["name"] = self.mean.name
        if self.mean.period_s is not None:
            document["period_s"] = self.mean.period_s
        document.update(self.mean.to_dict())
        document["standard_error"] = {k: list(v) if isinstance(v, tuple) else v for k, v in self.standard_error.items()}
        return tomli_w.dumps(document)

    @classmethod
    def from_toml(cls, text: str, *, where: str = "robot model") -> RobotModelDistribution:
        """A distribution from a robot model file's text; every key is checked, the message names the bad one."""
        try:
            data = tomllib.loads(text)
        except tomllib.TOMLDecodeError as err:
            raise ConfigError(f"{where} is not valid TOML: {err}") from None
        except RecursionError:
            raise ConfigError(f"{where} nests too deeply to be a robot model") from None
        if data.get("format") != FORMAT:
            raise ConfigError(f"{where}: format = {data.get('format')!r}; a robot model file says format = {FORMAT!r}")
        if data.get("version") != VERSION:
            raise ConfigError(f"{where}: version = {data.get('version')!r}; this colony reads version {VERSION}")
        name = data.get("name", "")
        if not isinstance(name, str):
            raise ConfigError(f"{where}: name = {name!r}: give a string")
        errors = data.get("standard_error", {})
        if not isinstance(errors, Mapping):
            raise ConfigError(f"{where}: [standard_error] must be a table of parameter = standard error")
        period = data.get("period_s")
        if period is not None and (isinstance(period, bool) or not isinstance(period, (int, float))
                                   or not math.isfinite(period) or period <= 0):
            raise ConfigError(f"{where}: period_s = {period!r}: give the control period the latency counts, in "
                              "seconds (> 0), or leave it out for the simulator's step")
        tables = {k: v for k, v in data.items()
                  if k not in ("format", "version", "name", "period_s", "standard_error")}
        try:
            mean = RobotModel.from_dict(tables, where=where, name=name)
            if period is not None:
                mean = mean.replace(period_s=float(period))
            return cls(mean, errors)
        except ConfigError as err:
            message = str(err)
            raise ConfigError(message if message.startswith(where) else f"{where}: {message}") from None

    def save(self, path: str | os.PathLike[str]) -> None:
        """Write the distribution as a robot model TOML file (atomically)."""
        from colony.files import write_text

        write_text(Path(path), self.to_toml())

    @classmethod
    def load(cls, path: str | os.PathLike[str]) -> RobotModelDistribution:
        """Read a robot model TOML file.

        Raises:
            ConfigError: the file is missing, unreadable, too large, not TOML, or holds a bad table, key or value.
        """
        where = f"robot model {str(path)!r}"
        text = validate.file_text(path, where, limit=MAX_MODEL_BYTES, kind="a robot model")
        return cls.from_toml(text, where=where)


_FLOOR = 1e-3


def _keep_valid(name: str, drawn: np.ndarray, mean: RobotModel) -> Any:
    """A drawn value kept within its field's allowed range."""
    if name == "latency_cycles":
        return int(min(max(round(float(drawn)), 0), MAX_LATENCY_CYCLES))
    if name == "dropout_probability":
        return float(min(max(float(drawn), 0.0), 0.99))
    if name in ("wheel_gain", "speed_limit_wu_s"):
        return tuple(float(v) for v in np.maximum(drawn, _FLOOR))
    if name == "wheel_base_wu":
        return float(max(float(drawn), _FLOOR))
    if name in ("dead_band_wu_s", "lag_s"):
        return tuple(float(v) for v in np.maximum(drawn, 0.0))
    if name == "wheel_offset_wu_s":
        return tuple(float(v) for v in drawn)
    if name == "response_distance_wu":
        values = np.maximum(drawn, 0.0)
        # Strictly rising, as the mean's: each point at least a little beyond the one before.
        for i in range(1, len(values)):
            values[i] = max(values[i], values[i - 1] + 1e-6)
        return tuple(float(v) for v in values)
    if name == "response_reading_wu":
        values = np.maximum(drawn, 0.0)
        rising = len(mean.response_reading_wu) < 2 or mean.response_reading_wu[-1] >= mean.response_reading_wu[0]
        values = np.maximum.accumulate(values) if rising else np.minimum.accumulate(values)
        return tuple(float(v) for v in values)
    return float(max(float(drawn), 0.0))  # noise_sd_wu, dead_zone_wu, ceiling_wu


def _preset_table() -> dict[str, RobotModelDistribution]:
    # An IR range sensor: reads long near its dead zone and saturates short of its ceiling, noisily.
    ir = RobotModel(
        response_distance_wu=(0.0, 0.5, 1.0, 2.0, 3.0, 5.0),
        response_reading_wu=(0.0, 0.6, 1.15, 2.1, 2.8, 3.5),
        noise_sd_wu=0.08, dead_zone_wu=0.2, ceiling_wu=3.5, dropout_probability=0.02, name="ir-sensors",
    )
    worn = RobotModel(
        wheel_gain=(0.92, 0.8), wheel_offset_wu_s=(0.0, -0.03), dead_band_wu_s=(0.1, 0.15), lag_s=(0.25, 0.3),
        latency_cycles=1, speed_limit_wu_s=(1.8, 1.6), wheel_base_wu=0.6, noise_sd_wu=0.03, name="worn",
    )
    return {
        "ideal": RobotModelDistribution(RobotModel.ideal()),
        "worn": RobotModelDistribution(worn, {
            "wheel_gain": (0.03, 0.03), "wheel_offset_wu_s": (0.01, 0.01), "dead_band_wu_s": (0.02, 0.02),
            "lag_s": (0.05, 0.05), "speed_limit_wu_s": (0.1, 0.1), "wheel_base_wu": 0.03, "noise_sd_wu": 0.01,
        }),
        "ir-sensors": RobotModelDistribution(ir, {
            "response_reading_wu": (0.0, 0.05, 0.05, 0.08, 0.1, 0.1), "noise_sd_wu": 0.02, "dead_zone_wu": 0.03,
            "ceiling_wu": 0.2, "dropout_probability": 0.01,
        }),
    }


PRESETS: Mapping[str, RobotModelDistribution] = _preset_table()
"""The named presets: ``ideal``, ``worn`` (uneven, laggy, slipping wheels, one cycle late) and
``ir-sensors`` (ideal wheels; nonlinear, noisy IR range sensors with a dead zone, a ceiling and dropouts),
each with standard errors for domain randomisation."""


def presets() -> tuple[str, ...]:
    """The names of the presets."""
    return tuple(PRESETS)


def preset_distribution(name: str) -> RobotModelDistribution:
    """The preset ``name`` with its standard errors."""
    return PRESETS[validate.choice(name, "robot model preset", tuple(PRESETS))]


def preset(name: str) -> RobotModel:
    """The preset model ``name`` (one of :func:`presets`)."""
    return preset_distribution(name).mean


def resolve_robot_model(value: Any, *, name: str = "robot_model") -> RobotModelDistribution:
    """A preset name, a TOML path, a :class:`RobotModel` or a distribution -> a :class:`RobotModelDistribution`.

    None is the ideal robot. A name that is neither a preset nor an existing file is refused,
    naming the presets.
    """
    if value is None:
        return PRESETS["ideal"]
    if isinstance(value, RobotModelDistribution):
        return value
    if isinstance(value, RobotModel):
        return RobotModelDistribution(value)
    if isinstance(value, (str, os.PathLike)):
        text = os.fspath(value)
        if text in PRESETS:
            return PRESETS[text]
        if Path(text).suffix.lower() == ".toml" or Path(text).exists():
            return RobotModelDistribution.load(text)
        raise ConfigError(f"{name} = {text!r}: give a preset ({', '.join(PRESETS)}) or the path of a robot model "
                          "TOML file")
    raise ConfigError(f"{name} = {value!r}: give a preset name ({', '.join(PRESETS)}), a robot model TOML path or a "
                      "colony.sim.robot_model.RobotModel")


def per_robot(value: Any, count: int, *, name: str = "robot_model",
              step_s: float | None = None) -> tuple[RobotModelDistribution, ...]:
    """Each of ``count`` robots' model distribution: one value (see :func:`resolve_robot_model`) for all, or a
    list or tuple of ``count`` such values (robot order). With ``step_s``, a model whose period does not convert
    to that step (:meth:`RobotModel.at_step`) is refused now rather than at the first episode."""
    if isinstance(value, (list, tuple)):
        if len(value) != count:
            raise ConfigError(f"{name} lists {len(value)} robot models for {count} robots; give one, or one per robot")
        out = tuple(resolve_robot_model(v, name=f"{name}[{i}]") for i, v in enumerate(value))
    else:
        out = (resolve_robot_model(value, name=name),) * count
    if step_s is not None:
        for distribution in {id(d): d for d in out}.values():
            distribution.mean.at_step(step_s)
    return out


def draw_models(distributions: Sequence[RobotModelDistribution], rng: np.random.Generator,
                randomise: bool) -> tuple[RobotModel, ...] | None:
    """The models an episode runs: each robot's mean, or with ``randomise`` a draw from ``rng`` per robot.

    None when every robot is ideal (the simulator's ideal kernels run); nothing is drawn from
    ``rng`` unless some distribution is uncertain and ``randomise`` is set.
    """
    if randomise:
        models = tuple(d.sample(rng) for d in distributions)
    else:
        models = tuple(d.mean for d in distributions)
    return None if all(m.is_ideal for m in models) else models
