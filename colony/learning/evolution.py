"""Evolving the paper's network on a fitness measured in the world, the usual evolutionary-robotics way.

The paper captures a rule controller by evolving its network on recorded examples
(:mod:`colony.learning.training`) and argues against evolving on a fitness measured in the
world. This is that other side, with the same network (shape, scaling, weights file) so
everything that loads ``net.npz`` runs the result.

Fitness of a candidate network (:class:`Fitness`), the mean over robots of one of

* ``distance``: distance travelled - refused_penalty * refused moves - stuck_penalty * [ended
  stuck] (distance in world units, the paper's measure; a refused move is a step the robot was
  driven but a wall held it; stuck as :meth:`colony.control.rollout.Trajectory.stuck`);
* ``floreano``: Floreano and Mondada's obstacle-avoidance fitness, the mean over steps of
  ``V (1 - sqrt(dv)) (1 - i)`` (:func:`colony.learning.population.floreano_term`): fast,
  straight, away from walls;
* ``coverage``: grid cells visited (:attr:`PopulationResult.cells`), which a network circling
  in a patch cannot raise by driving on;

averaged over ``robots`` random starting poses in each of ``worlds`` layouts. Distance alone
rewards circling as much as exploring; coverage does not, and is the default: on defaults,
seeds 0-9, 9 of 10 coverage-evolved networks cover at least as many cells and travel at least
as far as the rule controller in ten unseen mazes, against 6 of 10 distance-evolved ones
(``studies/evolved_networks.py``, docs/study.md section 7). With ``fresh_worlds`` every
generation draws new layouts (a network cannot learn one maze by heart); without it the
layouts are drawn once from the seed and only the poses change. All candidates of a
generation meet the same layouts and poses, and all run in one compiled call per layout
(:func:`colony.learning.population.evaluate_networks`).

Optimisers (:class:`Optimizer`):

* ``cmaes``: CMA-ES of the ``cma`` package, minimising minus the fitness; its samples are
  drawn from this run's generators. The network kept is the distribution's mean.
* ``mutation``: the paper's operator as a fitness-driven (1 + lambda) strategy: each
  generation mutates the parent ``population`` times with :func:`training_kernels.mutate`
  (the per-weight probability of eq. 6, the GA's normal step); the best child replaces the
  parent if its fitness is higher on this generation's layouts, where the parent is evaluated
  again. Eq. 6's error is the shortfall from the best possible fitness
  (:attr:`EvolutionConfig.best_fitness`), ``E_base`` that of the initial network.

Randomness: every generation's layouts, poses and samples come from its own
:class:`numpy.random.SeedSequence` child ``(seed, generation)``, so a run is fixed by its seed
and a resumed run equals an uninterrupted one bit for bit. The state file (``.npz``, no
pickle) holds the config, the curve and every generation's candidates and fitness; resuming
rebuilds CMA-ES by replaying its ask/tell on them (checking the candidates come out
identical), and the (1 + lambda) parent from the last generation.
"""

from __future__ import annotations

import enum
import hashlib
import json
import math
import os
import time
from collections.abc import Callable, Mapping
from dataclasses import asdict, dataclass, fields
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray
from tqdm import tqdm

from colony.control.mlp import MLPController
from colony import threads, validate
from colony.errors import ConfigError
from colony.files import atomic_output
from colony.npz import Archive, read_archive
from colony.learning.training import mutation_probability
from colony.learning.training_kernels import mutate
from colony.learning.population import PopulationResult, evaluate_networks, evaluate_rule
from colony.sim.robot import RobotSpec
from colony.sim.swarm import random_poses
from colony.sim.world import World
from colony.sim.worldgen import DEFAULT_WORLD_SIZE, WorldName, make_world

__all__ = ["Optimizer", "Fitness", "EvolutionConfig", "EvolutionResult", "CURVE_COLUMNS", "evolve", "score",
           "scenarios", "held_out"]

CURVE_COLUMNS = ("generation", "seconds", "best", "mean", "centre", "centre_distance", "rule_distance")
"""Columns of the curve: generation, wall seconds since the run began (summed over resumed
sessions), best and mean
candidate fitness, fitness and mean distance of the network kept (CMA-ES mean or parent), and
the rule controller's mean distance on the same layouts and poses (world units)."""

_HELD_OUT = 2**31
"""SeedSequence key of the held-out layouts: no generation draws them."""
_INIT = 2**31 + 1
_FIXED = 2**31 + 2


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


@dataclass(frozen=True, slots=True)
class EvolutionConfig:
    """Everything a run depends on; read from a JSON or TOML file with :meth:`load`.

    Attributes:
        optimizer: ``cmaes`` or ``mutation``.
        fitness: ``coverage`` (default), ``distance`` or ``floreano`` (:class:`Fitness`).
        world: ``maze``, ``aggregate`` or ``empty``.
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
    """

    optimizer: Optimizer = Optimizer.CMAES
    fitness: Fitness = Fitness.COVERAGE
    world: str = "maze"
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

    def __post_init__(self) -> None:
        set_ = object.__setattr__
        set_(self, "optimizer", validate.choice(self.optimizer, "EvolutionConfig.optimizer", Optimizer))
        set_(self, "fitness", validate.choice(self.fitness, "EvolutionConfig.fitness", Fitness))
        set_(self, "world", validate.choice(self.world, "EvolutionConfig.world", WorldName))
        for name, low in (("world_size", 5), ("worlds", 1), ("robots", 1), ("steps", 1), ("generations", 1),
                          ("population", 2), ("hidden", 1), ("seed", 0)):
            set_(self, name, validate.integer(getattr(self, name), f"EvolutionConfig.{name}", low=low))
        for name in ("fresh_worlds", "bias"):
            set_(self, name, validate.flag(getattr(self, name), f"EvolutionConfig.{name}"))
        for name, positive in (("refused_penalty", False), ("stuck_penalty", False), ("init_scale", True),
                               ("sigma0", True), ("hb", False), ("mutation_fraction", True)):
            bounds = {"above": 0.0} if positive else {"low": 0.0}
            set_(self, name, validate.real(getattr(self, name), f"EvolutionConfig.{name}", **bounds))
        if self.max_seconds is not None:
            set_(self, "max_seconds", validate.real(self.max_seconds, "EvolutionConfig.max_seconds", above=0))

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
        if "n_hidden" in values and "hidden" not in values:  # the name of this setting before version 0.2
            values["hidden"] = values.pop("n_hidden")
        unknown = sorted(set(values) - known)
        if unknown:
            raise ConfigError(f"{source}: unknown setting(s) {unknown}; known are {sorted(known)}")
        return cls(**values)

    def to_dict(self) -> dict[str, Any]:
        """The settings as JSON-ready values."""
        out = asdict(self)
        out["optimizer"] = self.optimizer.value
        out["fitness"] = self.fitness.value
        return out

    @property
    def longest_path(self) -> float:
        """The longest path a robot can travel in ``steps`` steps, world units."""
        spec = RobotSpec()
        return spec.max_wheel_speed * spec.dt * self.steps

    @property
    def best_fitness(self) -> float:
        """The highest fitness a robot could reach: the longest path, 1, or the cells along the longest path."""
        if self.fitness is Fitness.FLOREANO:
            return 1.0
        if self.fitness is Fitness.COVERAGE:
            return math.floor(self.longest_path) + 1.0  # cells of side 1: generated worlds' cell size
        return self.longest_path


@dataclass(frozen=True, slots=True)
class EvolutionResult:
    """The outcome of :func:`evolve`.

    Attributes:
        controller: the network kept (CMA-ES mean or the (1 + lambda) parent).
        curve: (G, 7) float64 rows of :data:`CURVE_COLUMNS`, one per finished generation.
        generations: generations finished, including resumed ones.
        resumed_from: generations read from the state file (0 for a fresh run).
    """

    controller: MLPController
    curve: NDArray[np.float64]
    generations: int
    resumed_from: int


def _layouts(config: EvolutionConfig, seq: np.random.SeedSequence, count: int) -> list[World]:
    return [make_world(config.world, config.world_size, seed=np.random.default_rng(s)) for s in seq.spawn(count)]


def scenarios(config: EvolutionConfig, key: int) -> list[tuple[World, NDArray[np.float64]]]:
    """Layouts and (R, 3) starting poses of generation ``key`` (or of a held-out key)."""
    seq = np.random.SeedSequence(config.seed, spawn_key=(key, 0))
    world_seq, pose_seq = seq.spawn(2)
    if config.fresh_worlds or key >= _HELD_OUT:
        worlds = _layouts(config, world_seq, config.worlds)
    else:
        worlds = _layouts(config, np.random.SeedSequence(config.seed, spawn_key=(_FIXED, 0)), config.worlds)
    rngs = [np.random.default_rng(s) for s in pose_seq.spawn(len(worlds))]
    return [(w, random_poses(w, config.robots, rng)) for w, rng in zip(worlds, rngs)]


def score(config: EvolutionConfig, result: PopulationResult) -> NDArray[np.float64]:
    """(P, R) fitness of every robot of a population run under ``config.fitness``."""
    if config.fitness is Fitness.FLOREANO:
        return result.floreano
    if config.fitness is Fitness.COVERAGE:
        return result.cells.astype(np.float64)
    return result.distance - config.refused_penalty * result.refused - config.stuck_penalty * result.stuck


def _evaluate(config: EvolutionConfig, chromosomes: NDArray, cases) -> tuple[NDArray, NDArray]:
    """(P,) fitness and (P,) mean distance of each chromosome over the cases."""
    fitness = np.zeros(len(chromosomes))
    distance = np.zeros(len(chromosomes))
    for world, poses in cases:
        r = evaluate_networks(world, chromosomes, poses, config.steps, n_hidden=config.hidden, bias=config.bias)
        fitness += score(config, r).mean(axis=1)
        distance += r.distance.mean(axis=1)
    return fitness / len(cases), distance / len(cases)


def held_out(config: EvolutionConfig, controller: MLPController, layouts: int = 5) -> dict[str, float]:
    """Network and rule controller on ``layouts`` unseen layouts: mean distance (world units), cells visited, stuck."""
    cases = scenarios(EvolutionConfig.from_mapping({**config.to_dict(), "worlds": layouts}), _HELD_OUT)
    net = [evaluate_networks(w, controller.to_chromosome()[None], p, config.steps, n_hidden=controller.n_hidden,
                             bias=controller.bias, input_scale=controller.input_scale,
                             output_scale=controller.output_scale) for w, p in cases]
    rule = [evaluate_rule(w, p, config.steps) for w, p in cases]
    return {
        "robots": int(sum(r.distance.size for r in net)),
        "network_distance": float(np.mean([r.distance.mean() for r in net])),
        "network_stuck": int(sum(r.stuck.sum() for r in net)),
        "network_refused": float(np.mean([r.refused.mean() for r in net])),
        "network_cells": float(np.mean([r.cells.mean() for r in net])),
        "rule_distance": float(np.mean([r.distance.mean() for r in rule])),
        "rule_stuck": int(sum(r.stuck.sum() for r in rule)),
        "rule_refused": float(np.mean([r.refused.mean() for r in rule])),
        "rule_cells": float(np.mean([r.cells.mean() for r in rule])),
    }


def _generation_rng(config: EvolutionConfig, generation: int) -> np.random.Generator:
    return np.random.default_rng(np.random.SeedSequence(config.seed, spawn_key=(generation, 1)))


class _Cmaes:
    """cma's CMAEvolutionStrategy, its samples drawn from the generation's generator."""

    def __init__(self, config: EvolutionConfig, x0: NDArray) -> None:
        import cma

        # A closure, not a bound method: cma may copy its options, and must keep drawing from here.
        source: list[np.random.Generator] = []

        def randn(rows: int, cols: int) -> NDArray:
            return source[-1].standard_normal((rows, cols))

        self._source = source
        options = {"popsize": config.population, "seed": np.nan, "verbose": -9, "randn": randn,
                   "tolfun": 0, "tolfunhist": 0, "tolx": 0, "tolstagnation": 10**9, "maxiter": 10**9}
        self.es = cma.CMAEvolutionStrategy(x0, config.sigma0, options)
        self.config = config

    # cma's linear algebra (the covariance's eigendecomposition) on one BLAS thread: on more it
    # sums in another order, and the run would depend on where it runs.
    def ask(self, generation: int) -> NDArray:
        self._source[:] = [_generation_rng(self.config, generation)]
        with threads.one_blas_thread():
            return np.array(self.es.ask())

    def tell(self, candidates: NDArray, fitness: NDArray) -> None:
        with threads.one_blas_thread():
            self.es.tell(list(candidates), (-fitness).tolist())

    @property
    def centre(self) -> NDArray:
        return np.array(self.es.mean, dtype=np.float64)


class _OnePlusLambda:
    """The paper's mutation (eq. 6 probability, normal step) as a (1 + lambda) strategy on fitness."""

    def __init__(self, config: EvolutionConfig, x0: NDArray) -> None:
        self.config = config
        self.parent = x0.copy()
        self.base_shortfall: float | None = None
        self.shortfall = 0.0
        self.sigma = config.mutation_fraction * float(np.mean(np.abs(x0))) * math.sqrt(math.pi / 2)

    def ask(self, generation: int) -> NDArray:
        rng = _generation_rng(self.config, generation)
        n_w = self.parent.size
        p = 1.0 if self.base_shortfall is None else mutation_probability(
            self.shortfall, self.base_shortfall, n_w, hb=self.config.hb)
        children = np.tile(self.parent, (self.config.population + 1, 1))
        old = np.empty(n_w)
        for child in children[1:]:
            mutate(child, np.arange(n_w, dtype=np.int64), old, p, self.sigma, rng)
        return children

    def tell(self, candidates: NDArray, fitness: NDArray) -> None:
        best = 1 + int(np.argmax(fitness[1:]))
        keep = best if fitness[best] > fitness[0] else 0
        self.parent = candidates[keep].copy()
        self.shortfall = max(self.config.best_fitness - float(fitness[keep]), 0.0)
        if self.base_shortfall is None:
            self.base_shortfall = max(self.config.best_fitness - float(fitness[0]), 1e-12)

    @property
    def centre(self) -> NDArray:
        return self.parent


def _controller(config: EvolutionConfig, chromosome: NDArray) -> MLPController:
    spec = RobotSpec()
    return MLPController.from_chromosome(chromosome, n_inputs=spec.num_sensors, n_hidden=config.hidden,
                                         n_outputs=2, bias=config.bias, input_scale=1.0 / spec.max_range,
                                         output_scale=spec.max_wheel_speed)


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


def _save_state(path: Path, config: EvolutionConfig, curve, candidates, fitness) -> None:
    """The state after a generation, whole (written aside and renamed) and with the digest of its members."""
    arrays = {"config": np.array(json.dumps(config.to_dict())), "curve": np.array(curve, dtype=np.float64),
              "candidates": np.array(candidates, dtype=np.float64), "fitness": np.array(fitness, dtype=np.float64)}
    with atomic_output(path) as tmp, open(tmp, "wb") as handle:  # a file object: np.savez adds no suffix
        np.savez(handle, config=arrays["config"], curve=arrays["curve"], candidates=arrays["candidates"],
                 fitness=arrays["fitness"], digest=np.array(_state_digest(arrays)))


def _load_state(path: Path, config: EvolutionConfig) -> tuple[list, list, list]:
    """The curve, candidates and fitness of a state file, every member checked before it is used.

    Checked: the archive (see :mod:`colony.npz`: sizes bounded before anything is inflated),
    the digest (files written before digests have none), the saved config (a table of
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
        if archive.has("digest") and str(archive.array("digest", "U", ())) != _state_digest(arrays):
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
    if "n_hidden" in saved and "hidden" not in saved:  # saved before version 0.2
        saved["hidden"] = saved.pop("n_hidden")
    budget = {"generations", "max_seconds"}
    differs = sorted(k for k in config.to_dict() if k not in budget and saved.get(k) != config.to_dict()[k])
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


def evolve(
    config: EvolutionConfig | None = None,
    *,
    state_path: str | os.PathLike[str] | None = None,
    resume: bool = False,
    progress: bool = False,
    on_generation: Callable[[NDArray[np.float64], MLPController], None] | None = None,
) -> EvolutionResult:
    """Evolve the network on fitness; see the module docstring.

    Args:
        config: the run's settings; ``EvolutionConfig()`` if ``None``.
        state_path: ``.npz`` file the state is written to after every generation.
        resume: continue from ``state_path`` (which must exist and hold the same settings).
        progress: a tqdm bar on stderr with the generation, best and mean fitness.
        on_generation: called after each generation with its curve row and the kept network.

    Raises:
        ConfigError: bad settings, or a state file that cannot be resumed.
    """
    config = EvolutionConfig() if config is None else config
    start = time.perf_counter()
    n_w = MLPController.chromosome_length(RobotSpec().num_sensors, config.hidden, 2, config.bias)
    init_rng = np.random.default_rng(np.random.SeedSequence(config.seed, spawn_key=(_INIT,)))
    x0 = init_rng.uniform(-config.init_scale, config.init_scale, n_w)
    strategy = (_Cmaes if config.optimizer is Optimizer.CMAES else _OnePlusLambda)(config, x0)
    curve: list = []
    history: list = []
    scores: list = []
    path = None if state_path is None else Path(state_path)
    if resume:
        if path is None or not path.exists():
            raise ConfigError(f"nothing to resume: no state file {str(path)!r}; run without --resume first")
        curve, history, scores = _load_state(path, config)
        for generation, (candidates, fitness) in enumerate(zip(history, scores)):
            asked = strategy.ask(generation)
            if not np.array_equal(asked, candidates):
                raise ConfigError(f"cannot resume from {str(path)!r}: generation {generation} does not replay "
                                  "identically (another cma or numpy version?); start afresh with --force")
            strategy.tell(candidates, fitness)
    resumed = len(curve)
    offset = float(curve[-1][1]) if curve else 0.0  # seconds of the sessions before this one
    bar = tqdm(total=config.generations, initial=resumed, disable=not progress, unit="gen", desc="evolving")
    try:
        for generation in range(resumed, config.generations):
            if config.max_seconds is not None and time.perf_counter() - start >= config.max_seconds:
                break
            candidates = strategy.ask(generation)
            cases = scenarios(config, generation)
            batch = np.vstack([candidates, strategy.centre[None]])
            fitness, distance = _evaluate(config, batch, cases)
            rule = float(np.mean([evaluate_rule(w, p, config.steps).distance.mean() for w, p in cases]))
            row = [generation, offset + time.perf_counter() - start, fitness[:-1].max(), fitness[:-1].mean(),
                   fitness[-1], distance[-1], rule]
            strategy.tell(candidates, fitness[:-1])
            curve.append(row)
            history.append(candidates)
            scores.append(fitness[:-1])
            if path is not None:
                _save_state(path, config, curve, history, scores)
            bar.update(1)
            bar.set_postfix(best=f"{row[2]:.1f}", mean=f"{row[3]:.1f}", refresh=False)
            if on_generation is not None:
                on_generation(np.array(row), _controller(config, strategy.centre))
    finally:
        bar.close()
    return EvolutionResult(_controller(config, strategy.centre), np.array(curve, dtype=np.float64).reshape(-1, 7),
                           len(curve), resumed)
