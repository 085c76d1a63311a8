"""The learned controllers a study compares, as a registry: name -> function of the seed's examples.

A learner takes what one replicate recorded (:class:`LearningInput`: the rule controller's
examples in the training world, the world, the robot and the settings, and a seed of its
own) and returns a :class:`Learned`: a :class:`~colony.control.controllers.Controller` and
JSON-able facts about its training. Adding a controller to the study is one entry in
:data:`LEARNERS` plus its name in the config's ``controllers`` list; every world, statistic
and figure then covers it.
"""

from __future__ import annotations

import zlib
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np

from colony.control.controllers import Controller, RuleController
from colony.rl.ppo import ppo_policy
from colony.sim.robot import RobotSpec
from colony.sim.world import World

if TYPE_CHECKING:
    from colony.study.config import StudyConfig

__all__ = ["LearningInput", "Learned", "Learner", "LEARNERS", "paper_network", "gradient_network", "evolved_network",
           "held_out_action_error"]


@dataclass(frozen=True, slots=True)
class LearningInput:
    """What one replicate hands a learner.

    Attributes:
        observations: (N, 7) float64 range readings the rule controller saw, cells.
        actions: (N, 2) float64 wheel speeds it chose, cells/s.
        world: the training world the examples were recorded in.
        spec: the robot.
        rule: the rule controller whose behaviour is captured.
        config: the study's settings.
        seed: the learner's own seed (independent of the other learners').
    """

    observations: np.ndarray
    actions: np.ndarray
    world: World
    spec: RobotSpec
    rule: RuleController
    config: StudyConfig
    seed: int


@dataclass(frozen=True, slots=True)
class Learned:
    """A trained controller and facts about its training (plain JSON values)."""

    controller: Controller
    info: dict[str, Any] = field(default_factory=dict)


Learner = Callable[[LearningInput], Learned]


def paper_network(data: LearningInput) -> Learned:
    """The paper's network: an MLP fitted to the examples by its genetic algorithm (Section III)."""
    from colony.learning.training import Acceptance, TrainingConfig, train

    c = data.config
    training = TrainingConfig(
        n_hidden=c.hidden, bias=c.bias, max_trials=c.trials, hb=c.hb, base_mutate_prob=c.base_mutate_prob,
        mutation_fraction=c.mutation_fraction, init_scale=c.init_scale, acceptance=Acceptance(c.acceptance), seed=data.seed,
    )
    result = train(
        data.observations, data.actions, training,
        input_scale=1.0 / data.spec.max_range, output_scale=data.spec.max_wheel_speed,
    )
    net = result.controller
    return Learned(net, {
        "trials": result.trials,
        "accepted": result.accepted,
        "base_error": result.base_error,
        "final_error": result.train_error,
        "mutation_sigma": result.mutation_sigma,
        "base_mutate_prob": result.base_mutate_prob,
        "held_out_action_error": held_out_action_error(net, data),
        "n_hidden": net.n_hidden,
        "bias": bool(net.bias),
        "chromosome": net.to_chromosome().tolist(),
    })


HELD_OUT_STEPS = 200
"""Steps of rule-controlled robots recorded in a held-out layout to measure how closely a network copies them."""


def held_out_action_error(controller: Controller, data: LearningInput) -> float:
    """Eq. 5 error (scaled units) of ``controller``'s clipped actions on rule states of a layout no learner trained in.

    The layout is a new one of the training world's kind, seeded from the training layout, so
    every learner of a replicate is measured on the same states.
    """
    from colony.sim.swarm import Swarm, random_poses
    from colony.sim.worldgen import make_world

    seed = np.random.SeedSequence([zlib.crc32(data.world.solid.tobytes()), 2])
    world_seq, pose_seq = seed.spawn(2)
    world = make_world(data.world.name, data.config.world_size, seed=np.random.default_rng(world_seq))
    swarm = Swarm(world, random_poses(world, data.config.robots, np.random.default_rng(pose_seq)), data.spec)
    errors = []
    for _ in range(HELD_OUT_STEPS):
        readings = swarm.sense()
        wheels = data.rule.act(readings)
        # Compared as the robot executes them: clipped to the wheels' limit.
        limit = data.spec.max_wheel_speed
        chosen = np.clip(np.asarray(controller.act(readings), np.float64), -limit, limit)
        errors.append(((chosen - wheels) / limit) ** 2)
        swarm.step(wheels)
    return float(np.mean(errors))


def gradient_network(data: LearningInput) -> Learned:
    """The paper's network fitted to the same examples by L-BFGS instead of the GA (:mod:`colony.learning.gradient`)."""
    from colony.learning.gradient import GradientConfig, fit_gradient

    c = data.config
    net = fit_gradient(data.observations, data.actions,
                       GradientConfig(n_hidden=c.hidden, bias=c.bias, init_scale=c.init_scale, seed=data.seed),
                       input_scale=1.0 / data.spec.max_range, output_scale=data.spec.max_wheel_speed)
    error = net.loss_and_gradient(net.to_chromosome(), data.observations / data.spec.max_range,
                                  data.actions / data.spec.max_wheel_speed)[0]
    return Learned(net, {"final_error": error, "held_out_action_error": held_out_action_error(net, data),
                         "n_hidden": net.n_hidden, "bias": bool(net.bias), "chromosome": net.to_chromosome().tolist()})


EVOLVE_GENERATIONS = 100
"""CMA-ES generations of the study's fitness-evolved network (``colony evolve``'s default budget)."""


def evolved_network(data: LearningInput) -> Learned:
    """The network evolved on distance travelled in fresh layouts of the training world by CMA-ES; ignores the examples."""
    from colony.learning.evolution import EvolutionConfig, evolve

    c = data.config
    config = EvolutionConfig(world=data.world.name, world_size=c.world_size, steps=c.steps[data.world.name],
                             generations=EVOLVE_GENERATIONS, n_hidden=c.hidden, bias=c.bias,
                             init_scale=c.init_scale, seed=data.seed)
    result = evolve(config)
    net = result.controller
    return Learned(net, {"generations": result.generations, "final_fitness": float(result.curve[-1, 4]),
                         "held_out_action_error": held_out_action_error(net, data), "n_hidden": net.n_hidden,
                         "bias": bool(net.bias), "chromosome": net.to_chromosome().tolist()})


LEARNERS: dict[str, Learner] = {
    "neural": paper_network,
    "gradient": gradient_network,
    "evolved": evolved_network,
    "ppo": ppo_policy,  # PPO on the vector env; needs the rl extra (MissingExtraError names pip install 'colony[rl]')
}
"""Learned controllers by name. Register a new one here (e.g. ``"gradient": fit_by_lbfgs``)."""
