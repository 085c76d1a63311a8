"""Every setting a study's results depend on, as one frozen, validated :class:`StudyConfig`.

Defaults follow the paper where it is explicit (Sections III-V): 10 robots, 3 repetitions,
a training set of 50 steps in Maze World, 1000/1000/100 test steps, no bias term (eq. 3),
one mutation after each example, BaseMutateProb = 1 / n_weights, HB = 1, mutations of 1-5%
of the initial weight magnitude. Where the paper is silent the project's documented choice
is used (hidden units, world size, rule threshold, the trial budget, the equivalence margin).

The learners' own settings are their own configs, held whole: ``training`` a
:class:`~colony.learning.training.TrainingConfig` (the paper's genetic training; TOML table
``[training]``), ``evolution`` an :class:`~colony.learning.evolution_config.EvolutionConfig`
(the fitness-evolved network; table ``[evolution]``, its world, world size, steps and seed
the study's own), ``ppo`` a :class:`~colony.rl.ppo.PPOSettings` (the ``ppo`` learner's budget and
hyperparameters; table ``[ppo]``). Each knob is bounded where its config defines it.

A study may also run saved controllers (``[controller_files]``: a name per file that
``PolicyController.save`` or ``MLPController.save`` wrote), its task key holding each file's
SHA-256. A config is read from TOML (:func:`load_toml`), where a relative file path
(``robot_model``, ``controller_files``) is read from the TOML's folder; every key is checked, an unknown key is
refused, and a bad value raises :class:`~colony.errors.ConfigError` naming the key, the value
and the allowed range. A training key at the top level of a file (the form before the
``[training]`` table) is still read, with a deprecation warning naming its table. A mutation
size outside the paper's 1-5% is allowed with a warning.
"""

from __future__ import annotations

import dataclasses
import enum
import hashlib
import json
import math
import os
import tomllib
import warnings
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from colony import validate
from colony.control.saved import load_saved
from colony.errors import ConfigError, ControllerFileError
from colony.learning.evolution_config import EvolutionConfig
from colony.learning.training import PAPER_MUTATION_RANGE, TrainingConfig
from colony.sim.robot import RobotSpec
from colony.sim.robot_model import RobotModel, presets, resolve_robot_model
from colony.rl.ppo import PPOSettings
from colony.sim.worldgen import MIN_WORLD_SIZE, WorldName

__all__ = [
    "Layouts",
    "StudyConfig",
    "parse_seeds",
    "format_seeds",
    "load_toml",
    "config_from_mapping",
    "MAX_SEEDS",
    "MAX_CONFIG_BYTES",
    "TRAINING_KEYS",
    "EVOLUTION_KEYS",
    "PPO_KEYS",
    "STUDY_TRIALS",
    "layered",
    "MarginBasis",
    "STUCK_WINDOW_DEFAULT",
]

STUCK_WINDOW_DEFAULT = 100
"""Steps without leaving a cell that make a robot stuck unless ``stuck_window`` says otherwise."""

STUDY_TRIALS = 1_000_000
"""Trials per network of a study's genetic training unless ``[training] trials`` says otherwise."""

TRAINING_KEYS = ("hidden", "bias", "acceptance", "trials", "mutation_fraction", "hb", "base_mutate_prob", "init_scale")
"""The :class:`~colony.learning.training.TrainingConfig` knobs a study sets (table ``[training]``); its
seed is each replicate's, and a wall-time budget or an error target would make results depend on the machine."""

EVOLUTION_KEYS = tuple(f.name for f in dataclasses.fields(EvolutionConfig)
                       if f.name not in ("world", "world_size", "steps", "seed", "max_seconds", "robot_model",
                                         "randomise_robot_model"))
"""The :class:`~colony.learning.evolution_config.EvolutionConfig` knobs a study sets (table ``[evolution]``):
the world, its size, the steps, the robot model and the seed are the study's and the replicate's; no wall-time
budget."""


PPO_KEYS = tuple(f.name for f in dataclasses.fields(PPOSettings))
"""The :class:`~colony.rl.ppo.PPOSettings` knobs a study sets (table ``[ppo]``)."""
_PPO_LATER = {"reward": "distance", "log_std_init": 0.0, "use_sde": False, "sde_sample_freq": -1}
"""PPO knobs added after studies with a ``[ppo]`` table had results: in the settings (and the task key)
only when they depart from these defaults."""


def _study_training() -> TrainingConfig:
    return TrainingConfig.paper(trials=STUDY_TRIALS)


def _study_evolution() -> EvolutionConfig:
    # The study's network is the paper's eq. 3, without bias terms, for every learner.
    return EvolutionConfig(bias=False)



class MarginBasis(enum.StrEnum):
    """Where the margin of "performs as well as" comes from."""

    FIXED = "fixed"
    """``margin`` as given, fixed in advance."""
    HALF_RULE_ADVANTAGE = "half_rule_advantage"
    """Half the rule controller's advantage over random on the same seeds, world and measure:
    ``(1 - mean random / mean rule) / 2`` (the usual rule for a non-inferiority or equivalence
    margin); ``margin`` where the study runs no random controller."""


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
            the registry (:mod:`colony.study.controllers`, checked when a study starts), and those of
            ``controller_files``.
        controller_files: saved controllers run beside the registered ones, ``(name, path)`` pairs
            (TOML table ``[controller_files]``, ``name = "path"``; a relative path is read from the
            TOML's folder, here it must be absolute): a file ``PolicyController.save`` or
            ``MLPController.save`` wrote, run as the controller ``name`` wherever ``controllers`` lists
            it. The task key holds each listed file's SHA-256, not its path.
        rule_threshold: Rule 2 fires when the summed readings fall below this, cells.
        training: the genetic training of the paper's network (``[training]``: the keys of
            :data:`TRAINING_KEYS`); by default the paper's settings (no bias, per-example acceptance,
            BaseMutateProb 1 / n_weights) and :data:`STUDY_TRIALS` trials. Its seed is ignored.
        evolution: the fitness-evolved network's run (``[evolution]``: the keys of
            :data:`EVOLUTION_KEYS`); by default ``colony evolve``'s, without bias terms.
        ppo: the ``ppo`` learner's budget and hyperparameters (``[ppo]``: the keys of
            :data:`PPO_KEYS`); by default :data:`colony.rl.ppo.PPO_SETTINGS`.
        curve_points: learning curves: the learners measure this many checkpoints of their
            training in held-out layouts (:mod:`colony.study.curves`); 0 (the default) for none.
        pairs: learned controllers compared head to head, ``[[a, b], ...]``: a's distance and
            cells against b's in every world, a Holm family of their own.
        random_spread: the random controller's wheel-speed standard deviation, as a multiple of
            the rule controller's (the paper states the mean only; 1 is the project's choice).
        margin: "performs as well as" means A / B within ``1 - margin`` and ``1 / (1 - margin)``
            (equivalence by two one-sided tests), unless ``margin_basis`` derives it.
        alpha: significance level of every test (Holm-adjusted within each family); each interval
            is its test inverted at the level that applied.
        resamples: random sign patterns per test beyond 16 seeds (fewer seeds: every pattern).
        adjust: Holm-adjust the p-values of each family of claims (the paper's; the comparisons).
        power: estimate every claim's power and the seeds it needs for 80% (without it, only
            the claims that are not significant get the estimate).
        margin_basis: where the equivalence margin comes from (:class:`MarginBasis`).
        power_difference: the stated difference whose power is estimated beside the observed
            effect's: a ratio of ``1 +- power_difference``, or a difference of that much.
        families: further Holm families by name, each a list of claim keys (TOML table
            ``[families]``); a comparison named in none is in its learner's own family, and the
            paper's claims are always one family of their own.
        stuck_window: a robot is stuck at a step when it has not left a cell for this many steps
            before (a task setting: in :meth:`key` only when it departs from 100).
        robot_model: the robots the rule controller is recorded on and every controller is tested
            on: a preset (``ideal``, ``worn``, ``ir-sensors``) or a robot model TOML path
            (:mod:`colony.sim.robot_model`); the evolved network and PPO train on it too. A study
            with the ideal robot keeps its task keys; another's key holds the model's contents.
        randomise_robot_model: the evolved network and PPO train under domain randomisation, each
            episode drawing each robot's model from the model's standard errors.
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
    controller_files: tuple[tuple[str, str], ...] = ()
    rule_threshold: float = 10.0
    training: TrainingConfig = field(default_factory=_study_training)
    evolution: EvolutionConfig = field(default_factory=_study_evolution)
    ppo: PPOSettings = field(default_factory=PPOSettings)
    curve_points: int = 0
    pairs: tuple[tuple[str, str], ...] = ()
    random_spread: float = 1.0
    margin: float = 0.25
    alpha: float = 0.05
    resamples: int = 9999
    adjust: bool = True
    power: bool = False
    # -- statistics and measures of the confirmatory study (margin basis, power difference, families, stuck window)
    margin_basis: MarginBasis = MarginBasis.FIXED
    power_difference: float = 0.10
    families: tuple[tuple[str, tuple[str, ...]], ...] = ()
    stuck_window: int = STUCK_WINDOW_DEFAULT
    robot_model: str = "ideal"
    randomise_robot_model: bool = False
    _warnings: tuple[str, ...] = field(default=(), repr=False, compare=False)
    _digests: tuple[tuple[str, str], ...] = field(default=(), repr=False, compare=False)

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
        set_(self, "margin_basis", validate.choice(self.margin_basis, "margin_basis", MarginBasis))
        set_(self, "families", _families(self.families))
        set_(self, "pairs", _pairs(self.pairs, self.controllers))
        set_(self, "controller_files", _controller_files(self.controller_files))
        set_(self, "_digests", tuple((name, _controller_file(name, path)) for name, path in self.controller_files))
        for table, config in (("training", TrainingConfig), ("evolution", EvolutionConfig), ("ppo", PPOSettings)):
            if not isinstance(getattr(self, table), config):
                raise ConfigError(f"{table} = {getattr(self, table)!r}: give a {config.__name__} (a [{table}] table "
                                  "in TOML)")
        if not isinstance(self.robot_model, str):
            raise ConfigError(f"robot_model = {self.robot_model!r}: give a preset name ({', '.join(presets())}) or "
                              "the path of a robot model TOML file")
        try:
            resolve_robot_model(self.robot_model)  # a missing or bad file is refused now, naming it
        except ConfigError as err:
            raise type(err)(f"{err} (robot_model: in a study TOML a relative path is read from the TOML's "
                            "folder)") from None
        if self.training.trials is None:
            raise ConfigError("[training] trials must be a number of trials: a study's results may not depend on "
                              "the machine's speed")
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
        fraction = self.training.mutation_fraction
        if not lo <= fraction <= hi:  # TrainingConfig warned when it was made
            notes.append(f"mutation_fraction = {fraction:g} lies outside the paper's 1-5% ({lo:g} to {hi:g}) "
                         "of the initial weight magnitude")
        object.__setattr__(self, "_warnings", tuple(notes))

    @property
    def steps(self) -> dict[str, int]:
        """Test steps per world."""
        return {"maze": self.steps_maze, "aggregate": self.steps_aggregate, "empty": self.steps_empty}

    @property
    def test_robot_model(self) -> RobotModel | None:
        """The robots a study records and tests on (its robot model's mean); None for the ideal robot."""
        model = resolve_robot_model(self.robot_model).mean
        return None if model.is_ideal else model

    @property
    def controller_digests(self) -> dict[str, str]:
        """Each of ``controller_files``' SHA-256 (hex) by name, as the file was when this config was made."""
        return dict(self._digests)

    @property
    def notes(self) -> tuple[str, ...]:
        """Warnings about settings outside the paper's stated ranges."""
        return self._warnings

    def settings(self, *, with_seeds: bool = True) -> dict[str, Any]:
        """Every setting as plain JSON values (the ``settings`` of results.json; :func:`config_from_mapping` reads it back).

        The training knobs stand at the top level, as results.json has always held them;
        ``evolution`` is there only when it departs from the default.
        """
        out: dict[str, Any] = {}
        for f in dataclasses.fields(self):
            if f.name == "training":
                out.update({name: getattr(self.training, name) for name in TRAINING_KEYS})
            elif f.name == "evolution":
                table = {name: value for name, value in self.evolution.to_dict().items() if name in EVOLUTION_KEYS}
                if self.evolution != _study_evolution():
                    out["evolution"] = table
            elif f.name in _DEFAULT_OMITTED and getattr(self, f.name) == f.default:
                continue  # the ideal robot, as every study before robot models ran: settings and keys unchanged
            elif f.name == "ppo":
                if self.ppo != PPOSettings():  # a study that keeps the default keeps its settings' text and key
                    out["ppo"] = {name: getattr(self.ppo, name) for name in PPO_KEYS
                                  if name not in _PPO_LATER or getattr(self.ppo, name) != _PPO_LATER[name]}
            elif f.name in _OMITTED_AT_DEFAULT:
                if getattr(self, f.name) != f.default:
                    out[f.name] = ([list(p) for p in self.pairs] if f.name == "pairs" else
                                   dict(self.controller_files) if f.name == "controller_files" else getattr(self, f.name))
            elif not f.name.startswith("_"):
                out[f.name] = getattr(self, f.name)
        out["families"] = {name: list(keys) for name, keys in self.families}
        out["controllers"] = list(self.controllers)
        out["seeds"] = list(self.seeds)
        if not with_seeds:
            del out["seeds"]
        return out

    def key(self) -> str:
        """A digest of every setting a task's result depends on (seeds and statistics excluded)."""
        task = {k: v for k, v in self.settings(with_seeds=False).items() if k not in _STATISTICS}
        if self.stuck_window == STUCK_WINDOW_DEFAULT:  # the keys of studies made before it was a setting
            del task["stuck_window"]
        if "robot_model" in task:  # what the robots are, not where the file lies: an edited file is a new task
            task["robot_model"] = resolve_robot_model(self.robot_model).to_toml()
        task.pop("controller_files", None)
        used = {name: digest for name, digest in self._digests if name in self.controllers}
        if used:  # what each file run holds, not where it lies: an edited file is a new task, a moved one is not
            task["controller_files"] = used
        return hashlib.sha256(json.dumps(task, sort_keys=True).encode()).hexdigest()[:16]

    def replace(self, **changes: Any) -> StudyConfig:
        """A copy with ``changes`` (keys as :func:`config_from_mapping` reads them) applied and validated."""
        return config_from_mapping(layered(_nested(self.settings(), "override"), _nested(changes, "override")),
                                   where="override")


_STATISTICS = ("margin", "alpha", "resamples", "adjust", "power", "margin_basis", "power_difference", "families",
               "pairs")
_DEFAULT_OMITTED = ("robot_model", "randomise_robot_model")
"""Settings left out of :meth:`StudyConfig.settings` (and so of the task key) at their defaults."""
_OMITTED_AT_DEFAULT = ("curve_points", "pairs", "controller_files")
"""Settings added after studies had results: left out of the settings while they hold their default."""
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
    "random_spread": ("float", 0.0, 10.0),
    "margin": ("float", 0.01, 0.99),
    "alpha": ("float", 1e-6, 0.5),
    "resamples": ("int", 99, 1_000_000),
    "adjust": ("bool", 0, 0),
    "power": ("bool", 0, 0),
    "power_difference": ("float", 0.001, 10.0),
    "stuck_window": ("int", 1, 1_000_000),
    "randomise_robot_model": ("bool", 0, 0),
    "curve_points": ("int", 0, 1_000),
}
"""Allowed values per key: kind and inclusive range."""


def _families(value: Any) -> tuple[tuple[str, tuple[str, ...]], ...]:
    """``families`` as (name, claim keys) pairs, from a mapping (TOML) or pairs; a key in two families refused."""
    items = value.items() if isinstance(value, Mapping) else value
    try:
        pairs = tuple((name, tuple(keys) if isinstance(keys, (list, tuple)) else ()) for name, keys in items)
    except (TypeError, ValueError):
        raise ConfigError(f"families = {value!r}: give a table of family names, each a list of claim keys, e.g. "
                          "[families] learners = ['maze_evolved_vs_rule']") from None
    seen: dict[str, str] = {}
    for name, keys in pairs:
        if not isinstance(name, str) or not name or not all(isinstance(k, str) and k for k in keys) or not keys:
            raise ConfigError(f"families: {name!r} = {list(keys)!r}: give a name and a non-empty list of claim keys")
        for k in keys:
            if k in seen:
                raise ConfigError(f"families: claim {k!r} is in both {seen[k]!r} and {name!r}; a claim belongs to "
                                  "one family")
            seen[k] = name
    return pairs


def _check(name: str, value: Any, kind: str, lo: float, hi: float) -> Any:
    if kind == "bool":
        return validate.flag(value, name)
    if kind == "int":
        return validate.integer(value, name, low=int(lo), high=int(hi))
    return validate.real(value, name, low=lo, high=hi)


_KEYS = tuple(f.name for f in dataclasses.fields(StudyConfig) if not f.name.startswith("_"))
_TABLES = {"training": TRAINING_KEYS, "evolution": EVOLUTION_KEYS, "ppo": PPO_KEYS}
_LAYERED = (*_TABLES, "controller_files")
"""Tables a variant or a flag lays over the base key by key."""


def _pairs(value: Any, controllers: tuple[str, ...]) -> tuple[tuple[str, str], ...]:
    """``pairs`` as a tuple of (a, b) name pairs, each of two distinct learned controllers of the study."""
    told = f"pairs = {value!r}: give a list of [a, b] pairs of the study's learned controllers, e.g. [['ppo', 'evolved']]"
    if isinstance(value, str) or not isinstance(value, (list, tuple)):
        raise ConfigError(told)
    out = []
    for pair in value:
        if isinstance(pair, str) or not isinstance(pair, (list, tuple)) or len(pair) != 2 \
                or not all(isinstance(n, str) for n in pair):
            raise ConfigError(told)
        a, b = pair
        if a == b or {a, b} & {"rule", "random"} or not {a, b} <= set(controllers):
            raise ConfigError(f"pairs: [{a!r}, {b!r}] must name two different learned controllers of controllers = "
                              f"{list(controllers)!r}")
        out.append((a, b))
    if len(set(out)) != len(out):
        raise ConfigError(f"pairs = {value!r}: a pair is given twice")
    return tuple(out)


def _controller_files(value: Any) -> tuple[tuple[str, str], ...]:
    """``controller_files`` as (name, path) pairs, from a mapping (TOML) or pairs; a name given twice refused."""
    told = (f"controller_files = {value!r}: give a table of controller names, each the path of a saved controller "
            "file, e.g. [controller_files] mine = \"policies/mine.npz\"")
    if isinstance(value, Mapping):
        value = tuple(value.items())
    if isinstance(value, str) or not isinstance(value, (list, tuple)):
        raise ConfigError(told)
    out = []
    for pair in value:
        if isinstance(pair, str) or not isinstance(pair, (list, tuple)) or len(pair) != 2 \
                or not isinstance(pair[0], str) or not isinstance(pair[1], (str, os.PathLike)):
            raise ConfigError(told)
        out.append((pair[0], os.fspath(pair[1])))
    names = [name for name, _ in out]
    if len(set(names)) != len(names):
        raise ConfigError(f"controller_files = {value!r}: a name is given twice; give each file its own name")
    return tuple(out)


def _controller_file(name: str, path: str) -> str:
    """The SHA-256 (hex) of the saved controller at ``path``, once it is known to drive the study's robots.

    Raises:
        ConfigError: a relative path, no such file, not a controller file, or one of other robots.
    """
    told = f"controller_files: {name} = {path!r}"
    fix = "give a file that PolicyController.save or MLPController.save wrote (.npz)"
    if not os.path.isabs(path):
        raise ConfigError(f"{told} is a relative path; name the file in a study TOML (a relative path there is "
                          "read from the TOML's folder) or give an absolute path")
    if not os.path.isfile(path):
        raise ConfigError(f"{told}: no such file; {fix} (in a study TOML a relative path is read from the TOML's "
                          "folder)")
    try:
        controller = load_saved(path)
    except ControllerFileError as err:
        raise ConfigError(f"{told} is not a controller file ({err}); {fix}") from None
    sensors = RobotSpec().num_sensors
    try:
        actions = controller.act(np.zeros((1, sensors), np.float32))
    except ConfigError as err:
        raise ConfigError(f"{told} does not take the study robots' {sensors} range readings ({err}); {fix} for "
                          "them") from None
    if np.shape(actions) != (1, 2):
        raise ConfigError(f"{told} gives {np.shape(actions)[1:]} actions per robot, not the 2 wheel speeds; {fix}")
    try:
        with open(path, "rb") as fh:
            return hashlib.file_digest(fh, "sha256").hexdigest()
    except OSError as err:
        raise ConfigError(f"{told} cannot be read: {err.strerror or err}") from None


def _nested(values: Mapping[str, Any], where: str) -> dict[str, Any]:
    """``values`` with training keys given at the top level (results.json's form) moved into ``training``."""
    out = {k: dict(v) if k in _TABLES and isinstance(v, Mapping) else v for k, v in values.items()
           if k not in TRAINING_KEYS}
    flat = {k: v for k, v in values.items() if k in TRAINING_KEYS}
    if flat:
        table = out.setdefault("training", {})
        if not isinstance(table, dict):
            raise ConfigError(f"{where}: training must be a table of {', '.join(TRAINING_KEYS)}")
        both = sorted(set(flat) & set(table))
        if both:
            raise ConfigError(f"{where}: {both[0]!r} is given both at the top level and in [training]; give it once, "
                              "in [training]")
        table.update(flat)
    return out


def layered(base: Mapping[str, Any], *overrides: Mapping[str, Any]) -> dict[str, Any]:
    """``base`` with each of ``overrides`` laid over it; a ``[training]``, ``[evolution]``, ``[ppo]`` or
    ``[controller_files]`` table key by key."""
    out = {k: dict(v) if k in _LAYERED and isinstance(v, Mapping) else v for k, v in base.items()}
    for over in overrides:
        for key, value in over.items():
            if key in _LAYERED and isinstance(value, Mapping) and isinstance(out.get(key), dict):
                out[key] = {**out[key], **value}
            else:
                out[key] = dict(value) if key in _LAYERED and isinstance(value, Mapping) else value
    return out


def _table(values: Any, kind: type, where: str, name: str) -> Any:
    """The learner config of a ``[name]`` table laid over the study's default one, unknown keys refused."""
    if isinstance(values, kind):  # a config given whole (StudyConfig.replace(training=...))
        return values
    if not isinstance(values, Mapping):
        raise ConfigError(f"{where}: {name} must be a table of settings ([{name}]), got {values!r}")
    unknown = sorted(set(values) - set(_TABLES[name]))
    if unknown:
        raise ConfigError(f"{where}: unknown key {unknown[0]!r} in [{name}]; known keys are {', '.join(_TABLES[name])}")
    defaults: dict[str, Any] = {"training": _study_training, "evolution": _study_evolution, "ppo": PPOSettings}
    default = defaults[name]()
    try:
        return dataclasses.replace(default, **values)
    except ConfigError as err:  # named as the study's file names it: "[training] trials = ..."
        raise ConfigError(f"{where}: " + str(err).replace(f"{kind.__name__}.", f"[{name}] ", 1)) from None


def config_from_mapping(values: Mapping[str, Any], *, where: str = "config") -> StudyConfig:
    """A :class:`StudyConfig` from a mapping of keys to values, refusing unknown keys.

    ``training`` and ``evolution`` are tables of their configs' keys, laid over the study's
    defaults; a training key may also stand at the top level, as :meth:`StudyConfig.settings` gives it.
    """
    values = _nested(values, where)
    unknown = sorted(set(values) - set(_KEYS))
    if unknown:
        raise ConfigError(f"{where}: unknown key {unknown[0]!r}; known keys are {', '.join(_KEYS)}")
    for name in ("sensor_noise", "actuator_noise", "rule_threshold", "margin", "alpha", "power_difference"):
        if isinstance(values.get(name), int) and not isinstance(values.get(name), bool):
            values[name] = float(values[name])
    for name, kind in (("training", TrainingConfig), ("evolution", EvolutionConfig), ("ppo", PPOSettings)):
        if name in values:
            values[name] = _table(values[name], kind, where, name)
    return StudyConfig(**values)


def _from_folder(table: dict[str, Any], folder: Path) -> dict[str, Any]:
    """``table`` with its relative file paths (``robot_model``, ``controller_files``) read from ``folder``, the
    study TOML's: a study runs the same files from any working directory."""
    out = dict(table)
    model = out.get("robot_model")
    if isinstance(model, str) and model not in presets() and not os.path.isabs(model) \
            and (Path(model).suffix.lower() == ".toml" or (folder / model).exists()):
        out["robot_model"] = os.path.normpath(folder / model)
    files = out.get("controller_files")
    if isinstance(files, dict):
        out["controller_files"] = {name: os.path.normpath(folder / file)
                                   if isinstance(file, str) and not os.path.isabs(file) else file
                                   for name, file in files.items()}
    return out


MAX_CONFIG_BYTES = 1 << 20
"""Largest study TOML read: a config is a few hundred bytes of settings."""


def load_toml(path: str | Path) -> tuple[dict[str, Any], dict[str, dict[str, Any]]]:
    """Read a study TOML: top-level keys (the base settings) and ``[variants.NAME]`` tables of overrides.

    Only the syntax, the key names and the variant names are checked here (each names a folder
    of the results, so it must be a single file name: :func:`colony.validate.path_component`);
    values are checked when a :class:`StudyConfig` is built from them. A relative path of a file
    the study reads (``robot_model``, ``controller_files``) is made absolute from the file's folder.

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
    tables = {"(top level)": data, **{f"[variants.{name}]": table for name, table in variants.items()}}
    for name, table in tables.items():
        unknown = sorted(set(table) - set(_KEYS) - set(TRAINING_KEYS))
        if unknown:
            raise ConfigError(
                f"{where}, {name}: unknown key {unknown[0]!r}; known keys are {', '.join(_KEYS)}"
            )
        for key in (k for k in TRAINING_KEYS if k in table):
            warnings.warn(f"{where}, {name}: the key {key!r} outside a [training] table is deprecated; write it as "
                          f"{key} = ... under [training]{'' if name == '(top level)' else ' (' + name[1:-1] + '.training)'}",
                          FutureWarning, stacklevel=2)
        tables[name] = _nested(_from_folder(table, Path(os.path.abspath(path)).parent), f"{where}, {name}")
    base = tables.pop("(top level)")
    return base, {name[len("[variants."):-1]: table for name, table in tables.items()}
