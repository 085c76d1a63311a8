"""The envs' rewards are colony evolve's fitnesses, step by step: one definition of each (colony.sim.rewards)."""

import numpy as np
import pytest

import colony
from colony.controllers import RuleController
from colony.errors import ConfigError
from colony.learning.population import evaluate_rule
from colony.sim.rewards import Reward, StepReward, floreano_term
from colony.sim.robot import RobotSpec
from colony.sim.swarm import random_poses
from colony.sim.worldgen import make_world

STEPS = 120


@pytest.fixture(scope="module")
def case():
    world = make_world("maze", 16, seed=5)
    poses = random_poses(world, 6, np.random.default_rng(2))
    return world, poses, evaluate_rule(world, poses, STEPS)


def _returns(world, poses, reward):
    env = colony.parallel_env(world=world, num_robots=len(poses), max_cycles=STEPS, reward=reward)
    observations, _ = env.reset(seed=0, options={"poses": poses})
    rule = RuleController()
    total = np.zeros(len(poses))
    while env.agents:
        actions = rule.act(np.stack([observations[a] for a in env.agents]))
        observations, rewards, *_ = env.step(dict(zip(env.agents, actions)))
        total += np.array([rewards[a] for a in env.possible_agents])
    return total


def test_a_coverage_episode_returns_the_cells_visited_less_the_first(case):
    world, poses, result = case
    total = _returns(world, poses, "coverage")
    np.testing.assert_array_equal(total + 1, result.cells[0])
    assert result.cells[0].min() > 5  # the robots went places


def test_a_floreano_episode_averages_to_the_floreano_fitness(case):
    world, poses, result = case
    np.testing.assert_allclose(_returns(world, poses, "floreano") / STEPS, result.floreano[0], rtol=1e-12)


def test_distance_is_the_default_and_the_path_length(case):
    world, poses, result = case
    np.testing.assert_allclose(_returns(world, poses, "distance"), result.distance[0], rtol=1e-12)
    env = colony.parallel_env(world=world, num_robots=1)
    assert env.reward is Reward.DISTANCE


@pytest.mark.parametrize("reward", ["coverage", "floreano"])
def test_the_vector_env_rewards_as_the_parallel_env(case, reward):
    world, poses, _ = case
    parallel = colony.parallel_env(world=world, num_robots=len(poses), max_cycles=STEPS, reward=reward)
    vector = colony.vector_env(world, len(poses), num_worlds=2, max_cycles=STEPS, reward=reward)
    observations, _ = parallel.reset(seed=0, options={"poses": poses})
    batch, _ = vector.reset(seed=0, options={"poses": np.concatenate([poses, poses])})
    rule = RuleController()
    for _ in range(STEPS):
        actions = rule.act(np.stack([observations[a] for a in parallel.agents]))
        observations, rewards, *_ = parallel.step(dict(zip(parallel.agents, actions)))
        batch, batch_rewards, *_ = vector.step(rule.act(batch))
        expected = np.array([rewards[a] for a in parallel.possible_agents])
        np.testing.assert_array_equal(batch_rewards, np.concatenate([expected, expected]))


def test_coverage_starts_afresh_every_episode():
    env = colony.parallel_env(world="empty", num_robots=1, world_size=12, max_cycles=30, reward="coverage")
    returns = []
    for _ in range(2):
        env.reset(seed=1, options={"poses": [[2.5, 5.5, 0.0]]})  # east along a free row
        total = 0.0
        while env.agents:
            total += env.step({"robot_0": (2.0, 2.0)})[1]["robot_0"]
        returns.append(total)
    assert returns == [6.0, 6.0]  # 6 cells east in 30 steps of 0.2 cells, and again: the old map forgotten


def test_floreano_term_by_hand():
    assert floreano_term(2.0, 2.0, 5.0, 2.0, 5.0) == 1.0
    assert floreano_term(2.0, -2.0, 5.0, 2.0, 5.0) == 0.0
    assert floreano_term(2.0, 1.0, 2.5, 2.0, 5.0) == pytest.approx(0.75 * 0.5 * 0.5)
    assert floreano_term(-2.0, -2.0, 5.0, 2.0, 5.0) == -1.0


def test_step_reward_for_distance_is_the_travelled_array_itself():
    world = make_world("empty", 8, seed=0)
    poses = np.array([[2.5, 2.5, 0.0]])
    travelled = np.array([0.2])
    reward = StepReward("distance", world, poses, RobotSpec())
    assert reward(np.zeros((1, 2)), np.zeros((1, 7), np.float32), travelled, poses) is travelled


@pytest.mark.parametrize("make", [lambda r: colony.parallel_env(reward=r), lambda r: colony.vector_env(reward=r)])
def test_an_unknown_reward_is_refused_naming_the_choices(make):
    with pytest.raises(ConfigError, match="reward") as caught:
        make("cells")
    assert "coverage" in str(caught.value) and "floreano" in str(caught.value)


@pytest.mark.parametrize("make", [lambda: colony.parallel_env(num_robots=2), lambda: colony.vector_env(num_robots=2)])
def test_step_and_reset_after_close_are_refused(make):
    env = make()
    env.reset(seed=0)
    env.close()
    env.close()
    actions = dict.fromkeys(env.possible_agents, (0.0, 0.0)) if hasattr(env, "possible_agents") else np.zeros((2, 2))
    with pytest.raises(ConfigError, match="closed; make a new one"):
        env.step(actions)
    with pytest.raises(ConfigError, match="closed; make a new one"):
        env.reset(seed=0)
