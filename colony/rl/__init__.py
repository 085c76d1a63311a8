"""Reinforcement learning at the core's speed: a Gymnasium vector env over the batched core, SB3 on it.

:func:`vector_env` (:mod:`colony.rl.vector_env`) is a Gymnasium ``VectorEnv`` with one
sub-environment per robot; :func:`sb3_vec_env` (:mod:`colony.rl.sb3`) puts it behind
Stable-Baselines3's ``VecEnv`` interface, importing stable_baselines3 only when called;
:mod:`colony.rl.ppo` trains the study's ``ppo`` learner on it; :mod:`colony.rl.tasks` registers
the worlds as Gymnasium ids (``gymnasium.make("colony/Maze-v0")``, ``make_vec``) and names them
PettingZoo's way (``colony.maze_v0.parallel_env()``). Both SB3 modules need the
``rl`` extra (``pip install -e '.[rl]'`` in a checkout).
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

from colony.errors import MissingExtraError, install_hint
from colony.rl.tasks import TASKS, aggregate_v0, empty_v0, maze_v0, register_tasks
from colony.rl.vector_env import ColonyVectorEnv, vector_env

if TYPE_CHECKING:
    from colony.rl.sb3 import ColonySB3VecEnv

__all__ = ["ColonyVectorEnv", "TASKS", "aggregate_v0", "empty_v0", "maze_v0", "require_rl_extra", "sb3_vec_env",
           "vector_env"]

register_tasks()  # gymnasium.make("colony/Maze-v0") once colony is imported (colony.rl.tasks)

RL_EXTRA = install_hint("rl")


def require_rl_extra(feature: str) -> None:
    """Refuse ``feature`` unless Stable-Baselines3 (the ``rl`` extra) imports."""
    try:
        import stable_baselines3  # noqa: F401
    except ImportError as err:
        raise MissingExtraError(f"{feature} needs Stable-Baselines3 and PyTorch: {RL_EXTRA} ({err})") from err


def sb3_vec_env(*args: Any, **kwargs: Any) -> ColonySB3VecEnv:
    """:func:`vector_env` (same arguments) as a Stable-Baselines3 ``VecEnv``: ``PPO("MlpPolicy", sb3_vec_env(), seed=0)``.

    Every robot is one of SB3's envs; ``seed=`` seeds the first reset and so the whole run. Needs
    the ``rl`` extra; see :class:`colony.rl.sb3.ColonySB3VecEnv`.

    Raises:
        MissingExtraError: Stable-Baselines3 is not installed.
    """
    require_rl_extra("colony.sb3_vec_env")
    from colony.rl.sb3 import sb3_vec_env as make

    return make(*args, **kwargs)
