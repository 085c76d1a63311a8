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
* ``explore``: travel and explore at least as the rule controller does, everywhere: in each
  layout the network's mean distance and mean cells visited, each as a multiple of the rule
  controller's from the same poses (:func:`explore_score`); the smaller of the two, averaged
  over each world's layouts; the smallest over the worlds (``world`` and ``extra_worlds``). A
  maximin over measures and worlds, so no surplus in one (cells in a maze) buys a shortfall in
  another (cells in Aggregate World); neither circling nor crawling pays;

averaged over ``robots`` random starting poses in each of ``worlds`` layouts (of ``world`` and
of each of ``extra_worlds``). Distance alone
rewards circling as much as exploring; coverage does not, and is the default (the comparison
is ``studies/evolved_networks.py``, its results in docs/study.md section 7). With ``fresh_worlds`` every
generation draws new layouts (a network cannot learn one maze by heart); without it the
layouts are drawn once from the seed and only the poses change. All candidates of a
generation meet the same layouts and poses, and all run in one compiled call per layout
(:func:`colony.learning.population.evaluate_networks`).

Optimisers (:class:`Optimizer`, in :mod:`colony.learning.optimizers`):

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
pickle, :mod:`colony.learning.evolution_state`) holds the config, the curve and every generation's candidates and fitness; resuming
rebuilds CMA-ES by replaying its ask/tell on them (checking the candidates come out
identical), and the (1 + lambda) parent from the last generation.
"""

from __future__ import annotations

import os
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numpy.typing import NDArray
from tqdm import tqdm

from colony.control.mlp import MLPController
from colony.errors import ConfigError
from colony.learning.evolution_config import EvolutionConfig, Fitness, Optimizer
from colony.learning.evolution_state import CURVE_COLUMNS, load_state, save_state
from colony.learning.optimizers import Cmaes, OnePlusLambda
from colony.learning.population import PopulationResult, evaluate_networks, evaluate_rule
from colony.sim.robot import RobotSpec
from colony.sim.robot_model import resolve_robot_model
from colony.sim.swarm import random_poses
from colony.sim.world import World
from colony.sim.worldgen import make_world

__all__ = ["Optimizer", "Fitness", "EvolutionConfig", "EvolutionResult", "CURVE_COLUMNS", "evolve", "score", "explore_score",
           "scenarios", "held_out", "robots"]

_HELD_OUT = 2**31
"""SeedSequence key of the held-out layouts: no generation draws them."""
_INIT = 2**31 + 1
_FIXED = 2**31 + 2
_MODELS = 1
"""Second SeedSequence key of a generation's robot models and noise, ``(seed, key, 1)``: apart from its
layouts and poses ``(seed, key)``; the extra worlds draw from children spawned from this same key, whose
streams differ from their parent's."""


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
    cases = [(w, random_poses(w, config.robots, rng)) for w, rng in zip(worlds, rngs)]
    for index, name in enumerate(config.extra_worlds, start=1):
        # Each further world from its own stream, so adding one leaves the first world's draws as they were.
        kind = EvolutionConfig.from_mapping({**config.to_dict(), "world": name, "extra_worlds": []})
        extra_seq, extra_poses = np.random.SeedSequence(config.seed, spawn_key=(key, index)).spawn(2)
        if not (config.fresh_worlds or key >= _HELD_OUT):
            extra_seq = np.random.SeedSequence(config.seed, spawn_key=(_FIXED, index))
        layouts = _layouts(kind, extra_seq, config.worlds)
        rngs = [np.random.default_rng(s) for s in extra_poses.spawn(len(layouts))]
        cases += [(w, random_poses(w, config.robots, rng)) for w, rng in zip(layouts, rngs)]
    return cases


def score(config: EvolutionConfig, result: PopulationResult) -> NDArray[np.float64]:
    """(P, R) fitness of every robot of a population run under ``config.fitness``."""
    if config.fitness is Fitness.FLOREANO:
        return result.floreano
    if config.fitness is Fitness.COVERAGE:
        return result.cells.astype(np.float64)
    if config.fitness is Fitness.EXPLORE:
        raise ConfigError("the explore fitness scores a population against the rule controller per layout, not per "
                          "robot: use explore_score")
    return result.distance - config.refused_penalty * result.refused - config.stuck_penalty * result.stuck


def robots(config: EvolutionConfig, key: int, cases, robot_model: object = None, randomise: bool | None = None) -> list:
    """Per case, the ``(robot_model, rng)`` its robots run (``(None, None)``: the ideal robot, nothing drawn).

    The config's model (or ``robot_model``); with ``randomise`` (default: the config's) each robot
    of each case draws its own from the model's standard errors, all candidates meeting the same
    draws. Models and noise come from the generation's own generator ``(seed, key, 1)``.
    """
    dist = resolve_robot_model(config.robot_model if robot_model is None else robot_model)
    randomise = config.randomise_robot_model if randomise is None else randomise
    if dist.mean.is_ideal and (not randomise or dist.is_exact):
        return [(None, None)] * len(cases)
    rng = np.random.default_rng(np.random.SeedSequence(config.seed, spawn_key=(key, _MODELS)))
    return [(dist.samples(rng, len(poses)) if randomise else dist.mean, rng) for _, poses in cases]


def explore_score(results: list[PopulationResult], rules: list[PopulationResult], worlds: list[str]) -> NDArray[np.float64]:
    """(P,) ``explore`` fitness: per layout ``min(distance / rule's, cells / rule's)`` (population means over
    robots), averaged over each world's layouts, then the smallest over the worlds.

    ``results[i]`` and ``rules[i]`` are the population and the rule controller in layout ``i``
    from the same poses, ``worlds[i]`` its world's name.
    """
    per_world: dict[str, list[NDArray]] = {}
    for r, rule, world in zip(results, rules, worlds):
        ratios = np.minimum(r.distance.mean(axis=1) / max(float(rule.distance.mean()), 1e-9),
                            r.cells.mean(axis=1) / float(rule.cells.mean()))
        per_world.setdefault(world, []).append(ratios)
    return np.min([np.mean(layouts, axis=0) for layouts in per_world.values()], axis=0)


def _evaluate(config: EvolutionConfig, chromosomes: NDArray, cases, models: list | None = None
              ) -> tuple[NDArray, NDArray]:
    """(P,) fitness and (P,) mean distance of each chromosome over the cases, each with its robots' models
    (:func:`robots`; default the ideal robot)."""
    models = models if models is not None else [(None, None)] * len(cases)
    fitness = np.zeros(len(chromosomes))
    distance = np.zeros(len(chromosomes))
    results = []
    for (world, poses), (model, rng) in zip(cases, models):
        r = evaluate_networks(world, chromosomes, poses, config.steps, n_hidden=config.hidden, bias=config.bias,
                              robot_model=model, rng=rng)
        if config.fitness is Fitness.EXPLORE:
            results.append(r)
        else:
            fitness += score(config, r).mean(axis=1)
        distance += r.distance.mean(axis=1)
    if config.fitness is Fitness.EXPLORE:
        rules = [evaluate_rule(w, p, config.steps, robot_model=m, rng=r) for (w, p), (m, r) in zip(cases, models)]
        return explore_score(results, rules, [w.name for w, _ in cases]), distance / len(cases)
    return fitness / len(cases), distance / len(cases)


def held_out(config: EvolutionConfig, controller: MLPController, layouts: int = 5,
             robot_model: object = None) -> dict[str, float]:
    """Network and rule controller on ``layouts`` unseen layouts of ``config.world``: mean distance (world units),
    cells visited, stuck.

    The robots run ``robot_model`` (a preset, a TOML path or a model; default the config's), its mean, not drawn.
    """
    cases = scenarios(EvolutionConfig.from_mapping({**config.to_dict(), "worlds": layouts, "extra_worlds": []}),
                      _HELD_OUT)
    net = [evaluate_networks(w, controller.to_chromosome()[None], p, config.steps, n_hidden=controller.n_hidden,
                             bias=controller.bias, input_scale=controller.input_scale,
                             output_scale=controller.output_scale, robot_model=m, rng=r)
           for (w, p), (m, r) in zip(cases, robots(config, _HELD_OUT, cases, robot_model, randomise=False))]
    rule = [evaluate_rule(w, p, config.steps, robot_model=m, rng=r)
            for (w, p), (m, r) in zip(cases, robots(config, _HELD_OUT, cases, robot_model, randomise=False))]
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


def _controller(config: EvolutionConfig, chromosome: NDArray) -> MLPController:
    spec = RobotSpec()
    return MLPController.from_chromosome(chromosome, n_inputs=spec.num_sensors, n_hidden=config.hidden,
                                         n_outputs=2, bias=config.bias, input_scale=1.0 / spec.max_range,
                                         output_scale=spec.max_wheel_speed)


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
    strategy = (Cmaes if config.optimizer is Optimizer.CMAES else OnePlusLambda)(config, x0)
    curve: list = []
    history: list = []
    scores: list = []
    path = None if state_path is None else Path(state_path)
    if resume:
        if path is None or not path.exists():
            raise ConfigError(f"nothing to resume: no state file {str(path)!r}; run without --resume first")
        curve, history, scores = load_state(path, config)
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
            models = robots(config, generation, cases)
            batch = np.vstack([candidates, strategy.centre[None]])
            fitness, distance = _evaluate(config, batch, cases, models)
            rule = float(np.mean([evaluate_rule(w, p, config.steps, robot_model=m, rng=r).distance.mean()
                                  for (w, p), (m, r) in zip(cases, models)]))
            row = [generation, offset + time.perf_counter() - start, fitness[:-1].max(), fitness[:-1].mean(),
                   fitness[-1], distance[-1], rule]
            strategy.tell(candidates, fitness[:-1])
            curve.append(row)
            history.append(candidates)
            scores.append(fitness[:-1])
            if path is not None:
                save_state(path, config, curve, history, scores)
            bar.update(1)
            bar.set_postfix(best=f"{row[2]:.1f}", mean=f"{row[3]:.1f}", refresh=False)
            if on_generation is not None:
                on_generation(np.array(row), _controller(config, strategy.centre))
    finally:
        bar.close()
    return EvolutionResult(_controller(config, strategy.centre), np.array(curve, dtype=np.float64).reshape(-1, 7),
                           len(curve), resumed)
