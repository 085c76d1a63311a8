"""Every setting a study's results depend on, as one frozen, validated :class:`StudyConfig`.

Defaults follow the paper where it is explicit (Sections III-V): 10 robots, 3 repetitions,
a training set of 50 steps in Maze World, 1000/1000/100 test steps, no bias term (eq. 3),
one mutation after each example, BaseMutateProb = 1 / n_weights, HB = 1, mutations of 1-5%
of the initial weight magnitude. Where the paper is silent the project's documented choice
is used (hidden units, world size, rule threshold, the trial budget, the equivalence margin).

A config is read from TOML (:func:`load_toml`); every key is checked, an unknown key is
refused, and a bad value raises :class:`~colony.errors.ConfigError` naming the key, the value
and the allowed range. A mutation size outside the paper's 1-5% is allowed with a warning.
"""

from __future__ import annotations

import dataclasses
import enum
import hashlib
import json
import math
import tomllib
import warnings
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from colony import validate
from colony.errors import ConfigError
from colony.learning.training import PAPER_MUTATION_RANGE, Acceptance
from colony.sim.worldgen import MIN_WORLD_SIZE, WorldName

__all__ = [
    "Layouts",
    "StudyConfig",
    "parse_seeds",
    "format_seeds",
    "load_toml",
    "config_from_mapping",
    "PAPER_MUTATION_RANGE",
    "PAPER_SETTINGS",
    "READINGS",
    "departures",
    "MAX_SEEDS",
    "MAX_CONFIG_BYTES",
    "choices",
]



class Layouts(enum.StrEnum):
    """Where a replicate's controllers are tested."""

    TRAINING = "training"
    """In the layouts the training set was recorded in (the paper)."""
    UNSEEN = "unseen"
    """In layouts of the same kinds that the recording never saw."""


MAX_SEEDS = 100_000
"""Most seeds one config may hold: each is a replicate that runs for seconds to minutes."""


def parse_seeds(text: str | int | list[int] | tuple[int, ...]) -> tuple[int, ...]:
    """``"0-9"``, ``"3,5,20-29"``, an int or a list of ints -> a sorted tuple of distinct seeds in [0, 2**64).

    A range is counted before it is listed: more than :data:`MAX_SEEDS` seeds are refused.
    """
    return validate.id_list(text, "seeds", low=0, high=2**64 - 1, merge=True, example="'0-9' or '3,5,20-29'",
                            most=MAX_SEEDS)


def format_seeds(seeds: tuple[int, ...]) -> str:
    """The compact text form of seeds: ``(0, 1, 2, 5)`` -> ``"0-2,5"``."""
    parts, start = [], None
    for i, s in enumerate(seeds):
        if start is None:
            start = s
        if i + 1 == len(seeds) or seeds[i + 1] != s + 1:
            parts.append(str(start) if start == s else f"{start}-{s}")
            start = None
    return ",".join(parts)


@dataclass(frozen=True, slots=True)
class StudyConfig:
    """The settings of one variant of the study (all seeds share them).

    Attributes:
        seeds: root seeds; each seed is one independent replicate (worlds, recording, training, test).
        robots: robots per simulation (paper: 10).
        repetitions: simulations per world and controller, each from new poses (paper: 3).
        world_size: side of each generated world, cells.
        train_world: the world the training set is recorded in (paper: maze).
        train_steps: steps recorded for the training set (paper: 50).
        min_corner_escapes: coverage rule: keep recording past ``train_steps`` until at least this
            many examples have the rule controller's Rule 2 firing (0: the paper's fixed 50 steps).
        max_record_steps: the coverage rule's cap on recorded steps.
        test_layouts: ``"training"``: test in the layout the training set was recorded in (the paper);
            ``"unseen"``: every test world is a layout the recording never saw.
        steps_maze, steps_aggregate, steps_empty: test steps per world (paper: 1000, 1000, 100).
        sensor_noise: standard deviation of Gaussian noise on each range reading, cells.
        actuator_noise: standard deviation of Gaussian noise added to each wheel speed, cells/s.
        interact: robots block and sense each other (paper: no); each controller and repetition
            then runs in its own swarm.
        controllers: controllers compared: ``rule``, ``random`` and learned ones, by their names in
            the registry (:mod:`colony.study.controllers`, checked when a study starts).
        rule_threshold: Rule 2 fires when the summed readings fall below this, cells.
        hidden: hidden units of the network (paper: not stated).
        bias: bias terms in the network (paper, eq. 3: none).
        acceptance: ``"example"``: a mutation made after an example is kept if it lowers that
            example's error (eq. 5 per example, Section III); ``"dataset"``: if it lowers the whole set's.
        trials: training budget, trials (one mutation each).
        mutation_fraction: mean mutation magnitude / mean initial weight magnitude (paper: 1-5%).
        hb: HB of eq. 6 (paper: close to 1).
        base_mutate_prob: BaseMutateProb of eq. 6; ``None`` (a key left out of the TOML) means the
            paper's 1 / n_weights. 0 is refused: the draw of "one or more" mutated weights would never end.
        init_scale: initial weights uniform in [-init_scale, init_scale].
        random_spread: the random controller's wheel-speed standard deviation, as a multiple of
            the rule controller's (the paper states the mean only; 1 is the project's choice).
        margin: "performs as well as" means no worse than this fraction below the rule
            controller (non-inferiority: A / B above 1 - margin).
        alpha: significance level of every test; intervals are at 1 - alpha.
        resamples: random sign patterns per test beyond 16 seeds (fewer seeds: every pattern).
        adjust: Holm-adjust the p-values of each family of claims (the paper's; the comparisons).
        power: estimate every claim's power and the seeds it needs for 80% (without it, only
            the claims that are not significant get the estimate).
    """

    seeds: tuple[int, ...] = tuple(range(10))
    robots: int = 10
    repetitions: int = 3
    world_size: int = 40
    train_world: WorldName = WorldName.MAZE
    train_steps: int = 50
    min_corner_escapes: int = 0
    max_record_steps: int = 1000
    test_layouts: Layouts = Layouts.TRAINING
    steps_maze: int = 1000
    steps_aggregate: int = 1000
    steps_empty: int = 100
    sensor_noise: float = 0.0
    actuator_noise: float = 0.0
    interact: bool = False
    controllers: tuple[str, ...] = ("rule", "random", "neural")
    rule_threshold: float = 10.0
    hidden: int = 10
    bias: bool = False
    acceptance: Acceptance = Acceptance.EXAMPLE
    trials: int = 1_000_000
    mutation_fraction: float = 0.03
    hb: float = 1.0
    base_mutate_prob: float | None = None
    init_scale: float = 0.1
    random_spread: float = 1.0
    margin: float = 0.25
    alpha: float = 0.05
    resamples: int = 9999
    adjust: bool = True
    power: bool = False
    _warnings: tuple[str, ...] = field(default=(), repr=False, compare=False)

    def __post_init__(self) -> None:
        set_ = object.__setattr__
        set_(self, "seeds", parse_seeds(self.seeds))
        if isinstance(self.controllers, str) or not isinstance(self.controllers, (list, tuple)) \
                or not all(isinstance(name, str) for name in self.controllers):
            raise ConfigError(f"controllers = {self.controllers!r}: give a list of names, e.g. ['rule', 'random', 'neural']")
        set_(self, "controllers", tuple(self.controllers))
        for name, (kind, lo, hi) in _RANGES.items():
            set_(self, name, _check(name, getattr(self, name), kind, lo, hi))
        set_(self, "train_world", validate.choice(self.train_world, "train_world", WorldName))
        set_(self, "test_layouts", validate.choice(self.test_layouts, "test_layouts", Layouts))
        set_(self, "acceptance", validate.choice(self.acceptance, "acceptance", Acceptance))
        # Only the names' form here: whether each is registered is checked when a study starts
        # (colony.study.controllers.check), so that building a config loads no registry or plug-in.
        if not self.controllers or len(set(self.controllers)) != len(self.controllers):
            raise ConfigError(f"controllers = {list(self.controllers)!r}: give distinct names, e.g. "
                              "['rule', 'random', 'neural']")
        if "rule" not in self.controllers:
            raise ConfigError(f"controllers = {list(self.controllers)!r}: 'rule' is needed (it is recorded and compared against)")
        if self.max_record_steps < self.train_steps:
            raise ConfigError(
                f"max_record_steps = {self.max_record_steps} is below train_steps = {self.train_steps}; "
                "allowed: max_record_steps >= train_steps"
            )
        lo, hi = PAPER_MUTATION_RANGE
        notes = []
        if not lo <= self.mutation_fraction <= hi:
            notes.append(
                f"mutation_fraction = {self.mutation_fraction:g} lies outside the paper's 1-5% "
                f"({lo:g} to {hi:g}) of the initial weight magnitude"
            )
            warnings.warn(notes[-1], stacklevel=3)
        object.__setattr__(self, "_warnings", tuple(notes))

    @property
    def steps(self) -> dict[str, int]:
        """Test steps per world."""
        return {"maze": self.steps_maze, "aggregate": self.steps_aggregate, "empty": self.steps_empty}

    @property
    def notes(self) -> tuple[str, ...]:
        """Warnings about settings outside the paper's stated ranges."""
        return self._warnings

    def settings(self, *, with_seeds: bool = True) -> dict[str, Any]:
        """Every setting as plain JSON values (the ``settings`` of results.json)."""
        out = {f.name: getattr(self, f.name) for f in dataclasses.fields(self) if not f.name.startswith("_")}
        out["controllers"] = list(self.controllers)
        out["seeds"] = list(self.seeds)
        if not with_seeds:
            del out["seeds"]
        return out

    def key(self) -> str:
        """A digest of every setting a task's result depends on (seeds and statistics excluded)."""
        task = {k: v for k, v in self.settings(with_seeds=False).items() if k not in _STATISTICS}
        return hashlib.sha256(json.dumps(task, sort_keys=True).encode()).hexdigest()[:16]

    def replace(self, **changes: Any) -> StudyConfig:
        """A copy with ``changes`` applied and validated."""
        return config_from_mapping({**self.settings(), **changes}, where="override")


PAPER_SETTINGS: dict[str, tuple[Any, str]] = {
    "robots": (10, "ten robot agents in every case (Sec. V)"),
    "repetitions": (3, "three simulations per environment (Sec. V)"),
    "train_world": ("maze", "training set derived in Maze World (Sec. IV)"),
    "train_steps": (50, "training set from 50 time steps (Sec. IV)"),
    "min_corner_escapes": (0, "a fixed 50-step recording (Sec. IV)"),
    "test_layouts": ("training", "controllers used in the environments the data came from (Sec. I)"),
    "steps_maze": (1000, "1000 time steps in Maze World (Sec. V)"),
    "steps_aggregate": (1000, "1000 time steps in Aggregate World (Sec. V)"),
    "steps_empty": (100, "100 time steps in Empty World (Sec. V)"),
    "sensor_noise": (0.0, "exact range readings (Sec. II)"),
    "actuator_noise": (0.0, "exact wheel motion (Sec. II)"),
    "interact": (False, "the robot agents do not interact (Sec. V)"),
    "bias": (False, "no bias term in eq. 3"),
    "acceptance": ("example", "mutation after each example, kept if it reduces error for that example (Sec. III)"),
    "base_mutate_prob": (None, "BaseMutateProb = one mutation out of all weights on average (Sec. III)"),
}
"""Settings the paper states explicitly: value and where. A config that departs from one says so."""

READINGS: dict[str, dict[Any, str]] = {
    "repetitions": {
        3: "'three simulations ... using ten robot agents' (Sec. V) read as three per controller and world, "
           "each from new poses shared by the controllers",
        1: "'three simulations ... using ten robot agents' (Sec. V) read as one per controller, three in all",
    },
}
"""Settings whose statement in the paper reads two ways: each reading's value and what it takes the words to mean."""


def departures(config: StudyConfig) -> list[str]:
    """The settings of ``config`` that differ from an explicit statement of the paper, in words."""
    out = []
    for name, (value, where) in PAPER_SETTINGS.items():
        if getattr(config, name) != value and getattr(config, name) not in READINGS.get(name, {}):
            out.append(f"{name} = {getattr(config, name)!r} (paper: {value!r}, {where})")
    if not 0.5 <= config.hb <= 2.0:
        out.append(f"hb = {config.hb!r} (paper: close to unity, Sec. III)")
    lo, hi = PAPER_MUTATION_RANGE
    if not lo <= config.mutation_fraction <= hi:
        out.append(f"mutation_fraction = {config.mutation_fraction!r} (paper: {lo:g} to {hi:g}, Sec. III)")
    return out


def choices(config: StudyConfig) -> list[str]:
    """How ``config`` reads the paper where it reads two ways, and what it chose where the paper is silent."""
    out = [f"{name} = {getattr(config, name)!r}: {readings[getattr(config, name)]}"
           for name, readings in READINGS.items() if getattr(config, name) in readings]
    out += [
        f"random controller: each wheel's speed drawn afresh every step from N(mean, {config.random_spread:g} x "
        "the rule controller's standard deviation) (the paper states the mean only)",
        f"hidden = {config.hidden} units, {config.world_size} x {config.world_size} cell worlds, Rule 2 threshold "
        f"{config.rule_threshold:g} cells, {config.trials:,} trials per network (the paper states none)",
        f"'as well as' = non-inferiority within {config.margin:.0%}; stuck = not leaving a cell for 100 steps",
    ]
    return out


_STATISTICS = ("margin", "alpha", "resamples", "adjust", "power")
_INF = math.inf
_RANGES: dict[str, tuple[str, float, float]] = {
    "robots": ("int", 1, 10_000),
    "repetitions": ("int", 1, 1_000),
    "world_size": ("int", MIN_WORLD_SIZE, 1_000),
    "train_steps": ("int", 1, 1_000_000),
    "min_corner_escapes": ("int", 0, 1_000_000),
    "max_record_steps": ("int", 1, 1_000_000),
    "steps_maze": ("int", 1, 1_000_000),
    "steps_aggregate": ("int", 1, 1_000_000),
    "steps_empty": ("int", 1, 1_000_000),
    "sensor_noise": ("float", 0.0, 5.0),
    "actuator_noise": ("float", 0.0, 2.0),
    "interact": ("bool", 0, 0),
    "rule_threshold": ("float", 0.0, 35.0),
    "hidden": ("int", 1, 1_000),
    "bias": ("bool", 0, 0),
    "trials": ("int", 1, 1_000_000_000),
    "mutation_fraction": ("float", 1e-6, 1.0),
    "hb": ("float", 0.0, 100.0),
    "base_mutate_prob": ("prob", 1e-4, 1.0),
    "init_scale": ("float", 1e-6, 100.0),
    "random_spread": ("float", 0.0, 10.0),
    "margin": ("float", 0.01, 0.99),
    "alpha": ("float", 1e-6, 0.5),
    "resamples": ("int", 99, 1_000_000),
    "adjust": ("bool", 0, 0),
    "power": ("bool", 0, 0),
}
"""Allowed values per key: kind and inclusive range."""


def _check(name: str, value: Any, kind: str, lo: float, hi: float) -> Any:
    if kind == "bool":
        return validate.flag(value, name)
    if kind == "int":
        return validate.integer(value, name, low=int(lo), high=int(hi))
    if kind == "prob":
        # None stands for the paper's 1 / n_weights; a value must keep a mutation likely enough
        # that the zero-truncated draw of "one or more" mutated weights ends.
        if value is None:
            return None
        try:
            return validate.real(value, name, low=lo, high=hi)
        except ConfigError as err:
            raise ConfigError(f"{err} (leave the key out for the paper's 1 / n_weights); a mutation probability "
                              "that could be 0 never ends the draw") from None
    return validate.real(value, name, low=lo, high=hi)


_KEYS = tuple(f.name for f in dataclasses.fields(StudyConfig) if not f.name.startswith("_"))


def config_from_mapping(values: Mapping[str, Any], *, where: str = "config") -> StudyConfig:
    """A :class:`StudyConfig` from a mapping of keys to values, refusing unknown keys."""
    unknown = sorted(set(values) - set(_KEYS))
    if unknown:
        raise ConfigError(f"{where}: unknown key {unknown[0]!r}; known keys are {', '.join(_KEYS)}")
    values = dict(values)
    for name in ("mutation_fraction", "hb", "base_mutate_prob", "init_scale", "sensor_noise", "actuator_noise",
                 "rule_threshold", "margin", "alpha"):
        if isinstance(values.get(name), int) and not isinstance(values.get(name), bool):
            values[name] = float(values[name])
    return StudyConfig(**values)


MAX_CONFIG_BYTES = 1 << 20
"""Largest study TOML read: a config is a few hundred bytes of settings."""


def load_toml(path: str | Path) -> tuple[dict[str, Any], dict[str, dict[str, Any]]]:
    """Read a study TOML: top-level keys (the base settings) and ``[variants.NAME]`` tables of overrides.

    Only the syntax, the key names and the variant names are checked here (each names a folder
    of the results, so it must be a single file name: :func:`colony.validate.path_component`);
    values are checked when a :class:`StudyConfig` is built from them.

    Raises:
        ConfigError: the file is missing, unreadable, over 1 MiB, not UTF-8 (naming the byte),
            not TOML, nested too deeply, or has an unknown key or a variant name that is not a file name.
    """
    where = f"config {str(path)!r}"
    text = validate.file_text(path, where, limit=MAX_CONFIG_BYTES, kind="a study config")
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as err:
        raise ConfigError(f"{where} is not valid TOML: {err}") from None
    except RecursionError:
        raise ConfigError(f"{where} nests arrays or tables too deeply to be a study config") from None
    variants = data.pop("variants", {})
    if not isinstance(variants, dict) or any(not isinstance(v, dict) for v in variants.values()):
        raise ConfigError(f"{where}: [variants.NAME] must be tables of settings")
    folded: dict[str, str] = {}
    for name in variants:
        validate.path_component(name, f"{where}: variant name")
        if folded.setdefault(name.casefold(), name) != name:
            raise ConfigError(f"{where}: variants {folded[name.casefold()]!r} and {name!r} differ only in case; "
                              "some file systems would keep their results in one folder")
    for name, table in [("(top level)", data), *variants.items()]:
        unknown = sorted(set(table) - set(_KEYS))
        if unknown:
            raise ConfigError(
                f"{where}, {name}: unknown key {unknown[0]!r}; known keys are {', '.join(_KEYS)}"
            )
    return data, variants
