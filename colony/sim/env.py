"""The colony as a PettingZoo parallel environment (``colony_v0``).

:func:`parallel_env` (also ``colony.parallel_env``) documents the agents, the observation and
action spaces with their units, the reward, the infos, ``reset`` options, render modes and
every argument; ``help(colony.parallel_env)`` shows it. :func:`env` is the AEC form.

Version history:
    v0: initial release.
"""

from __future__ import annotations

import inspect
import os
from collections.abc import Mapping
from typing import Any

import gymnasium
import numpy as np
from gymnasium.utils import seeding
from numpy.typing import NDArray
from pettingzoo import AECEnv, ParallelEnv
from pettingzoo.utils import parallel_to_aec

from colony.sim import render
from colony import validate
from colony.errors import ConfigError
from colony.sim.agents import action_array, robot_spaces
from colony.sim.rewards import Reward, StepReward
from colony.sim.robot import RobotSpec
from colony.sim.robot_model import draw_models, per_robot
from colony.memory import check_memory
from colony.sim.swarm import Swarm, as_poses, check_separation, random_poses, robot_memory
from colony.sim.world import World
from colony.sim.worldgen import DEFAULT_WORLD_SIZE, MIN_WORLD_SIZE, WORLD_NAMES, resolve_world

__all__ = ["ColonyEnv", "Observation", "StepResult", "env", "parallel_env"]


Observation = NDArray[np.float32]
"""One robot's range readings, (7,) float32, world units."""

StepResult = tuple[
    dict[str, Observation], dict[str, float], dict[str, bool], dict[str, bool], dict[str, dict[str, Any]]
]
"""What :meth:`ColonyEnv.step` returns: observations, rewards, terminations, truncations, infos."""


class ColonyEnv(ParallelEnv[str, Observation, NDArray[np.float32]]):
    """A robot colony as a PettingZoo ``ParallelEnv`` (``colony_v0``).

    n robots wander an m-by-m grid world under the paper's step rule (Nelson, Grant & Lee,
    Section II): each step every robot senses, acts, and moves unless its next position lies
    in a solid cell; no step is longer than a cell.

    Agents: ``robot_0`` ... ``robot_{n-1}``; all act every step.

    Observation space: ``Box(0, max_range, (7,), float32)`` per agent, range readings in world
    units (cells unless ``cell_size`` says otherwise); sensor i looks ``-45 + 15 i`` degrees off
    the heading (sensor 0 right-forward, sensor 6 left-forward), exact distance to the first
    solid cell, capped at ``max_range`` (5 cells by default).

    Action space: ``Box(-max_wheel_speed, max_wheel_speed, (2,), float32)`` per agent, the left
    and right wheel speeds in world units per second (2 by default). Values beyond the limit are
    clipped; NaN, infinity, a wrong shape or a missing agent raise :class:`~colony.errors.ActionError`.

    Reward (``reward=``, :mod:`colony.sim.rewards`, the same terms as ``colony evolve``'s fitnesses):
    ``"distance"`` (default), the path length the robot travelled in the step, world units (0 when
    the move was refused); ``"coverage"``, 1 when the step ends in a cell the robot has not been in
    this episode, else 0 (an episode's return + 1 is the cells visited); ``"floreano"``, Floreano and
    Mondada's ``V (1 - sqrt(dv)) (1 - i)`` of the step's wheel speeds and the readings they were
    chosen on, in [-1, 1]. Terminations: never. Truncations: all agents after ``max_cycles`` steps.

    Infos, per agent: ``"pose"`` (3,) float64 ``x, y, heading`` (world units, radians,
    counter-clockwise from +x); ``"distance"`` float, path length so far this episode.

    ``state()``: (3n,) float32, every pose ``x0, y0, h0, x1, ...``; ``state_space`` bounds it.

    ``reset(seed=None, options=None)``: ``seed`` fixes the generated world, the starting poses
    and the sensor noise; ``options={"poses": array (n, 3)}`` places the robots exactly (x, y,
    heading; in free cells, and two radii apart when ``interact``); other keys are ignored.

    Render modes: ``None``; ``"rgb_array"`` (``render()`` returns an (H, W, 3) uint8 frame);
    ``"human"`` (a matplotlib window, redrawn every step). A frame shows the walls, each robot
    with its heading, rays, id (its agent index) and the last ``TRAIL_STEPS`` steps of its path,
    and the step in the top-left corner.

    Args:
        world: ``"maze"``, ``"aggregate"``, ``"empty"`` (generated from the reset seed), a
            :class:`~colony.sim.world.World`, or the path of a text map (``#`` solid, ``.`` free).
        num_robots: n, the number of robots (>= 1).
        world_size: side m of a generated world, in cells (>= 3, ``MIN_WORLD_SIZE``; default 40).
        max_cycles: steps before truncation (>= 1).
        render_mode: ``None``, ``"rgb_array"`` or ``"human"``.
        interact: robots are discs that block each other and show up on each other's sensors.
        sensor_noise: standard deviation of Gaussian range noise, world units (>= 0).
        robot: the robot's geometry and limits (:class:`~colony.sim.robot.RobotSpec`: wheel base,
            speed limit, sensors, time step ``dt`` = 0.1 s by default).
        world_params: extra arguments for the world generator (e.g. ``{"density": 0.2}``).
        cell_size: side of one cell, in world units.
        reward: ``"distance"``, ``"coverage"`` or ``"floreano"`` (see Reward above).
        robot_model: how the robots depart from the ideal one: a preset name (``"ideal"``, ``"worn"``,
            ``"ir-sensors"``), a robot model TOML path, a :class:`~colony.sim.robot_model.RobotModel` or
            distribution, or a list of n of these (one per robot); default ideal (the results of the
            ideal simulator, bit for bit). Noise and dropouts are drawn from the reset seed.
        randomise_robot_model: every reset draws each robot's model from the model's standard errors
            (domain randomisation), from the reset seed's generator.

    Raises:
        ConfigError: an argument out of range; the message names it and the allowed values.

    Example:

        >>> import numpy as np
        >>> import colony
        >>> from colony.controllers import RuleController
        >>> env = colony.parallel_env(world="maze", num_robots=10, max_cycles=1000)
        >>> observations, infos = env.reset(seed=0)
        >>> rule = RuleController()
        >>> while env.agents:
        ...     actions = dict(zip(env.agents, rule.act(np.stack([observations[a] for a in env.agents]))))
        ...     observations, rewards, terminations, truncations, infos = env.step(actions)
        >>> len(truncations), all(truncations.values())
        (10, True)
    """

    metadata: dict[str, Any] = {
        "name": "colony_v0",
        "render_modes": ["human", "rgb_array"],
        "render_fps": 10,
        "is_parallelizable": True,
    }

    def __init__(
        self,
        world: str | os.PathLike[str] | World = "maze",
        num_robots: int = 10,
        world_size: int = DEFAULT_WORLD_SIZE,
        max_cycles: int = 1000,
        render_mode: str | None = None,
        interact: bool = False,
        sensor_noise: float = 0.0,
        robot: RobotSpec | None = None,
        world_params: Mapping[str, Any] | None = None,
        cell_size: float = 1.0,
        reward: Reward | str = Reward.DISTANCE,
        *,
        robot_model: Any = None,
        randomise_robot_model: bool = False,
    ) -> None:
        num_robots = validate.integer(num_robots, "num_robots", low=1)
        # Each agent has a name, two spaces and dict entries (about 1.6 kB measured), beside the core's arrays.
        check_memory(int(num_robots) * 2048 + robot_memory(num_robots), f"{num_robots} agents")
        max_cycles = validate.integer(max_cycles, "max_cycles", low=1)
        if render_mode is not None:
            validate.choice(render_mode, "render_mode", self.metadata["render_modes"])
        sensor_noise = validate.real(sensor_noise, "sensor_noise", low=0)
        world_size = validate.integer(world_size, "world_size", low=MIN_WORLD_SIZE)
        interact = validate.flag(interact, "interact")
        cell_size = validate.real(cell_size, "cell_size", above=0)
        self.reward = validate.choice(reward, "reward", Reward)
        if robot is not None and not isinstance(robot, RobotSpec):
            raise ConfigError(f"robot = {robot!r}: allowed is None or a colony.sim.robot.RobotSpec")
        if world_params is not None and not isinstance(world_params, Mapping):
            raise ConfigError(f"world_params = {world_params!r}: allowed is None or a dict such as {{'density': 0.2}}")
        self.robot = robot if robot is not None else RobotSpec()
        self.world_source = world
        self.world_size = int(world_size)
        self.world_params = dict(world_params or {})
        self.cell_size = float(cell_size)
        self.max_cycles = int(max_cycles)
        self.render_mode = render_mode
        self.interact = bool(interact)
        self.sensor_noise = float(sensor_noise)
        self.robot_models = per_robot(robot_model, int(num_robots), step_s=self.robot.dt)
        self.randomise_robot_model = validate.flag(randomise_robot_model, "randomise_robot_model")
        self.possible_agents = [f"robot_{i}" for i in range(int(num_robots))]
        self._observation_spaces, self._action_spaces = robot_spaces(self.robot, self.possible_agents)
        self.agents: list[str] = []
        self._live: frozenset[str] = frozenset()
        # A fixed world is resolved now so bad paths fail at construction.
        self.world: World | None = None
        if not (isinstance(world, str) and world in WORLD_NAMES):
            self.world = resolve_world(world, cell_size=self.cell_size)
        else:
            # Generate once now so a bad world_size or world_params fails here, not at reset.
            resolve_world(world, size=self.world_size, seed=0, cell_size=self.cell_size, params=self.world_params)
        self.robot.check_world(self.world.cell_size if self.world else self.cell_size)
        self._swarm: Swarm | None = None
        self._readings: np.ndarray | None = None
        self._np_random: np.random.Generator | None = None
        self._cycle = 0
        self._distance = np.zeros(num_robots, dtype=np.float64)
        self._window: tuple[Any, Any] | None = None
        self._reward: StepReward | None = None
        self._trails: render.Trails | None = None
        self._closed = False
        extent = self.world.width if self.world else self.world_size * self.cell_size
        extent_y = self.world.height if self.world else self.world_size * self.cell_size
        low = np.tile(np.array([0.0, 0.0, -np.pi], dtype=np.float32), num_robots)
        high = np.tile(np.array([extent, extent_y, np.pi], dtype=np.float32), num_robots)
        self.state_space = gymnasium.spaces.Box(low, high, dtype=np.float32)

    def observation_space(self, agent: str) -> gymnasium.spaces.Box[np.float32]:
        """Range readings of one robot, ``Box(0, max_range, (S,), float32)``; the same object every call."""
        return self._observation_spaces[agent]

    def action_space(self, agent: str) -> gymnasium.spaces.Box[np.float32]:
        """Wheel speeds of one robot, ``Box(-max, max, (2,), float32)``: left, right; the same object every call."""
        return self._action_spaces[agent]

    @property
    def cycle(self) -> int:
        """Steps taken in this episode: the step a frame shows."""
        return self._cycle

    @property
    def swarm(self) -> Swarm:
        """The batched simulator core behind this env (after ``reset``)."""
        if self._swarm is None:
            raise ConfigError("the environment has not been reset; call reset() first")
        return self._swarm

    def reset(
        self, seed: int | None = None, options: Mapping[str, Any] | None = None
    ) -> tuple[dict[str, np.ndarray], dict[str, dict[str, Any]]]:
        """Start an episode; ``seed`` fixes the world (if generated), the poses and the noise."""
        self._check_open()
        seed = validate.seed(seed)
        options = validate.reset_options(options)
        if seed is not None or self._np_random is None:
            self._np_random, _ = seeding.np_random(seed)
            world_seed = int(self._np_random.integers(2**63))
            if isinstance(self.world_source, str) and self.world_source in WORLD_NAMES:
                self.world = resolve_world(
                    self.world_source,
                    size=self.world_size,
                    seed=world_seed,
                    cell_size=self.cell_size,
                    params=self.world_params,
                )
        rng = self._np_random
        world = self.world
        if world is None:  # unreachable: a named world is generated above, any other at construction
            raise ConfigError("no world to reset into")
        n = len(self.possible_agents)
        poses = options.get("poses")
        if poses is None:
            separation = 2 * self.robot.radius if self.interact else 0.0
            poses = random_poses(world, n, rng, min_separation=separation)
        else:
            poses = as_poses(poses, world, name="options['poses']", count=n)
            if self.interact:
                try:
                    check_separation(poses, self.robot.radius, label="robot_{}")
                except ConfigError as err:
                    raise ConfigError(f"options['poses'] place {err}") from None
        self._swarm = Swarm(
            world,
            poses,
            self.robot,
            interact=self.interact,
            sensor_noise=self.sensor_noise,
            rng=rng,
            robot_model=draw_models(self.robot_models, rng, self.randomise_robot_model),
        )
        self.agents = self.possible_agents[:]
        self._live = frozenset(self.agents)
        self._cycle = 0
        self._distance = np.zeros(n, dtype=np.float64)
        self._readings = self._swarm.sense()
        self._reward = StepReward(self.reward, world, self._swarm.poses, self.robot)
        if self.render_mode is not None:
            self._trails = render.Trails(n)
            self._trails.clear(self._swarm.poses)
        if self.render_mode == "human":
            self.render()
        return dict(zip(self.agents, self._readings)), self._infos()

    def _infos(self) -> dict[str, dict[str, Any]]:
        poses = self.swarm.poses.copy()
        return {
            agent: {"pose": pose, "distance": dist}
            for agent, pose, dist in zip(self.agents, poses, self._distance.tolist())
        }

    def step(self, actions: Mapping[str, Any]) -> StepResult:
        """Advance every robot one step: ``(observations, rewards, terminations, truncations, infos)``.

        ``actions`` maps every live agent to its ``(left, right)`` wheel speeds; see :func:`parallel_env`.
        """
        self._check_open()
        if self._swarm is None or self._reward is None or self._readings is None:
            raise ConfigError("the environment has not been reset; call reset() first")
        if not self.agents:
            raise ConfigError("the episode is over (all agents truncated); call reset()")
        swarm = self.swarm
        chosen = action_array(actions, self.agents, self._live)
        sensed = self._readings
        travelled = swarm.step(chosen)
        self._distance += travelled
        self._cycle += 1
        self._readings = swarm.sense()
        agents = self.agents
        observations = dict(zip(agents, self._readings))
        rewards = dict(zip(agents, self._reward(chosen, sensed, travelled, swarm.poses).tolist()))
        infos = self._infos()
        if self._trails is not None:
            self._trails.add(swarm.poses)
        terminations = dict.fromkeys(agents, False)
        truncations = dict.fromkeys(agents, self._cycle >= self.max_cycles)
        if self._cycle >= self.max_cycles:
            self.agents = []
            self._live = frozenset()
        if self.render_mode == "human":
            self.render()
        return observations, rewards, terminations, truncations, infos

    def state(self) -> np.ndarray:
        """(3n,) float32 every robot's pose, ``x0, y0, heading0, x1, ...``."""
        return self.swarm.poses.astype(np.float32).ravel()

    def render(self) -> np.ndarray | None:
        """The current frame; ``rgb_array`` returns it, ``human`` shows it in a window."""
        if self.render_mode is None:
            gymnasium.logger.warn("render() called with render_mode=None; pass render_mode='rgb_array'")
            return None
        if self.world is None or self._swarm is None:
            raise ConfigError("the environment has not been reset; call reset() first")
        frame = render.draw_frame(self.world, self._swarm.poses, self._readings, self.robot,
                                  trails=self._trails.paths() if self._trails is not None else None,
                                  labels=[str(i) for i in range(len(self.possible_agents))],
                                  caption=f"step {self._cycle}")
        if self.render_mode == "rgb_array":
            return frame
        self._show(frame)
        return None

    def _show(self, frame: np.ndarray) -> None:
        import matplotlib.pyplot as plt

        if self._window is None:
            plt.ion()
            figure, axes = plt.subplots()
            axes.set_axis_off()
            self._window = (figure, axes.imshow(frame))
        else:
            self._window[1].set_data(frame)
        self._window[0].canvas.draw_idle()
        plt.pause(1.0 / self.metadata["render_fps"])

    def _check_open(self) -> None:
        if self._closed:
            raise ConfigError("the environment is closed; make a new one (colony.parallel_env(...)) to run again")

    def close(self) -> None:
        """Close the render window, if any; ``reset`` and ``step`` then refuse (safe to call twice)."""
        self._closed = True
        if self._window is not None:
            import matplotlib.pyplot as plt

            plt.close(self._window[0])
            self._window = None


parallel_env = ColonyEnv
"""``colony.parallel_env(...)``: the robot colony as a PettingZoo ``ParallelEnv``; ``help(parallel_env)`` tells all."""


def env(*args: Any, **kwargs: Any) -> AECEnv[str, NDArray[np.float32], NDArray[np.float32]]:
    """The robot colony as a PettingZoo AEC env: PettingZoo's ``parallel_to_aec`` of :func:`parallel_env`.

    Same arguments, agents, spaces, rewards and infos as :func:`parallel_env` (see its help);
    agents act in turn, ``robot_0`` first, and the world steps once all have acted.
    """
    return parallel_to_aec(ColonyEnv(*args, **kwargs))


# help(env) shows the env's own arguments.
env.__signature__ = inspect.signature(ColonyEnv).replace(  # type: ignore[attr-defined]
    return_annotation=inspect.signature(env).return_annotation
)
