"""The colony as a Gymnasium ``VectorEnv`` over the batched core: one sub-environment per robot.

:class:`ColonyVectorEnv` (also ``colony.vector_env``) documents the spaces, the autoreset semantics,
seeding and every argument; ``help(colony.vector_env)`` shows it. The physics, the reward and
the truncation are those of :func:`colony.parallel_env`, run by the same :class:`~colony.sim.swarm.Swarm`,
without a dict per step: observations, actions and rewards stay (N, ...) arrays throughout.
"""

from __future__ import annotations

import os
from collections.abc import Mapping
from typing import Any

import gymnasium
import numpy as np
from gymnasium.utils import seeding
from gymnasium.vector import AutoresetMode
from gymnasium.vector.utils import batch_space

from colony import validate
from colony.errors import ActionError, ConfigError
from colony.memory import check_memory
from colony.sim.agents import robot_spaces
from colony.sim.env import ColonyEnv
from colony.sim.robot import RobotSpec
from colony.sim.robot_model import draw_models, per_robot
from colony.sim.swarm import Swarm, check_separation, random_poses, robot_memory
from colony.sim.world import World
from colony.sim.worldgen import DEFAULT_WORLD_SIZE, WORLD_NAMES, resolve_world

__all__ = ["ColonyVectorEnv", "vector_env"]

_MODES = (AutoresetMode.NEXT_STEP, AutoresetMode.SAME_STEP)


def _positive(name: str, value: object) -> int:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 1:
        raise ConfigError(f"{name} must be a positive integer, got {value!r}")
    return int(value)


class ColonyVectorEnv(gymnasium.vector.VectorEnv):
    """The colony as a Gymnasium ``VectorEnv``: every robot is one sub-environment.

    ``num_worlds`` worlds of ``num_robots`` robots each, N = ``num_worlds * num_robots`` rows,
    world-major (row ``k * num_robots + i`` is robot i of world k). The physics, the reward and
    the truncation are those of :func:`colony.parallel_env` (same arguments), stepped by one
    :class:`~colony.sim.swarm.Swarm` per world; robots of different worlds never meet.

    Spaces: ``single_observation_space`` ``Box(0, max_range, (7,), float32)``, range readings in
    world units; ``single_action_space`` ``Box(-max_wheel_speed, max_wheel_speed, (2,), float32)``,
    left and right wheel speeds in world units per second (clipped; NaN or infinity raise
    :class:`~colony.errors.ActionError`). ``step`` takes (N, 2) actions and returns observations
    (N, 7) float32, rewards (N,) float64 (path length travelled in the step, world units),
    terminations (N,) bool (never), truncations (N,) bool (every robot of a world after
    ``max_cycles`` steps) and infos ``{"pose": (N, 3) float64, "distance": (N,) float64}``, each
    with its Gymnasium mask (``"_pose"``, ``"_distance"``).

    Autoreset (Gymnasium 1.x, ``metadata["autoreset_mode"]``):
        ``AutoresetMode.NEXT_STEP`` (default, as Gymnasium's own vector envs): the step that
        truncates a world returns its last observations with ``truncations`` True; the next
        ``step`` ignores that world's actions, starts its next episode and returns the first
        observations, reward 0 and truncation False.
        ``AutoresetMode.SAME_STEP``: the truncating step already returns the next episode's first
        observations; the last ones are in ``infos["final_obs"]`` (object array of (7,) rows, None
        elsewhere) and ``infos["final_info"]``, with masks ``"_final_obs"`` and ``"_final_info"``.

    Seeding: ``reset(seed=s)`` seeds one ``numpy.random.Generator`` that draws, in order, every
    generated world's layout, then every world's starting poses, then sensor noise and the poses
    of later episodes; the same seed gives the same run, bit for bit. A later episode keeps its
    world's layout (as ``parallel_env.reset()`` without a seed does) unless ``fresh_layouts``. With
    one world, ``reset(seed=s)`` gives the same world and poses as ``parallel_env(...).reset(seed=s)``.
    ``reset(options={"poses": (N, 3)})`` places every robot exactly (x, y, heading; free cells).

    Args:
        world: ``"maze"``, ``"aggregate"``, ``"empty"`` (generated from the seed), a
            :class:`~colony.sim.world.World` or a text map path (the same in every world).
        num_robots: robots per world (>= 1).
        num_worlds: independent worlds in the vector env (>= 1).
        world_size, max_cycles, interact, sensor_noise, robot, world_params, cell_size: as
            :func:`colony.parallel_env`.
        autoreset_mode: ``AutoresetMode.NEXT_STEP`` or ``AutoresetMode.SAME_STEP`` (or their values).
        fresh_layouts: a generated world gets a new layout at every autoreset (from the same generator).
        robot_model: as :func:`colony.parallel_env`; a list gives one per robot of the N rows (world-major).
        randomise_robot_model: every episode of a world draws its robots' models from the model's
            standard errors (domain randomisation), from the same generator.

    Raises:
        ConfigError: an argument out of range; the message names it and the allowed values.

    Example:

        >>> import colony
        >>> from colony.controllers import RuleController
        >>> envs = colony.vector_env(world="maze", num_robots=1000, max_cycles=1000)
        >>> observations, infos = envs.reset(seed=0)
        >>> rule = RuleController()
        >>> for _ in range(100):
        ...     observations, rewards, terminations, truncations, infos = envs.step(rule.act(observations))
        >>> observations.shape, rewards.shape, bool(truncations.any())
        ((1000, 7), (1000,), False)
    """

    metadata: dict[str, Any] = {"autoreset_mode": AutoresetMode.NEXT_STEP, "render_modes": []}

    def __init__(
        self,
        world: str | os.PathLike[str] | World = "maze",
        num_robots: int = 10,
        *,
        num_worlds: int = 1,
        world_size: int = DEFAULT_WORLD_SIZE,
        max_cycles: int = 1000,
        interact: bool = False,
        sensor_noise: float = 0.0,
        robot: RobotSpec | None = None,
        world_params: Mapping[str, Any] | None = None,
        cell_size: float = 1.0,
        autoreset_mode: AutoresetMode | str = AutoresetMode.NEXT_STEP,
        fresh_layouts: bool = False,
        robot_model: Any = None,
        randomise_robot_model: bool = False,
    ) -> None:
        self.robots_per_world = _positive("num_robots", num_robots)
        self.num_worlds = _positive("num_worlds", num_worlds)
        self.num_envs = self.robots_per_world * self.num_worlds
        check_memory(robot_memory(self.num_envs) * 2, f"{self.num_envs} robots")
        try:
            mode = AutoresetMode(autoreset_mode)
        except ValueError:
            mode = None
        if mode not in _MODES:
            raise ConfigError(
                f"autoreset_mode must be AutoresetMode.NEXT_STEP or AutoresetMode.SAME_STEP, got {autoreset_mode!r}"
            )
        self.autoreset_mode = mode
        self.metadata = {**type(self).metadata, "autoreset_mode": mode}
        # One robot's parallel_env checks every other setting exactly as parallel_env does, and
        # resolves a fixed world (a map path, a World) once.
        self._settings = ColonyEnv(
            world=world, num_robots=1, world_size=world_size, max_cycles=max_cycles, interact=interact,
            sensor_noise=sensor_noise, robot=robot, world_params=world_params, cell_size=cell_size,
        )
        self.robot = self._settings.robot
        self.max_cycles = self._settings.max_cycles
        self.interact = self._settings.interact
        self.sensor_noise = self._settings.sensor_noise
        self.fresh_layouts = bool(fresh_layouts)
        self.robot_models = per_robot(robot_model, self.num_envs)
        self.randomise_robot_model = validate.flag(randomise_robot_model, "randomise_robot_model")
        self._generated = isinstance(world, str) and world in WORLD_NAMES
        observations, actions = robot_spaces(self.robot, ["robot"])
        self.single_observation_space = observations["robot"]
        self.single_action_space = actions["robot"]
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self.action_space = batch_space(self.single_action_space, self.num_envs)
        self.worlds: list[World] = []
        self._swarms: list[Swarm] = []
        self._cycle = np.zeros(self.num_worlds, dtype=np.int64)
        self._distance = np.zeros(self.num_envs, dtype=np.float64)
        self._pending = np.zeros(self.num_worlds, dtype=bool)
        self._all = np.ones(self.num_envs, dtype=bool)

    @property
    def poses(self) -> np.ndarray:
        """(N, 3) float64 every robot's pose, world-major (robot ``k * num_robots + i`` is robot i of world k)."""
        if not self._swarms:
            raise ConfigError("the environment has not been reset; call reset() first")
        if len(self._swarms) == 1:
            return self._swarms[0].poses.copy()
        return np.concatenate([swarm.poses for swarm in self._swarms])

    def _rows(self, k: int) -> slice:
        return slice(k * self.robots_per_world, (k + 1) * self.robots_per_world)

    def _new_world(self, rng: np.random.Generator) -> World:
        s = self._settings
        return resolve_world(s.world_source, size=s.world_size, seed=int(rng.integers(2**63)),
                             cell_size=s.cell_size, params=s.world_params)

    def _start(self, k: int, poses: np.ndarray | None) -> np.ndarray:
        """Start world k's episode (from ``poses``, or drawn); returns its first readings."""
        rng = self.np_random
        if poses is None:
            separation = 2 * self.robot.radius if self.interact else 0.0
            poses = random_poses(self.worlds[k], self.robots_per_world, rng, min_separation=separation)
        models = draw_models(self.robot_models[self._rows(k)], rng, self.randomise_robot_model)
        swarm = Swarm(self.worlds[k], poses, self.robot, interact=self.interact, sensor_noise=self.sensor_noise,
                      rng=rng, robot_model=models)
        if k < len(self._swarms):
            self._swarms[k] = swarm
        else:
            self._swarms.append(swarm)
        self._cycle[k] = 0
        self._distance[self._rows(k)] = 0.0
        self._pending[k] = False
        return swarm.sense()

    def reset(
        self, *, seed: int | None = None, options: Mapping[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        """Start every world's episode: (N, 7) float32 observations and infos; see :func:`vector_env`."""
        seed = validate.seed(seed)
        options = validate.reset_options(options)
        first = self._np_random is None
        if seed is not None or first:
            self._np_random, self._np_random_seed = seeding.np_random(seed)
            rng = self._np_random
            fixed = self._settings.world
            self.worlds = [fixed if fixed is not None else self._new_world(rng) for _ in range(self.num_worlds)]
        given = self._given_poses(options.get("poses"))
        self._swarms = []
        readings = [self._start(k, None if given is None else given[self._rows(k)]) for k in range(self.num_worlds)]
        return self._stack(readings), self._infos()

    def _given_poses(self, poses: Any) -> np.ndarray | None:
        if poses is None:
            return None
        try:
            array = np.asarray(poses)
        except (TypeError, ValueError):  # ragged rows
            array = np.asarray(poses, dtype=object)
        if array.dtype.kind not in "iuf":
            raise ConfigError(f"options['poses'] must be numbers (x, y in world units, heading in radians); got {poses!r}")
        if array.shape != (self.num_envs, 3):
            raise ConfigError(f"options['poses'] must have shape ({self.num_envs}, 3), world-major; got {array.shape}")
        array = array.astype(np.float64)
        if self.interact:
            for k in range(self.num_worlds):
                try:
                    check_separation(array[self._rows(k)], self.robot.radius, label=f"world {k} robot {{}}")
                except ConfigError as err:
                    raise ConfigError(f"options['poses'] place {err}") from None
        return array

    def _stack(self, readings: list[np.ndarray]) -> np.ndarray:
        return readings[0] if len(readings) == 1 else np.concatenate(readings)

    def _infos(self) -> dict[str, Any]:
        return {"pose": self.poses, "_pose": self._all.copy(), "distance": self._distance.copy(),
                "_distance": self._all.copy()}

    def step(self, actions: Any) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, dict[str, Any]]:
        """Advance every robot one step: ``(observations, rewards, terminations, truncations, infos)``.

        ``actions``: (N, 2) wheel speeds ``left, right``, world units per second, clipped to the limit.

        Raises:
            ActionError: a wrong shape, or a value that is NaN, infinite or not a number.
            ConfigError: ``step`` before ``reset``.
        """
        if not self._swarms:
            raise ConfigError("the environment has not been reset; call reset() first")
        shape = np.shape(actions)
        if shape != (self.num_envs, 2):
            raise ActionError(
                f"actions must have shape ({self.num_envs}, 2): (left, right) wheel speeds of every robot, "
                f"world-major; got {shape}"
            )
        rewards = np.zeros(self.num_envs, dtype=np.float64)
        truncations = np.zeros(self.num_envs, dtype=bool)
        readings = []
        final: list[tuple[int, np.ndarray, np.ndarray, np.ndarray]] = []
        for k, swarm in enumerate(self._swarms):
            rows = self._rows(k)
            if self._pending[k]:  # next-step autoreset: this step starts world k's next episode
                readings.append(self._autoreset(k))
                continue
            rewards[rows] = swarm.step(actions[rows] if self.num_worlds > 1 else actions)
            self._distance[rows] += rewards[rows]
            self._cycle[k] += 1
            observed = swarm.sense()
            if self._cycle[k] >= self.max_cycles:
                truncations[rows] = True
                if self.autoreset_mode is AutoresetMode.SAME_STEP:
                    final.append((k, observed, swarm.poses.copy(), self._distance[rows].copy()))
                    observed = self._autoreset(k)
                else:
                    self._pending[k] = True
            readings.append(observed)
        infos = self._infos()
        if final:
            self._add_final(infos, final)
        return self._stack(readings), rewards, np.zeros(self.num_envs, dtype=bool), truncations, infos

    def _autoreset(self, k: int) -> np.ndarray:
        if self.fresh_layouts and self._generated:
            self.worlds[k] = self._new_world(self.np_random)
        return self._start(k, None)

    def _add_final(self, infos: dict[str, Any], final: list[tuple[int, np.ndarray, np.ndarray, np.ndarray]]) -> None:
        """Gymnasium's same-step keys: ``final_obs`` (object array of (7,) rows), ``final_info`` and masks."""
        mask = np.zeros(self.num_envs, dtype=bool)
        final_obs = np.full(self.num_envs, None, dtype=object)
        pose = np.zeros((self.num_envs, 3))
        distance = np.zeros(self.num_envs)
        for k, observed, poses, travelled in final:
            rows = self._rows(k)
            mask[rows] = True
            final_obs[rows] = list(observed)
            pose[rows] = poses
            distance[rows] = travelled
        infos["final_obs"], infos["_final_obs"] = final_obs, mask
        infos["final_info"] = {"pose": pose, "_pose": mask.copy(), "distance": distance, "_distance": mask.copy()}
        infos["_final_info"] = mask.copy()


vector_env = ColonyVectorEnv
"""``colony.vector_env``: the class itself, as ``colony.parallel_env`` is :class:`~colony.sim.env.ColonyEnv`."""
