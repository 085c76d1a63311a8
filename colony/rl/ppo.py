"""The study's ``ppo`` learner: Stable-Baselines3 PPO on the vector env, a fixed budget per seed.

PPO maximises the env's reward (``PPOSettings.reward``: path length travelled by default, or
``coverage`` or ``floreano``, :mod:`colony.sim.rewards`) in fresh layouts of the training world's
kind; it never sees the rule controller's examples. The trained policy's deterministic action
(the Gaussian's mean, clipped to the wheels' limit) becomes a :class:`PolicyController` that
runs in NumPy, so testing it needs no PyTorch and costs what the paper's network costs.
"""

from __future__ import annotations

import contextlib
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from typing import Any

import numpy as np

from colony import validate
from colony.control.policy import PolicyController
from colony.errors import ConfigError
from colony.rl import require_rl_extra
from colony.sim.rewards import Reward
from colony.sim.robot import RobotSpec


__all__ = ["PPO_SETTINGS", "PPOSettings", "PolicyController", "policy_controller", "train_ppo"]


@dataclass(frozen=True, slots=True)
class PPOSettings:
    """PPO's budget and hyperparameters (SB3's names); the defaults are the study's.

    Attributes:
        timesteps: agent-steps of experience (robots x steps) per seed.
        num_worlds, robots_per_world: the vector env: worlds x robots sub-environments.
        n_steps: steps of every robot per rollout (rollout = n_steps x robots).
        batch_size, n_epochs, learning_rate, gamma, gae_lambda, ent_coef: as SB3's ``PPO``.
        hidden: units of each of the policy's and the value function's tanh layers.
        layers: tanh layers of each (the study's default two; one of 10 units is the paper's
            network's shape, 7 x 10 x 2, with biases).
        scale_observations: the networks see readings / max_range, in [0, 1] (folded into the
            first layer of the trained :class:`PolicyController`, which takes readings as they are).
        reward: what the env rewards: ``distance``, ``coverage`` or ``floreano`` (:class:`~colony.sim.rewards.Reward`).
        log_std_init: the exploration noise's initial log standard deviation, wheel speed units
            (SB3's ``log_std_init``; with ``use_sde`` it scales noise that also depends on the
            policy's last hidden layer); -1 with ``use_sde`` learns the sparse ``coverage`` reward
            on every seed tried, where 0 wanders (benchmarks/bench_ppo_reward.py).
        use_sde: SB3's generalized state-dependent exploration: the exploration noise is a function
            of the observation, drawn anew every ``sde_sample_freq`` steps (-1: once per rollout),
            so a robot explores by steady turns and runs rather than by per-step jitter that a
            differential drive averages away.
        sde_sample_freq: steps between noise draws with ``use_sde`` (SB3's name; -1 or a positive integer).
    """

    timesteps: int = 3_000_000
    num_worlds: int = 8
    robots_per_world: int = 16
    n_steps: int = 128
    batch_size: int = 2048
    n_epochs: int = 5
    learning_rate: float = 3e-4
    gamma: float = 0.99
    gae_lambda: float = 0.95
    ent_coef: float = 0.0
    hidden: int = 64
    layers: int = 2
    scale_observations: bool = True
    reward: str = "distance"
    log_std_init: float = 0.0
    use_sde: bool = False
    sde_sample_freq: int = -1

    def __post_init__(self) -> None:
        object.__setattr__(self, "reward", validate.choice(self.reward, "PPOSettings.reward", Reward).value)
        for name in ("timesteps", "num_worlds", "robots_per_world", "n_steps", "batch_size", "n_epochs", "hidden",
                     "layers"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or value < 1:
                raise ConfigError(f"PPOSettings.{name} must be a positive integer, got {value!r}")
        for name in ("learning_rate", "gamma", "gae_lambda"):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and 0 < value <= 1):
                raise ConfigError(f"PPOSettings.{name} must be a number in (0, 1], got {value!r}")
        if isinstance(self.log_std_init, bool) or not isinstance(self.log_std_init, (int, float)) \
                or not -5 <= self.log_std_init <= 2:
            raise ConfigError(f"PPOSettings.log_std_init must be a number from -5 to 2, got {self.log_std_init!r}")
        if not isinstance(self.use_sde, bool):
            raise ConfigError(f"PPOSettings.use_sde must be true or false, got {self.use_sde!r}")
        if isinstance(self.sde_sample_freq, bool) or not isinstance(self.sde_sample_freq, int) \
                or not (self.sde_sample_freq == -1 or self.sde_sample_freq >= 1):
            raise ConfigError(f"PPOSettings.sde_sample_freq must be -1 (once per rollout) or a positive integer, "
                              f"got {self.sde_sample_freq!r}")
        if self.sde_sample_freq != -1 and not self.use_sde:
            raise ConfigError(f"PPOSettings.sde_sample_freq = {self.sde_sample_freq} does nothing without use_sde: "
                              "set use_sde = true, or leave sde_sample_freq at -1")
        if not (isinstance(self.ent_coef, (int, float)) and self.ent_coef >= 0):
            raise ConfigError(f"PPOSettings.ent_coef must be a number >= 0, got {self.ent_coef!r}")


def policy_controller(policy: Any, limit: float, *, input_scale: float = 1.0) -> PolicyController:
    """The deterministic action of an SB3 ``MlpPolicy`` (tanh layers, Gaussian mean) as a NumPy controller.

    ``input_scale``: what the policy's observations were multiplied by; folded into the first layer.
    """
    linear = [m for m in policy.mlp_extractor.policy_net if hasattr(m, "weight")] + [policy.action_net]
    layers = [(m.weight.detach().numpy().astype(np.float64), m.bias.detach().numpy().copy()) for m in linear]
    layers[0] = (layers[0][0] * input_scale, layers[0][1])
    # SB3 puts one activation module after each hidden layer (net_arch, activation_fn); the mean is linear.
    names = [_ACTIVATION_NAMES.get(type(m).__name__) for m in policy.mlp_extractor.policy_net
             if not hasattr(m, "weight")]
    if None in names or len(names) != len(linear) - 1:
        kinds = [type(m).__name__ for m in policy.mlp_extractor.policy_net]
        raise ConfigError(f"the policy's layers {kinds} are not dense layers each followed by one of "
                          f"{sorted(_ACTIVATION_NAMES)}")
    return PolicyController(layers, limit, [str(n) for n in names] + ["identity"])


_ACTIVATION_NAMES = {"Tanh": "tanh", "ReLU": "relu", "LeakyReLU": "leaky_relu", "ELU": "elu", "Sigmoid": "sigmoid",
                     "SiLU": "silu", "Identity": "identity"}
"""PyTorch's activation modules (their default settings) by the name :class:`PolicyController` knows them."""


@contextlib.contextmanager
def _torch_threads(n: int) -> Iterator[None]:
    """PyTorch on ``n`` threads for the block: one thread keeps its sums independent of the machine."""
    import torch

    before = torch.get_num_threads()
    torch.set_num_threads(n)
    try:
        yield
    finally:
        torch.set_num_threads(before)


def _checkpoints(model: Any, every: int, on_checkpoint: Callable[[int, PolicyController], None], limit: float,
                 scale: float) -> Any:
    """An SB3 callback handing ``on_checkpoint`` the policy after each rollout that crosses a multiple of ``every``."""
    from stable_baselines3.common.callbacks import BaseCallback

    class Checkpoints(BaseCallback):
        def __init__(self) -> None:
            super().__init__()
            self.next = every

        def _on_step(self) -> bool:
            return True

        def _on_rollout_end(self) -> None:
            # Called before the rollout's update: the policy that gathered num_timesteps agent-steps.
            if self.num_timesteps >= self.next:
                on_checkpoint(self.num_timesteps, policy_controller(self.model.policy, limit, input_scale=scale))
                self.next = (self.num_timesteps // every + 1) * every

    return Checkpoints()


def train_ppo(
    world: str, world_size: int, max_cycles: int, seed: int, settings: PPOSettings | None = None, *,
    robot_model: Any = None, randomise_robot_model: bool = False,
    checkpoint_every: int = 0, on_checkpoint: Callable[[int, PolicyController], None] | None = None,
) -> tuple[PolicyController, dict[str, Any]]:
    """Train PPO on ``colony.sb3_vec_env`` in fresh layouts of ``world``; returns the policy and facts.

    The same arguments give the same policy, bit for bit (PyTorch on one thread, seeded by ``seed``).
    ``robot_model`` and ``randomise_robot_model`` are :func:`colony.vector_env`'s (domain
    randomisation: every episode draws each robot's model from the model's standard errors).
    With ``on_checkpoint``, it is called with the agent-steps so far and the policy of that moment
    each time a rollout ends past a multiple of ``checkpoint_every`` agent-steps (a learning curve).

    Raises:
        MissingExtraError: Stable-Baselines3 is not installed (``pip install -e '.[rl]'`` in a checkout).
    """
    require_rl_extra("the ppo learner")
    from stable_baselines3 import PPO
    from stable_baselines3.common.vec_env import VecEnv, VecMonitor

    from colony.rl.sb3 import ScaledObservations, sb3_vec_env

    s = settings if settings is not None else PPOSettings()
    spec = RobotSpec()
    scale = 1.0 / spec.max_range if s.scale_observations else 1.0
    env: VecEnv = VecMonitor(sb3_vec_env(world, s.robots_per_world, num_worlds=s.num_worlds, world_size=world_size,
                                         max_cycles=max_cycles, fresh_layouts=True, reward=s.reward,
                                         robot_model=robot_model,
                                         randomise_robot_model=randomise_robot_model))
    if s.scale_observations:
        env = ScaledObservations(env, scale)
    start = time.perf_counter()
    with _torch_threads(1):
        model = PPO(
            "MlpPolicy", env, seed=seed, device="cpu", n_steps=s.n_steps, batch_size=s.batch_size,
            n_epochs=s.n_epochs, learning_rate=s.learning_rate, gamma=s.gamma, gae_lambda=s.gae_lambda,
            ent_coef=s.ent_coef, use_sde=s.use_sde, sde_sample_freq=s.sde_sample_freq,
            policy_kwargs={"net_arch": [s.hidden] * s.layers, "log_std_init": float(s.log_std_init)},
        )
        callback = None
        if on_checkpoint is not None and checkpoint_every > 0:
            callback = _checkpoints(model, checkpoint_every, on_checkpoint, spec.max_wheel_speed, scale)
        model.learn(s.timesteps, callback=callback)
    seconds = time.perf_counter() - start
    controller = policy_controller(model.policy, spec.max_wheel_speed, input_scale=scale)
    episodes = [float(e["r"]) / float(e["l"]) for e in model.ep_info_buffer or ()]
    info = {
        "timesteps": int(model.num_timesteps),
        "seconds": seconds,
        "agent_steps_per_s": model.num_timesteps / seconds,
        "last_episodes_reward_per_step": float(np.mean(episodes)) if episodes else None,
        "settings": {name: getattr(s, name) for name in s.__slots__},
    }
    return controller, info


PPO_SETTINGS = PPOSettings()
"""The study's PPO budget per seed."""
