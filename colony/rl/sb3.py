"""Stable-Baselines3 on the vector env without glue: a ``VecEnv`` over one :class:`ColonyVectorEnv`.

Importing this module imports stable_baselines3 (and PyTorch); :func:`colony.sb3_vec_env` imports
it only when called, so ``import colony`` never does.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import gymnasium
import numpy as np
from gymnasium.vector import AutoresetMode
from stable_baselines3.common.vec_env.base_vec_env import (
    VecEnv, VecEnvIndices, VecEnvObs, VecEnvStepReturn, VecEnvWrapper, tile_images,
)

from colony.errors import ConfigError
from colony.rl.vector_env import ColonyVectorEnv, vector_env

__all__ = ["ColonySB3VecEnv", "ScaledObservations", "sb3_vec_env"]


class ColonySB3VecEnv(VecEnv):
    """SB3's ``VecEnv`` interface over a same-step-autoreset :class:`ColonyVectorEnv`: one row per robot.

    ``seed(s)`` (which ``PPO(..., seed=s)`` calls) seeds the next ``reset()`` with ``s``: the whole
    run then follows from it, as ``ColonyVectorEnv.reset(seed=s)`` does. A robot's episode ends
    with ``done`` True, its last observation in ``infos[i]["terminal_observation"]`` and
    ``infos[i]["TimeLimit.truncated"]`` True (colony episodes end by truncation only), as SB3's
    own vector envs report it. Rewards are float32, as SB3 stores them.

    With ``render_mode="rgb_array"``, ``get_images()`` gives each robot its world's frame (one
    drawing per world, shared by its robots) and ``render()`` tiles one frame per world, so SB3's
    ``VecVideoRecorder`` records every world side by side.
    """

    def __init__(self, env: ColonyVectorEnv) -> None:
        if env.autoreset_mode is not AutoresetMode.SAME_STEP:
            raise ConfigError("ColonySB3VecEnv needs a vector env with autoreset_mode=AutoresetMode.SAME_STEP")
        self.env = env
        self.render_mode = env.render_mode
        super().__init__(env.num_envs, env.single_observation_space, env.single_action_space)
        self._actions: np.ndarray | None = None

    def reset(self) -> VecEnvObs:
        """First observations of every robot, (N, 7) float32; seeded by the last ``seed()`` call, if any."""
        seed = self._seeds[0]
        observations, _ = self.env.reset(seed=seed, options=self._options[0] or None)
        self._reset_seeds()
        self._reset_options()
        return observations

    def step_async(self, actions: np.ndarray) -> None:
        self._actions = actions

    def step_wait(self) -> VecEnvStepReturn:
        if self._actions is None:
            raise ConfigError("step_wait() without step_async(actions)")
        observations, rewards, terminations, truncations, infos = self.env.step(self._actions)
        self._actions = None
        dones = terminations | truncations
        out: list[dict[str, Any]] = [{} for _ in range(self.num_envs)]
        if dones.any():
            final = infos["final_obs"]
            for i in np.flatnonzero(dones).tolist():
                out[i] = {"terminal_observation": final[i], "TimeLimit.truncated": bool(truncations[i])}
        return observations, rewards.astype(np.float32), dones, out

    def close(self) -> None:
        self.env.close()

    def _indices(self, indices: VecEnvIndices) -> list[int]:
        return list(self._get_indices(indices))

    def get_attr(self, attr_name: str, indices: VecEnvIndices = None) -> list[Any]:
        """The vector env's attribute, once per index (every robot shares one env)."""
        value = getattr(self.env, attr_name)
        return [value for _ in self._indices(indices)]

    def set_attr(self, attr_name: str, value: Any, indices: VecEnvIndices = None) -> None:
        setattr(self.env, attr_name, value)

    def env_method(self, method_name: str, *method_args: Any, indices: VecEnvIndices = None,
                   **method_kwargs: Any) -> list[Any]:
        result = getattr(self.env, method_name)(*method_args, **method_kwargs)
        return [result for _ in self._indices(indices)]

    def env_is_wrapped(self, wrapper_class: type[gymnasium.Wrapper], indices: VecEnvIndices = None) -> list[bool]:
        return [False for _ in self._indices(indices)]

    def _world_frames(self) -> list[np.ndarray] | None:
        if self.render_mode is None:
            return None
        frames = self.env.render(env_index=list(range(self.env.num_worlds)))
        return list(frames) if isinstance(frames, tuple) else None

    def get_images(self) -> Sequence[np.ndarray | None]:
        """Each robot's world's frame (H, W, 3) uint8, world-major; None each without a render mode."""
        frames = self._world_frames()
        if frames is None:
            return [None for _ in range(self.num_envs)]
        return [frames[i // self.env.robots_per_world] for i in range(self.num_envs)]

    def render(self, mode: str | None = None) -> np.ndarray | None:
        """One frame per world, tiled (SB3's ``tile_images``); None (with SB3's warning) without ``rgb_array``."""
        if self.render_mode != "rgb_array" or mode not in (None, "rgb_array"):
            return super().render(mode)
        frames = self._world_frames()
        return tile_images(frames) if frames else None


class ScaledObservations(VecEnvWrapper):
    """Observations (and terminal observations) multiplied by ``scale``: range readings in [0, 1] for a network."""

    def __init__(self, venv: VecEnv, scale: float) -> None:
        space = venv.observation_space
        if not isinstance(space, gymnasium.spaces.Box):
            raise ConfigError(f"ScaledObservations needs a Box observation space, got {space!r}")
        self.scale = np.float32(scale)
        scaled = gymnasium.spaces.Box(space.low * self.scale, space.high * self.scale, space.shape, np.float32)
        super().__init__(venv, observation_space=scaled)

    def reset(self) -> VecEnvObs:
        return np.asarray(self.venv.reset()) * self.scale

    def step_wait(self) -> VecEnvStepReturn:
        observations, rewards, dones, infos = self.venv.step_wait()
        for i in np.flatnonzero(dones).tolist():
            if "terminal_observation" in infos[i]:
                infos[i]["terminal_observation"] = infos[i]["terminal_observation"] * self.scale
        return np.asarray(observations) * self.scale, rewards, dones, infos


def sb3_vec_env(*args: Any, **kwargs: Any) -> ColonySB3VecEnv:
    """:func:`colony.vector_env` (same arguments) behind SB3's ``VecEnv`` interface; see :class:`ColonySB3VecEnv`."""
    if "autoreset_mode" in kwargs:
        raise ConfigError("sb3_vec_env sets autoreset_mode itself (SB3 resets in the same step)")
    return ColonySB3VecEnv(vector_env(*args, autoreset_mode=AutoresetMode.SAME_STEP, **kwargs))


