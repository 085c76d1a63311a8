"""How a study's learned controllers are made from what one replicate recorded.

A learner takes :class:`LearningInput` (the rule controller's examples in the training world,
the world, the robot and the settings, and a seed of its own) and returns a :class:`Learned`:
a :class:`~colony.control.controllers.Controller` and JSON-able facts about its training. Each
is registered under its name in :mod:`colony.study.controllers`.
"""

from __future__ import annotations

import dataclasses
import zlib
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, TypeVar

import numpy as np

from colony.control.controllers import Controller, RuleController
from colony.sim.robot import RobotSpec
from colony.sim.world import World

if TYPE_CHECKING:
    from colony.study.config import StudyConfig

__all__ = ["LearningInput", "Learned", "Learner", "paper_network", "gradient_network", "evolved_network",
           "ppo_policy", "held_out_action_error"]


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
        streams: the replicate's named seed streams, for a controller drawn from one of them
            (the random controller's ``speed`` and ``random``).
    """

    observations: np.ndarray
    actions: np.ndarray
    world: World
    spec: RobotSpec
    rule: RuleController
    config: StudyConfig
    seed: int
    streams: Mapping[str, np.random.SeedSequence] = field(default_factory=dict)

    def rng(self, stream: str) -> np.random.Generator:
        """A generator of the replicate's seed stream ``stream``."""
        return np.random.default_rng(self.streams[stream])


@dataclass(frozen=True, slots=True)
class Learned:
    """A trained controller and facts about its training (plain JSON values)."""

    controller: Controller
    info: dict[str, Any] = field(default_factory=dict)


Learner = Callable[[LearningInput], Learned]
T = TypeVar("T")


def shared_settings(source: Any, target: type[T], **given: Any) -> T:
    """A ``target`` config with every setting it shares with the ``source`` config (a knob has one name in
    every config), then ``given``."""
    shared = {f.name for f in dataclasses.fields(target)} & {f.name for f in dataclasses.fields(source)}  # type: ignore[arg-type]
    return target(**{name: getattr(source, name) for name in shared - set(given)}, **given)


def paper_network(data: LearningInput) -> Learned:
    """The paper's network: an MLP fitted to the examples by its genetic algorithm (Section III)."""
    from colony.learning.training import train

    training = dataclasses.replace(data.config.training, seed=data.seed)
    result = train(
        data.observations, data.actions, training,
        input_scale=1.0 / data.spec.max_range, output_scale=data.spec.max_wheel_speed,
    )
    net = result.controller
    curve = {}
    if data.config.curve_points:  # demonstration agent-steps: the examples recorded
        curve = {"curve": _paper_curve(data, training, net), "agent_steps": len(data.observations)}
    return Learned(net, {
        **curve,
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


def _cases(data: LearningInput) -> Any:
    from colony.study.curves import curve_cases

    c = data.config
    return curve_cases(data.world, c.world_size, c.robots, c.steps[data.world.name], robot_model=c.test_robot_model,
                       sensor_noise=c.sensor_noise, actuator_noise=c.actuator_noise, interact=c.interact)


def _paper_curve(data: LearningInput, training: Any, net: Controller) -> list[list[float]]:
    """The paper's network trained as the study says on the first n examples, for the curve's n (demonstration
    agent-steps, log-spaced from the paper's 50 steps' worth up to all of them); the last point is ``net``."""
    from colony.learning.training import train
    from colony.study.curves import checkpoints, curve_point

    cases = _cases(data)
    total = len(data.observations)
    points = []
    for n in checkpoints(total, data.config.curve_points, first=min(total, 50 * data.config.robots)):
        net_n: Controller = net
        if n < total:
            net_n = train(data.observations[:n], data.actions[:n], training, input_scale=1.0 / data.spec.max_range,
                          output_scale=data.spec.max_wheel_speed).controller
        points.append(curve_point(n, net_n, cases))
    return points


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
                       shared_settings(c.training, GradientConfig, seed=data.seed),
                       input_scale=1.0 / data.spec.max_range, output_scale=data.spec.max_wheel_speed)
    error = net.loss_and_gradient(net.to_chromosome(), data.observations / data.spec.max_range,
                                  data.actions / data.spec.max_wheel_speed)[0]
    return Learned(net, {"final_error": error, "held_out_action_error": held_out_action_error(net, data),
                         "n_hidden": net.n_hidden, "bias": bool(net.bias), "chromosome": net.to_chromosome().tolist()})


def evolved_network(data: LearningInput) -> Learned:
    """The network evolved as the study's ``evolution`` says (by default CMA-ES on ``colony evolve``'s fitness,
    cells visited, for ``colony evolve``'s generations) in fresh layouts of the training world, for the training
    world's test steps; ignores the examples."""
    from colony.learning.evolution import evolve

    c = data.config
    config = dataclasses.replace(c.evolution, world=data.world.name, world_size=c.world_size,
                                 steps=c.steps[data.world.name], seed=data.seed, robot_model=c.robot_model,
                                 randomise_robot_model=c.randomise_robot_model)
    # Every candidate and the kept mean run robots x steps in each layout of every world, each generation.
    per_generation = (config.population + 1) * config.worlds * (1 + len(config.extra_worlds)) * config.robots \
        * config.steps
    curve: list[list[float]] = []
    on_generation = None
    if c.curve_points:
        from colony.study.curves import curve_point

        cases = _cases(data)
        every = max(1, config.generations // c.curve_points)

        def on_generation(row: Any, controller: Controller) -> None:
            done = int(row[0]) + 1
            if done % every == 0 or done == config.generations:
                curve.append(curve_point(done * per_generation, controller, cases))

    result = evolve(config, on_generation=on_generation)
    net = result.controller
    budget = {"curve": curve, "agent_steps": result.generations * per_generation} if c.curve_points else {}
    return Learned(net, {**budget,
                         "generations": result.generations, "final_fitness": float(result.curve[-1, 4]),
                         "held_out_action_error": held_out_action_error(net, data), "n_hidden": net.n_hidden,
                         "bias": bool(net.bias), "chromosome": net.to_chromosome().tolist()})


def ppo_policy(data: LearningInput, settings: Any = None) -> Learned:
    """PPO trained on distance travelled in fresh layouts of the training world's kind (needs the rl extra).

    ``settings`` are a :class:`colony.rl.ppo.PPOSettings` (default: the study's ``[ppo]``).
    """
    from colony.rl.ppo import train_ppo

    c = data.config
    s = settings if settings is not None else c.ppo
    curve: list[list[float]] = []
    every, on_checkpoint = 0, None
    if c.curve_points:
        from colony.study.curves import curve_point

        cases = _cases(data)
        every = max(1, s.timesteps // c.curve_points)

        def on_checkpoint(steps: int, policy: Controller) -> None:
            curve.append(curve_point(steps, policy, cases))

    controller, info = train_ppo(data.world.name, c.world_size, c.steps[data.world.name], data.seed, s,
                                 robot_model=None if c.robot_model == "ideal" else c.robot_model,
                                 randomise_robot_model=c.randomise_robot_model,
                                 checkpoint_every=every, on_checkpoint=on_checkpoint)
    if c.curve_points:
        # The trained policy is the last point, at the agent-steps it learned from.
        curve = [p for p in curve if p[0] < info["timesteps"]] + [curve_point(info["timesteps"], controller, cases)]
        info["curve"] = curve
        info["agent_steps"] = info["timesteps"]
    info["held_out_action_error"] = held_out_action_error(controller, data)
    info["layers"] = controller.params()["layers"]
    return Learned(controller, info)
