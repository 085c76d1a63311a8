"""The study's ppo learner: seeded and repeatable, its NumPy policy is SB3's deterministic action."""

import sys

import numpy as np
import pytest
import torch
from stable_baselines3 import PPO

import colony
from colony.control.controllers import RuleController
from colony.errors import ConfigError, MissingExtraError
from colony.rl.sb3 import ScaledObservations
from colony.rl.ppo import PPOSettings, PolicyController, policy_controller, train_ppo
from colony.study.learners import ppo_policy
from colony.study.config import StudyConfig
from colony.study import controllers
from colony.study.controllers import REGISTRY
from colony.study.learners import LearningInput
from colony.study.replicate import record

TINY = PPOSettings(timesteps=512, num_worlds=2, robots_per_world=4, n_steps=32, batch_size=128, n_epochs=2)


@pytest.mark.parametrize("scale", [1.0, 0.2])
def test_the_policy_in_numpy_is_sb3s_deterministic_action(scale):
    env = colony.sb3_vec_env("maze", 4, world_size=12)
    model = PPO("MlpPolicy", ScaledObservations(env, scale) if scale != 1 else env, seed=3, device="cpu")
    # Move the weights away from their initial values so that every layer matters.
    with torch.no_grad():
        for parameter in model.policy.parameters():
            parameter.add_(torch.randn_like(parameter) * 0.5)
    controller = policy_controller(model.policy, 2.0, input_scale=scale)  # takes readings as they are
    readings = np.random.default_rng(0).uniform(0, 5, (200, 7)).astype(np.float32)
    expected, _ = model.predict(readings * np.float32(scale), deterministic=True)  # SB3 clips to the action space
    np.testing.assert_allclose(controller.act(readings), expected, rtol=0, atol=1e-5)
    assert np.abs(expected).max() == 2.0  # some actions were clipped, and the controller clipped them too


def test_scaled_observations_scale_the_last_observation_of_an_episode_too():
    scaled = ScaledObservations(colony.sb3_vec_env("maze", 3, world_size=12, max_cycles=2), 0.2)
    plain = colony.vector_env("maze", 3, world_size=12, max_cycles=2)
    scaled.seed(4)
    np.testing.assert_array_equal(scaled.reset(), plain.reset(seed=4)[0] * np.float32(0.2))
    assert scaled.observation_space.high.max() == np.float32(1.0)
    actions = np.ones((3, 2), np.float32)
    for _ in range(2):
        observations, _, dones, infos = scaled.step(actions)
        expected = plain.step(actions)[0]
    assert dones.all()
    np.testing.assert_array_equal(np.stack([i["terminal_observation"] for i in infos]), expected * np.float32(0.2))
    np.testing.assert_array_equal(observations, plain.step(actions)[0] * np.float32(0.2))


def test_training_with_the_same_seed_gives_the_same_policy():
    first, info = train_ppo("maze", 12, 16, 7, TINY)
    second, _ = train_ppo("maze", 12, 16, 7, TINY)
    other, _ = train_ppo("maze", 12, 16, 8, TINY)
    for (w1, b1), (w2, b2) in zip(first.layers, second.layers):
        assert np.array_equal(w1, w2) and np.array_equal(b1, b2)
    assert not np.array_equal(first.layers[0][0], other.layers[0][0])
    assert info["timesteps"] >= TINY.timesteps and info["settings"]["robots_per_world"] == 4


def test_the_study_learner_returns_a_controller_and_json_facts():
    config = StudyConfig(seeds=(0,), controllers=("rule", "ppo"), world_size=12, steps_maze=16, train_steps=5)
    assert "ppo" in REGISTRY and controllers.learned(config.controllers) == ("ppo",)
    world = colony.make_world("maze", 12, seed=0)
    rule = RuleController()
    recording = record(world, rule, colony.RobotSpec(), config, np.random.default_rng(0))
    data = LearningInput(recording.observations, recording.actions, world, colony.RobotSpec(), rule, config, 5)
    learned = ppo_policy(data, TINY)
    assert isinstance(learned.controller, PolicyController)
    assert learned.controller.act(recording.observations).shape == (len(recording.observations), 2)
    assert 0 <= learned.info["held_out_action_error"] and len(learned.info["layers"]) == 3
    rebuilt = PolicyController([tuple(map(np.array, layer)) for layer in learned.info["layers"]], 2.0)
    np.testing.assert_array_equal(rebuilt.act(recording.observations), learned.controller.act(recording.observations))


def test_settings_are_checked_and_a_missing_extra_named(monkeypatch):
    with pytest.raises(ConfigError, match="timesteps"):
        PPOSettings(timesteps=0)
    with pytest.raises(ConfigError, match="gamma"):
        PPOSettings(gamma=1.5)
    monkeypatch.setitem(sys.modules, "stable_baselines3", None)
    with pytest.raises(MissingExtraError, match=r"ppo learner.*pip install -e '\.\[rl\]' in a colony checkout"):
        train_ppo("maze", 12, 16, 0, TINY)


def test_the_reward_and_the_initial_noise_are_what_ppo_trains_on():
    import dataclasses

    base, info = train_ppo("maze", 12, 16, 7, TINY)
    assert info["settings"]["reward"] == "distance" and info["settings"]["log_std_init"] == 0.0
    for change in ({"reward": "coverage"}, {"reward": "floreano"}, {"log_std_init": -1.0}, {"use_sde": True},
                   {"use_sde": True, "sde_sample_freq": 4}):
        other, info = train_ppo("maze", 12, 16, 7, dataclasses.replace(TINY, **change))
        assert all(info["settings"][k] == v for k, v in change.items())
        assert any(not np.array_equal(w1, w2) for (w1, _), (w2, _) in zip(base.layers, other.layers)), change


@pytest.mark.parametrize(("field", "value"), [("reward", "cells"), ("log_std_init", 3.0), ("log_std_init", True),
                                               ("use_sde", 1), ("sde_sample_freq", 0), ("sde_sample_freq", -2),
                                               ("sde_sample_freq", True), ("sde_sample_freq", 2.0),
                                               ("sde_sample_freq", 4)])
def test_a_bad_reward_or_noise_is_refused(field, value):
    with pytest.raises(ConfigError, match=field):
        PPOSettings(**{field: value})
