"""Stable-Baselines3 on colony.sb3_vec_env: seeded PPO repeats itself, episodes end as SB3 expects."""

import sys

import numpy as np
import pytest
import torch
from stable_baselines3 import PPO
from stable_baselines3.common.vec_env import VecMonitor

import colony
from colony.errors import ConfigError, MissingExtraError


def weights(seed, steps=256):
    env = colony.sb3_vec_env("maze", 8, world_size=12, max_cycles=16)
    model = PPO("MlpPolicy", env, seed=seed, n_steps=16, batch_size=64, n_epochs=2, device="cpu")
    model.learn(steps)
    return torch.nn.utils.parameters_to_vector(model.policy.parameters()).detach().numpy().copy()


def test_ppo_with_the_same_seed_gives_identical_weights():
    first, second, other = weights(0), weights(0), weights(1)
    assert np.array_equal(first, second)
    assert not np.array_equal(first, other)


def test_the_readmes_supersuit_workaround_repeats_itself_too():
    ss = pytest.importorskip("supersuit")
    from stable_baselines3.common.utils import set_random_seed

    def train():
        env = colony.parallel_env(world="maze", num_robots=4, world_size=12, max_cycles=16)
        vec = ss.concat_vec_envs_v1(ss.pettingzoo_env_to_vec_env_v1(env), 2, num_cpus=0, base_class="stable_baselines3")
        with pytest.raises(AttributeError, match="seed"):  # why the README needs the two lines
            PPO("MlpPolicy", vec, seed=0, device="cpu")
        set_random_seed(0)
        vec.venv.reset(seed=0)
        model = PPO("MlpPolicy", vec, n_steps=16, batch_size=64, n_epochs=2, device="cpu")
        model.learn(256)
        return torch.nn.utils.parameters_to_vector(model.policy.parameters()).detach().numpy().copy()

    assert np.array_equal(train(), train())


def test_seed_reaches_the_first_reset():
    env = colony.sb3_vec_env("maze", 4, world_size=12)
    env.seed(5)
    observations = env.reset()
    expected, _ = colony.vector_env("maze", 4, world_size=12).reset(seed=5)
    assert np.array_equal(observations, expected)
    assert not np.array_equal(env.reset(), expected)  # the seed is used once, as SB3's own envs do


def test_episodes_end_with_their_last_observation_as_sb3_expects():
    env = colony.sb3_vec_env("maze", 3, num_worlds=2, world_size=12, max_cycles=5)
    reference = colony.vector_env("maze", 3, num_worlds=2, world_size=12, max_cycles=5)
    env.seed(2)
    assert np.array_equal(env.reset(), reference.reset(seed=2)[0])
    actions = np.tile([[1.5, 1.2]], (6, 1)).astype(np.float32)
    for t in range(5):
        observations, rewards, dones, infos = env.step(actions)
        expected = reference.step(actions)
        assert rewards.dtype == np.float32 and np.array_equal(rewards, expected[1].astype(np.float32))
        assert len(infos) == 6 and dones.all() == (t == 4) and not (dones.any() and t < 4)
    assert all(info["TimeLimit.truncated"] for info in infos)
    assert np.array_equal(np.stack([info["terminal_observation"] for info in infos]), expected[0])
    restarted = reference.step(actions)[0]  # next-step reference: the new episode starts one call later
    assert np.array_equal(observations, restarted)


def test_vec_monitor_counts_episodes_of_every_robot():
    env = VecMonitor(colony.sb3_vec_env("empty", 4, world_size=10, max_cycles=3))
    env.seed(0)
    env.reset()
    total = np.zeros(4)
    for _ in range(3):
        _, rewards, _, infos = env.step(np.ones((4, 2), np.float32))
        total += rewards
    assert [info["episode"]["l"] for info in infos] == [3, 3, 3, 3]
    assert np.allclose([info["episode"]["r"] for info in infos], total, atol=1e-6) and total.any()


def test_the_attribute_interface_reaches_the_vector_env():
    env = colony.sb3_vec_env("maze", 3, world_size=12, max_cycles=7)
    assert env.get_attr("max_cycles") == [7, 7, 7] and env.get_attr("max_cycles", [1]) == [7]
    env.set_attr("max_cycles", 9)
    assert env.env.max_cycles == 9 and env.env_is_wrapped(VecMonitor) == [False] * 3
    with pytest.raises(ConfigError, match="autoreset_mode"):
        colony.sb3_vec_env(autoreset_mode="NextStep")


def test_importing_colony_and_its_study_imports_neither_sb3_nor_torch():
    import subprocess

    code = ("import sys, colony, colony.study.runner, colony.rl.ppo; "
            "print(sorted(m for m in ('stable_baselines3', 'torch') if m in sys.modules))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.strip() == "[]"


def test_without_the_rl_extra_the_error_names_the_install_command(monkeypatch):
    monkeypatch.setitem(sys.modules, "stable_baselines3", None)  # import fails as when not installed
    with pytest.raises(MissingExtraError, match=r"pip install -e '\.\[rl\]' in a colony checkout") as caught:
        colony.sb3_vec_env()
    assert isinstance(caught.value, ImportError)
