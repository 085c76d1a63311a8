"""The settings of a fitness-evolution run (:mod:`colony.learning.evolution`), read from TOML or JSON.

What each fitness and optimiser means is in :mod:`colony.learning.evolution`; this module holds
their names and the one frozen, validated :class:`EvolutionConfig` a run depends on.
"""

from __future__ import annotations

import enum
import json
import math
import os
from collections.abc import Mapping
from dataclasses import asdict, dataclass, fields
from pathlib import Path
from typing import Any

from colony import validate
from colony.errors import ConfigError
from colony.sim.robot import RobotSpec
from colony.sim.robot_model import resolve_robot_model
from colony.sim.worldgen import DEFAULT_WORLD_SIZE, MIN_WORLD_SIZE, WorldName

__all__ = ["Optimizer", "Fitness", "EvolutionConfig"]


class Optimizer(enum.StrEnum):
    """How candidates are proposed from the fitness of earlier ones."""

    CMAES = "cmaes"
    MUTATION = "mutation"


class Fitness(enum.StrEnum):
    """What a candidate network is scored on (see the module docstring)."""

    DISTANCE = "distance"
    """Distance travelled less the refused-move and stuck penalties, world units."""
    FLOREANO = "floreano"
    """Floreano and Mondada's ``V (1 - sqrt(dv)) (1 - i)``, mean per step, in [-1, 1]."""
    COVERAGE = "coverage"
    """Grid cells visited per robot."""
    EXPLORE = "explore"
    """The worst over worlds and over distance and cells of the network's measure as a multiple of the rule
    controller's from the same poses."""


@dataclass(frozen=True, slots=True)
class EvolutionConfig:
    """Everything a run depends on; read from a JSON or TOML file with :meth:`load`.

    Attributes:
        optimizer: ``cmaes`` or ``mutation``.
        fitness: ``coverage`` (default), ``distance``, ``floreano`` or ``explore`` (:class:`Fitness`).
        world: ``maze``, ``aggregate`` or ``empty``.
        extra_worlds: further worlds whose layouts (``worlds`` of each) every generation adds to
            ``world``'s, so the fitness is the mean over both kinds; none by default.
        world_size: side of each layout, cells.
        worlds: layouts per generation.
        fresh_worlds: new layouts every generation (else drawn once from the seed).
        robots: starting poses per layout (R robots per candidate).
        steps: steps per evaluation (T; the paper's Maze runs are 1000).
        generations: generation budget.
        population: candidates per generation (CMA-ES lambda, or the (1 + lambda) children).
        max_seconds: wall-time budget, seconds, checked between generations; None for none.
        refused_penalty: ``distance`` fitness lost per refused move, world units.
        stuck_penalty: ``distance`` fitness lost by a robot that ends stuck, world units.
        hidden: hidden units; with ``bias``, the paper's network as ``colony train`` makes it.
        bias: hidden and output units carry a bias.
        init_scale: initial weights uniform in ``[-init_scale, init_scale]``, as the GA's.
        sigma0: CMA-ES initial step size, weight units.
        hb: HB of eq. 6 for ``mutation``.
        mutation_fraction: mean mutation magnitude over the mean initial weight magnitude
            (the GA's rule; the paper used 0.01 to 0.05, fitness search wants more).
        seed: root of every random draw.
        robot_model: the robots the fitness is measured on: a preset (``ideal``, ``worn``,
            ``ir-sensors``) or a robot model TOML path (:mod:`colony.sim.robot_model`).
        randomise_robot_model: every evaluation episode draws each robot's model from the model's
            standard errors (domain randomisation), all candidates of a generation meeting the same draws.
    """

    optimizer: Optimizer = Optimizer.CMAES
    fitness: Fitness = Fitness.COVERAGE
    world: str = "maze"
    extra_worlds: tuple[str, ...] = ()
    world_size: int = DEFAULT_WORLD_SIZE
    worlds: int = 2
    fresh_worlds: bool = True
    robots: int = 10
    steps: int = 1000
    generations: int = 100
    population: int = 24
    max_seconds: float | None = None
    refused_penalty: float = 0.1
    stuck_penalty: float = 20.0
    hidden: int = 10
    bias: bool = True
    init_scale: float = 0.1
    sigma0: float = 0.5
    hb: float = 1.0
    mutation_fraction: float = 0.5
    seed: int = 0
    robot_model: str = "ideal"
    randomise_robot_model: bool = False

    def __post_init__(self) -> None:
        set_ = object.__setattr__
        set_(self, "optimizer", validate.choice(self.optimizer, "EvolutionConfig.optimizer", Optimizer))
        set_(self, "fitness", validate.choice(self.fitness, "EvolutionConfig.fitness", Fitness))
        set_(self, "world", validate.choice(self.world, "EvolutionConfig.world", WorldName))
        set_(self, "extra_worlds", _extra_worlds(self.extra_worlds, self.world))
        for name, low in (("world_size", MIN_WORLD_SIZE), ("worlds", 1), ("robots", 1), ("steps", 1), ("generations", 1),
                          ("population", 2), ("hidden", 1), ("seed", 0)):
            set_(self, name, validate.integer(getattr(self, name), f"EvolutionConfig.{name}", low=low))
        for name in ("fresh_worlds", "bias", "randomise_robot_model"):
            set_(self, name, validate.flag(getattr(self, name), f"EvolutionConfig.{name}"))
        for name, positive in (("refused_penalty", False), ("stuck_penalty", False), ("init_scale", True),
                               ("sigma0", True), ("hb", False), ("mutation_fraction", True)):
            bounds = {"above": 0.0} if positive else {"low": 0.0}
            set_(self, name, validate.real(getattr(self, name), f"EvolutionConfig.{name}", **bounds))
        if self.max_seconds is not None:
            set_(self, "max_seconds", validate.real(self.max_seconds, "EvolutionConfig.max_seconds", above=0))
        if not isinstance(self.robot_model, str):
            raise ConfigError(f"EvolutionConfig.robot_model = {self.robot_model!r}: give a preset name or a robot "
                              "model TOML path")
        # Refused now, not mid-run: a bad file, or a latency whose period the simulator's step cannot count.
        resolve_robot_model(self.robot_model, name="EvolutionConfig.robot_model").mean.at_step(RobotSpec().dt)

    @classmethod
    def load(cls, path: str | os.PathLike[str], **overrides: Any) -> EvolutionConfig:
        """Read a config from a ``.toml`` or ``.json`` file of these field names; ``overrides`` win."""
        target = Path(path)
        text = validate.file_text(target, f"the config file {str(target)!r}", limit=1 << 20)
        try:
            if target.suffix == ".toml":
                import tomllib

                values = tomllib.loads(text)
            else:
                values = json.loads(text)
        except (ValueError, RecursionError) as err:  # RecursionError: arrays nested thousands deep
            raise ConfigError(f"{str(target)!r} is not valid {target.suffix.lstrip('.') or 'JSON'}: "
                              f"{err if isinstance(err, ValueError) else 'nested too deeply'}") from None
        return cls.from_mapping({**values, **overrides}, source=str(target))

    @classmethod
    def from_mapping(cls, values: Mapping[str, Any], *, source: str = "config") -> EvolutionConfig:
        """Build from a mapping of field names, refusing unknown keys by name."""
        if not isinstance(values, Mapping):
            raise ConfigError(f"{source} must hold a table of settings, got {type(values).__name__}")
        known = {f.name for f in fields(cls)}
        values = dict(values)
        unknown = sorted(set(values) - known)
        if unknown:
            raise ConfigError(f"{source}: unknown setting(s) {unknown}; known are {sorted(known)}")
        return cls(**values)

    def to_dict(self) -> dict[str, Any]:
        """The settings as JSON-ready values."""
        out = asdict(self)
        out["optimizer"] = self.optimizer.value
        out["fitness"] = self.fitness.value
        out["extra_worlds"] = [str(w) for w in self.extra_worlds]
        # Runs made before these settings existed keep their settings' text (and their stamps resume).
        if not self.extra_worlds:
            del out["extra_worlds"]
        if self.robot_model == "ideal" and not self.randomise_robot_model:
            del out["robot_model"], out["randomise_robot_model"]
        return out

    @property
    def longest_path(self) -> float:
        """The longest path a robot can travel in ``steps`` steps, world units."""
        spec = RobotSpec()
        return spec.max_wheel_speed * spec.dt * self.steps

    @property
    def best_fitness(self) -> float:
        """The highest fitness a robot could reach: the longest path, 1, or the cells along the longest path (explore:
        twice the rule controller, a target rather than a ceiling)."""
        if self.fitness is Fitness.FLOREANO:
            return 1.0
        if self.fitness is Fitness.EXPLORE:
            return 2.0  # no ceiling; the (1 + lambda) error counts the shortfall from twice the rule controller
        if self.fitness is Fitness.COVERAGE:
            return math.floor(self.longest_path) + 1.0  # cells of side 1: generated worlds' cell size
        return self.longest_path


def _extra_worlds(value: Any, world: str) -> tuple[str, ...]:
    """The further worlds of a run as a tuple of distinct world names, none of them ``world``."""
    if isinstance(value, str) or not isinstance(value, (list, tuple)):
        raise ConfigError(f"EvolutionConfig.extra_worlds = {value!r}: give a list of world names, e.g. ['aggregate']")
    names = tuple(str(validate.choice(w, "EvolutionConfig.extra_worlds", WorldName)) for w in value)
    if len(set(names)) != len(names) or world in names:
        raise ConfigError(f"EvolutionConfig.extra_worlds = {list(names)!r}: give distinct worlds other than "
                          f"world = {world!r}, whose layouts every generation has already")
    return names
