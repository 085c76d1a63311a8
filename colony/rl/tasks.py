"""The worlds as registered tasks: Gymnasium ids, a batched ``make_vec``, PettingZoo-style constructors by name.

======================  =================  ==========================================================
Gymnasium id            world              PettingZoo-style constructors
======================  =================  ==========================================================
``colony/Maze-v0``      ``maze``           ``colony.maze_v0.parallel_env()``, ``.env()``, ``.vector_env()``
``colony/Aggregate-v0`` ``aggregate``      ``colony.aggregate_v0.parallel_env()``, ...
``colony/Empty-v0``     ``empty``          ``colony.empty_v0.parallel_env()``, ...
======================  =================  ==========================================================

``gymnasium.make(ID)`` gives :class:`RobotEnv`, one robot in a world generated from the reset seed
(the single-agent view of :func:`colony.parallel_env`, same spaces, reward and arguments);
``gymnasium.make_vec(ID, num_envs=N)`` gives the batched :class:`~colony.rl.vector_env.ColonyVectorEnv`
with N robots (``num_worlds=W`` splits them over W worlds), not N copies of :class:`RobotEnv`.
``import colony`` registers the ids; without it, ``gymnasium.make("colony:colony/Maze-v0")`` imports
colony first (Gymnasium 1.x loads no plugins by itself).

Version history:
    v0: initial release.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import gymnasium
import numpy as np
from pettingzoo import AECEnv

from colony.errors import ConfigError
from colony.rl.vector_env import ColonyVectorEnv
from colony.sim.env import ColonyEnv
from colony.sim.env import env as aec_env
from colony.sim.robot import RobotSpec
from colony.sim.world import World
from colony.sim.worldgen import WORLD_NAMES

__all__ = ["NAMESPACE", "RobotEnv", "Task", "TASKS", "aggregate_v0", "empty_v0", "make_vector", "maze_v0",
           "register_tasks", "task_id"]

NAMESPACE = "colony"
"""The Gymnasium namespace of every colony id."""


@dataclass(frozen=True, slots=True)
class Task:
    """One world as a task: its Gymnasium id and its PettingZoo-style constructors (``maze_v0.parallel_env()``)."""

    world: str
    version: int = 0

    @property
    def gym_id(self) -> str:
        """``colony/Maze-v0`` and so on."""
        return f"{NAMESPACE}/{self.world.capitalize()}-v{self.version}"

    @property
    def name(self) -> str:
        """``maze_v0`` and so on, PettingZoo's naming."""
        return f"{self.world}_v{self.version}"

    def parallel_env(self, **kwargs: Any) -> ColonyEnv:
        """:func:`colony.parallel_env` in this world (other arguments as there)."""
        return ColonyEnv(world=self.world, **kwargs)

    def env(self, **kwargs: Any) -> AECEnv:
        """:func:`colony.env`, the AEC form, in this world."""
        return aec_env(world=self.world, **kwargs)

    def vector_env(self, **kwargs: Any) -> ColonyVectorEnv:
        """:func:`colony.vector_env` in this world."""
        return ColonyVectorEnv(world=self.world, **kwargs)


TASKS: dict[str, Task] = {Task(str(w.value)).name: Task(str(w.value)) for w in WORLD_NAMES}
"""Every task by its PettingZoo-style name, one per generated world."""
maze_v0 = TASKS["maze_v0"]
aggregate_v0 = TASKS["aggregate_v0"]
empty_v0 = TASKS["empty_v0"]


def task_id(world: str) -> str | None:
    """The Gymnasium id of a generated world's name (``"maze"`` -> ``colony/Maze-v0``), None for any other."""
    task = TASKS.get(f"{world}_v0")
    return task.gym_id if task is not None else None


class RobotEnv(gymnasium.Env[np.ndarray, np.ndarray]):
    """One robot in a colony world as a Gymnasium ``Env``: what ``gymnasium.make("colony/Maze-v0")`` gives.

    Observations (7,) float32 range readings, actions (2,) float32 wheel speeds, reward, truncation
    after ``max_cycles`` steps (never terminated), infos ``pose`` and ``distance``: those of
    :func:`colony.parallel_env` with one robot, which every argument is passed to.

    Args:
        world: ``"maze"``, ``"aggregate"`` or ``"empty"`` (set by the id).
        world_map: the text of a fixed map (``#`` solid, ``.`` free) to use instead of a generated
            world, as a recording's metadata keeps it (``world_map``); cell side ``cell_size``.
        **kwargs: as :func:`colony.parallel_env` (``world_size``, ``max_cycles``, ``reward``,
            ``render_mode``, ...), but not ``num_robots``; ``robot`` may be a
            :class:`~colony.sim.robot.RobotSpec` or a dict of its fields.
    """

    metadata: dict[str, Any] = {"render_modes": ["human", "rgb_array"], "render_fps": 10}

    def __init__(self, world: str = "maze", *, world_map: str | None = None, **kwargs: Any) -> None:
        if "num_robots" in kwargs:
            raise ConfigError("RobotEnv is one robot; for many use gymnasium.make_vec(id, num_envs=N) or "
                              "colony.parallel_env(num_robots=N)")
        if isinstance(kwargs.get("robot"), Mapping):  # as an env spec's JSON keeps it
            kwargs["robot"] = RobotSpec(**kwargs["robot"])
        source: str | World = world
        if world_map is not None:
            if not isinstance(world_map, str):
                raise ConfigError(f"world_map must be the text of a map, got {type(world_map).__name__}")
            source = World.from_text(world_map, cell_size=float(kwargs.get("cell_size", 1.0)), name=world)
        self._env = ColonyEnv(world=source, num_robots=1, **kwargs)
        self.render_mode = self._env.render_mode
        self.observation_space = self._env.observation_space("robot_0")
        self.action_space = self._env.action_space("robot_0")

    @property
    def unwrapped_parallel(self) -> ColonyEnv:
        """The one-robot :func:`colony.parallel_env` behind this env."""
        return self._env

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None) -> tuple[np.ndarray, dict]:
        """First observation and info; ``seed`` fixes the world, the pose and the noise, as in ``parallel_env``
        (``options={"poses": (1, 3)}`` places the robot)."""
        super().reset(seed=seed)
        observations, infos = self._env.reset(seed=seed, options=options)
        return observations["robot_0"], infos["robot_0"]

    def step(self, action: Any) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        """One step of the robot: observation, reward, terminated (never), truncated, info."""
        observations, rewards, terminations, truncations, infos = self._env.step({"robot_0": action})
        return (observations["robot_0"], rewards["robot_0"], terminations["robot_0"], truncations["robot_0"],
                infos["robot_0"])

    def render(self) -> np.ndarray | None:
        """The current frame (``rgb_array``) or a window (``human``), as ``parallel_env.render``."""
        return self._env.render()

    def close(self) -> None:
        """Close the env; ``reset`` and ``step`` then refuse."""
        self._env.close()


def make_vector(num_envs: int = 1, *, num_worlds: int = 1, **kwargs: Any) -> ColonyVectorEnv:
    """``gymnasium.make_vec(id, num_envs=N)``: :class:`ColonyVectorEnv` of N robots over ``num_worlds`` worlds.

    Raises:
        ConfigError: ``num_envs`` is not a multiple of ``num_worlds``.
    """
    if isinstance(num_envs, bool) or not isinstance(num_envs, (int, np.integer)) or num_envs < 1:
        raise ConfigError(f"num_envs must be a positive integer, got {num_envs!r}")
    if isinstance(num_worlds, bool) or not isinstance(num_worlds, (int, np.integer)) or num_worlds < 1 \
            or num_envs % num_worlds:
        raise ConfigError(f"num_envs = {num_envs} robots cannot be split evenly over num_worlds = {num_worlds!r}; "
                          "give a num_worlds that divides num_envs")
    kwargs.pop("max_episode_steps", None)  # gymnasium adds the spec's; episodes are max_cycles long
    return ColonyVectorEnv(num_robots=int(num_envs) // int(num_worlds), num_worlds=int(num_worlds), **kwargs)


def register_tasks() -> None:
    """Register every task's Gymnasium id (once; calling again changes nothing)."""
    for task in TASKS.values():
        if task.gym_id in gymnasium.registry:
            continue
        gymnasium.register(
            id=task.gym_id,
            entry_point="colony.rl.tasks:RobotEnv",
            vector_entry_point="colony.rl.tasks:make_vector",
            kwargs={"world": task.world},
            disable_env_checker=False,
        )

