"""Running controllers: over the batched core, over the PettingZoo dict API, with recording."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np

from colony.control.controllers import Controller
from colony import validate
from colony.errors import ConfigError
from colony.sim.robot import RobotSpec
from colony.sim.robot_model import RobotModel
from colony.sim.swarm import Swarm
from colony.sim.world import World

__all__ = ["Recorder", "Trajectory", "STUCK_WINDOW", "run", "run_side_by_side", "run_env"]

STUCK_WINDOW = 100
"""A robot is stuck when it stayed within one cell for this many steps (the paper's "no progress")."""


class Recorder(Protocol):
    """Where a rollout records every robot's readings and actions (a :class:`colony.learning.dataset.DatasetWriter`)."""

    columns: tuple[str, ...]
    """The optional columns it records besides (names among ``reward``, ``pose``)."""

    def append(self, observations: np.ndarray, actions: np.ndarray, robot: np.ndarray, step: int,
               **columns: np.ndarray) -> None:
        """One step: (N, S) float32 readings, (N, 2) float32 actions, (N,) robot ids, and its ``columns``."""
        ...


@dataclass(frozen=True, slots=True)
class Trajectory:
    """What one run of a controller did.

    Attributes:
        poses: (T+1, N, 3) float64 poses, the initial ones first.
        travelled: (T, N) float64 path length per step, world units.
        actions: (T, N, 2) float32 wheel speeds the controller chose.
    """

    poses: np.ndarray
    travelled: np.ndarray
    actions: np.ndarray

    @property
    def distance(self) -> np.ndarray:
        """(N,) total path length per robot, world units (the paper's metric)."""
        return self.travelled.sum(axis=0)

    @property
    def displacement(self) -> np.ndarray:
        """(N,) straight-line distance from the start to the end position, world units."""
        offset = self.poses[-1, :, :2] - self.poses[0, :, :2]
        return np.hypot(offset[:, 0], offset[:, 1])

    @property
    def turning(self) -> np.ndarray:
        """(N,) mean absolute heading change per step, radians (0 for a run of no steps)."""
        if len(self.poses) < 2:
            return np.zeros(self.poses.shape[1])
        turn = np.diff(self.poses[:, :, 2], axis=0)
        return np.abs(np.arctan2(np.sin(turn), np.cos(turn))).mean(axis=0)

    def cells_visited(self, cell_size: float = 1.0) -> np.ndarray:
        """(N,) int64 distinct grid cells each robot's centre occupied, the start included (coverage).

        A robot circling in a patch covers few cells however far it drives; one that explores covers many.
        """
        cells = np.floor(self.poses[:, :, :2] / cell_size).astype(np.int64)
        key = cells[..., 1] * (int(cells[..., 0].max()) + 1) + cells[..., 0]
        ordered = np.sort(key, axis=0)
        return 1 + (np.diff(ordered, axis=0) != 0).sum(axis=0)

    def stuck(self, cell_size: float = 1.0, window: int = STUCK_WINDOW) -> np.ndarray:
        """(N,) bool: robots that stayed within one cell of their final position for ``window`` steps.

        Confinement, not net displacement: a robot circling a room is moving, a robot
        jittering against a wall or in a corner is stuck.
        """
        recent = self.poses[max(0, len(self.poses) - 1 - window) :, :, :2]
        offset = recent - recent[-1]
        return (np.hypot(offset[..., 0], offset[..., 1]) < cell_size).all(axis=0)

    def stuck_steps(self, cell_size: float = 1.0, window: int = STUCK_WINDOW) -> np.ndarray:
        """(T+1, N) bool: at step t the robot had stayed within one cell of its pose at t since step t - ``window``.

        False for t < ``window``, whose window has not run yet. At t = T it equals :meth:`stuck`
        for a run of at least ``window`` steps.
        """
        window = validate.integer(window, "window", low=0)
        xy = self.poses[:, :, :2]
        out = np.zeros(xy.shape[:2], dtype=bool)
        if len(xy) <= window:
            return out
        later = xy[window:]
        confined = np.ones(later.shape[:2], dtype=bool)
        limit = cell_size * cell_size
        for k in range(1, window + 1):  # vectorised over steps and robots; window is ~100
            offset = xy[window - k : len(xy) - k] - later
            confined &= np.einsum("...i,...i->...", offset, offset) < limit
            if not confined.any():  # a robot that keeps moving is ruled out within a few offsets
                break
        out[window:] = confined
        return out

    def first_stuck(self, cell_size: float = 1.0, window: int = STUCK_WINDOW) -> np.ndarray:
        """(N,) int64 the first step at which the robot was stuck (see :meth:`stuck_steps`), -1 if never."""
        steps = self.stuck_steps(cell_size, window)
        steps[0] = False
        return np.where(steps.any(axis=0), steps.argmax(axis=0), -1).astype(np.int64)

    def stuck_fraction(self, cell_size: float = 1.0, window: int = STUCK_WINDOW) -> np.ndarray:
        """(N,) fraction of the T steps at which the robot was stuck (see :meth:`stuck_steps`)."""
        steps = max(len(self.poses) - 1, 1)
        return self.stuck_steps(cell_size, window)[1:].sum(axis=0) / steps


def run(
    world: World,
    controller: Controller,
    poses: np.ndarray,
    steps: int,
    spec: RobotSpec | None = None,
    *,
    writer: Recorder | None = None,
    interact: bool = False,
    sensor_noise: float = 0.0,
    rng: np.random.Generator | None = None,
    robot_model: Any = None,
) -> Trajectory:
    """Drive robots from ``poses`` for ``steps`` steps on the batched core (sense, act, move).

    ``robot_model``: as :class:`~colony.sim.swarm.Swarm`'s (one model, or one per robot).

    With a ``writer``, every robot's sensor vector and chosen actions are recorded each step, with
    the columns the writer declares of ``reward`` (path travelled in the step) and ``pose`` (where
    the sensor vector was read).
    """
    steps = validate.integer(steps, "steps", low=0)
    swarm = Swarm(world, poses, spec, interact=interact, sensor_noise=sensor_noise, rng=rng, robot_model=robot_model)
    n = swarm.num_robots
    history = np.empty((steps + 1, n, 3))
    history[0] = swarm.poses
    travelled = np.empty((steps, n))
    chosen = np.empty((steps, n, 2), dtype=np.float32)
    robot_ids = np.arange(n)
    for t in range(steps):
        observations = swarm.sense()
        actions = np.asarray(controller.act(observations), dtype=np.float32)
        if actions.shape != (n, 2):
            raise ConfigError(
                f"{type(controller).__name__}.act returned shape {actions.shape}; expected ({n}, 2)"
            )
        chosen[t] = actions
        travelled[t] = swarm.step(actions)
        history[t + 1] = swarm.poses
        if writer is not None:
            _append(writer, observations, actions, robot_ids, t, reward=travelled[t], pose=history[t])
    return Trajectory(poses=history, travelled=travelled, actions=chosen)


def _append(writer: Recorder, observations: np.ndarray, actions: np.ndarray, robots: np.ndarray, step: int,
            **columns: Any) -> None:
    """Write one step's rows with the optional columns the writer declares (of those given)."""
    missing = [name for name in writer.columns if name not in columns or columns[name] is None]
    if missing:
        raise ConfigError(f"the recording declares columns {missing} that this run cannot provide")
    writer.append(observations, actions, robots, step, **{name: columns[name] for name in writer.columns})


def run_side_by_side(
    world: World,
    controllers: Sequence[Controller],
    poses: np.ndarray,
    steps: int,
    spec: RobotSpec | None = None,
    *,
    sensor_noise: float = 0.0,
    actuator_noise: float = 0.0,
    interact: bool = False,
    rng: np.random.Generator | None = None,
    robot_model: Any = None,
) -> list[Trajectory]:
    """Run every controller from the same (R, N, 3) poses for ``steps`` steps; one Trajectory per controller.

    Each controller drives R x N robots, repetition-major (robot ``r * N + i`` starts at
    ``poses[r, i]``), so robot k of one controller and robot k of another share a start.
    Without interaction all controllers' robots step in one batched swarm (they cannot see
    each other, so this equals separate runs); with ``interact`` each (controller, repetition)
    group of N robots runs in a swarm of its own. ``sensor_noise`` (cells) is added to each
    reading and ``actuator_noise`` (cells/s) to each commanded wheel speed, Gaussian, from ``rng``.
    ``robot_model``: one :class:`~colony.sim.robot_model.RobotModel` for every robot, or a sequence of
    R x N (repetition-major), robot k of every controller running the k-th.
    """
    poses = np.asarray(poses, dtype=np.float64)
    if poses.ndim != 3 or poses.shape[2] != 3:
        raise ConfigError(f"poses must have shape (repetitions, N, 3); got {poses.shape}")
    steps = validate.integer(steps, "steps", low=0)
    if (sensor_noise > 0 or actuator_noise > 0) and rng is None:
        raise ConfigError("sensor or actuator noise needs a seeded numpy.random.Generator as rng")
    validate.real(actuator_noise, "actuator_noise", low=0)
    reps, n, _ = poses.shape
    flat = poses.reshape(reps * n, 3)
    per = reps * n
    groups: list[tuple[int | None, list[int]]]
    if interact:
        groups = [(c, [r]) for c in range(len(controllers)) for r in range(reps)]
    else:
        groups = [(None, list(range(reps)))]
    history = np.empty((steps + 1, len(controllers) * per, 3))
    travelled = np.empty((steps, len(controllers) * per))
    chosen = np.empty((steps, len(controllers) * per, 2), dtype=np.float32)
    models: Any = robot_model
    if robot_model is not None and not isinstance(robot_model, RobotModel):
        models = tuple(robot_model)
        if len(models) != per:
            raise ConfigError(f"robot_model lists {len(models)} models for {per} robots (repetitions x N); give one, "
                              "or one per robot")
    swarms, rows = [], []
    for c, reps_in in groups:
        if c is None:
            start = np.tile(flat, (len(controllers), 1))
            index = np.arange(len(controllers) * per)
        else:
            start = poses[reps_in[0]]
            index = c * per + reps_in[0] * n + np.arange(n)
        if isinstance(models, tuple):
            group_models: Any = models * len(controllers) if c is None else models[reps_in[0] * n:(reps_in[0] + 1) * n]
        else:
            group_models = models
        swarms.append(Swarm(world, start, spec, interact=interact, sensor_noise=sensor_noise, rng=rng,
                            robot_model=group_models))
        rows.append(index)
    for swarm, index in zip(swarms, rows):
        history[0, index] = swarm.poses
    owners = [(k, slice(k * per, (k + 1) * per)) for k in range(len(controllers))]
    for t in range(steps):
        for (owner, _), swarm, index in zip(groups, swarms, rows):
            observations = swarm.sense()
            if owner is None:
                actions = np.concatenate([_act(controllers[k], observations[part]) for k, part in owners])
            else:
                actions = _act(controllers[owner], observations)
            chosen[t, index] = actions
            if actuator_noise > 0 and rng is not None:  # rng is checked above whenever there is noise
                actions = actions + rng.normal(0.0, actuator_noise, size=actions.shape)
            travelled[t, index] = swarm.step(actions)
            history[t + 1, index] = swarm.poses
    return [
        Trajectory(poses=history[:, part], travelled=travelled[:, part], actions=chosen[:, part]) for _, part in owners
    ]


def _act(controller: Controller, observations: np.ndarray) -> np.ndarray:
    actions = np.asarray(controller.act(observations), dtype=np.float32)
    if actions.shape != (len(observations), 2):
        raise ConfigError(
            f"{type(controller).__name__}.act returned shape {actions.shape}; expected ({len(observations)}, 2)"
        )
    return actions


def run_env(
    env: Any,
    controller: Controller,
    *,
    seed: int | None = None,
    options: Mapping[str, Any] | None = None,
    writer: Recorder | None = None,
) -> dict[str, float]:
    """Run a controller over a PettingZoo parallel env's dict API until the episode ends.

    Returns each agent's total reward (for colony envs: distance travelled). A ``writer`` records each
    step's rows after the step, with the columns it declares of ``reward`` and ``pose`` (from the
    infos before the step, where the env gives one).
    """
    observations, infos = env.reset(seed=seed, options=options)
    totals = dict.fromkeys(env.agents, 0.0)
    index = {agent: i for i, agent in enumerate(env.possible_agents)}
    step = 0
    while env.agents:
        agents = list(env.agents)
        batch = np.stack([observations[a] for a in agents])
        actions = np.asarray(controller.act(batch), dtype=np.float32)
        poses = [infos.get(a, {}).get("pose") for a in agents]
        observations, rewards, _, _, infos = env.step(dict(zip(agents, actions)))
        if writer is not None:
            _append(writer, batch, actions, np.array([index[a] for a in agents]), step,
                    reward=np.array([rewards[a] for a in agents], dtype=np.float64),
                    pose=None if any(p is None for p in poses) else np.stack(poses))
        for agent, reward in rewards.items():
            totals[agent] += float(reward)
        step += 1
    return totals
