"""The env under SuperSuit's vector conversion, as the README's RL section builds it."""

import numpy as np
import pytest

import colony

ss = pytest.importorskip("supersuit")


def vector_env(num_robots=3, copies=2, max_cycles=20):
    env = colony.parallel_env(world="maze", num_robots=num_robots, world_size=20, max_cycles=max_cycles)
    vec = ss.pettingzoo_env_to_vec_env_v1(env)
    return ss.concat_vec_envs_v1(vec, copies, num_cpus=0, base_class="gymnasium")


def run(seed, steps=50):
    """Observations and rewards of ``steps`` steps with fixed wheel speeds, across automatic resets."""
    vec = vector_env()
    observations, _ = vec.reset(seed=seed)
    history, rewards, truncated, distance = [observations], [], [], []
    for t in range(steps):
        speeds = np.tile(np.array([[1.5, 1.0 + 0.01 * t]], np.float32), (vec.num_envs, 1))
        observations, reward, _, truncation, infos = vec.step(speeds)
        history.append(observations)
        rewards.append(reward)
        truncated.append(truncation)
        distance.append([info["distance"] for info in infos])
    return np.stack(history), np.stack(rewards), np.stack(truncated), np.array(distance)


def test_the_vector_env_has_one_row_per_robot_of_every_copy():
    vec = vector_env(num_robots=3, copies=2)
    assert vec.num_envs == 6
    assert vec.observation_space == colony.parallel_env(num_robots=1).observation_space("robot_0")
    observations, infos = vec.reset(seed=1)
    assert observations.shape == (6, 7) and observations.dtype == np.float32
    assert len(infos) == 6 and all("pose" in info for info in infos)


def test_it_steps_and_resets_itself_at_truncation():
    history, rewards, truncated, distance = run(seed=3, steps=45)
    assert rewards.shape == (45, 6) and (rewards > 0).any()
    # max_cycles=20: every robot of every copy is truncated at steps 20 and 40, and only then.
    assert np.flatnonzero(truncated.all(axis=1)).tolist() == [19, 39]
    assert not truncated[~np.isin(np.arange(45), [19, 39])].any()
    # The step that truncates returns the next episode's first observation and infos: its
    # distances start again from zero, while the step before had driven some way.
    assert (distance[18] > 0).any() and (distance[19] == 0).all() and (distance[20] > 0).any()


def test_seeding_the_first_reset_makes_the_whole_run_deterministic():
    first, second, other = run(seed=7), run(seed=7), run(seed=8)
    assert np.array_equal(first[0], second[0]) and np.array_equal(first[1], second[1])
    assert not np.array_equal(first[0], other[0])
    # The two copies are seeded seed and seed + 1: they are different worlds or poses.
    assert not np.array_equal(first[0][0, :3], first[0][0, 3:])
