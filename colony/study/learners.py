"""The learned controllers a study compares, as a registry: name -> function of the seed's examples.

A learner takes what one replicate recorded (:class:`LearningInput`: the rule controller's
examples in the training world, the world, the robot and the settings, and a seed of its
own) and returns a :class:`Learned`: a :class:`~colony.control.controllers.Controller` and
JSON-able facts about its training. Adding a controller to the study is one entry in
:data:`LEARNERS` plus its name in the config's ``controllers`` list; every world, statistic
and figure then covers it.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np

from colony.control.controllers import Controller, RuleController
from colony.sim.robot import RobotSpec
from colony.sim.world import World

if TYPE_CHECKING:
    from colony.study.config import StudyConfig

__all__ = ["LearningInput", "Learned", "Learner", "LEARNERS", "paper_network"]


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
    from colony.learning.training import TrainingConfig, train

    c = data.config
    training = TrainingConfig(
        n_hidden=c.hidden, bias=c.bias, max_trials=c.trials, hb=c.hb, base_mutate_prob=c.base_mutate_prob,
        mutation_fraction=c.mutation_fraction, init_scale=c.init_scale, acceptance=c.acceptance, seed=data.seed,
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
        "n_hidden": net.n_hidden,
        "bias": bool(net.bias),
        "chromosome": net.to_chromosome().tolist(),
    })


LEARNERS: dict[str, Learner] = {
    "neural": paper_network,
}
"""Learned controllers by name. Register a new one here (e.g. ``"gradient": fit_by_lbfgs``)."""
