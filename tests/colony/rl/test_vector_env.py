"""The Gymnasium vector env over the batched core: parallel_env's physics to the bit, seeding, autoreset."""

import numpy as np
import pytest
from gymnasium.vector import AutoresetMode

import colony
from colony import ActionError, ConfigError


def actions_at(t, n):
    """Wheel speeds that differ by robot and step, some beyond the limit (clipped alike by both envs)."""
    rng = np.random.default_rng(1000 + t)
    return rng.uniform(-2.5, 2.5, (n, 2)).astype(np.float32)


def dict_step(env, actions):
    obs, rewards, terms, truncs, infos = env.step(dict(zip(env.agents, actions)))
    agents = list(obs)
    return (np.stack([obs[a] for a in agents]), np.array([rewards[a] for a in agents]),
            np.array([terms[a] for a in agents]), np.array([truncs[a] for a in agents]),
            np.stack([infos[a]["pose"] for a in agents]), np.array([infos[a]["distance"] for a in agents]))


@pytest.mark.parametrize("settings", [
    {}, {"interact": True}, {"sensor_noise": 0.3}, {"world": "aggregate", "interact": True, "sensor_noise": 0.1},
])
def test_it_steps_like_parallel_env_to_the_bit_across_episodes(settings):
    settings = {"world": "maze", **settings}
    n, cycles = 6, 7
    vec = colony.vector_env(num_robots=n, world_size=16, max_cycles=cycles, **settings)
    env = colony.parallel_env(num_robots=n, world_size=16, max_cycles=cycles, **settings)
    env.reset(seed=11)  # the layout seed 11 generates, to place robots in
    start = colony.random_poses(env.world, n, np.random.default_rng(2), min_separation=0.6)
    env_obs, env_infos = env.reset(seed=11, options={"poses": start})
    obs, infos = vec.reset(seed=11, options={"poses": start})
    assert np.array_equal(vec.worlds[0].solid, env.world.solid)
    assert np.array_equal(obs, np.stack(list(env_obs.values())))
    assert np.array_equal(infos["pose"], np.stack([i["pose"] for i in env_infos.values()]))
    for episode in range(3):
        for t in range(cycles):
            actions = actions_at(10 * episode + t, n)
            expected = dict_step(env, actions)
            got = vec.step(actions)
            for a, b in zip(got[:4], expected[:4]):
                assert a.dtype == b.dtype or a.dtype == np.float64
                assert np.array_equal(a, b), (episode, t)
            assert np.array_equal(got[4]["pose"], expected[4]) and np.array_equal(got[4]["distance"], expected[5])
            assert got[3].all() == (t == cycles - 1) and not got[2].any()
        # Next-step autoreset: the step after truncation starts the next episode as reset() would.
        env_obs, env_infos = env.reset()
        obs, rewards, terms, truncs, infos = vec.step(np.full((n, 2), 9.0, np.float32))
        assert np.array_equal(obs, np.stack(list(env_obs.values())))
        assert np.array_equal(infos["pose"], np.stack([i["pose"] for i in env_infos.values()]))
        assert not rewards.any() and not truncs.any() and not terms.any() and not infos["distance"].any()


def test_a_seed_alone_gives_parallel_envs_world_and_poses():
    vec = colony.vector_env("maze", 8, world_size=20)
    env = colony.parallel_env("maze", 8, world_size=20)
    obs, infos = vec.reset(seed=4)
    env_obs, env_infos = env.reset(seed=4)
    assert np.array_equal(obs, np.stack(list(env_obs.values())))
    assert np.array_equal(infos["pose"], np.stack([i["pose"] for i in env_infos.values()]))


def test_each_world_of_several_runs_as_its_own_parallel_env():
    n, worlds, cycles = 4, 3, 5
    vec = colony.vector_env("maze", n, num_worlds=worlds, world_size=14, max_cycles=cycles, interact=True)
    obs, infos = vec.reset(seed=9)
    assert vec.num_envs == n * worlds and obs.shape == (n * worlds, 7) and obs.dtype == np.float32
    layouts = [w.solid.tobytes() for w in vec.worlds]
    assert len(set(layouts)) == worlds  # three different layouts from one seed
    envs = [colony.parallel_env(world=w, num_robots=n, max_cycles=cycles, interact=True) for w in vec.worlds]
    for k, env in enumerate(envs):
        env.reset(options={"poses": infos["pose"][k * n:(k + 1) * n]})
    for t in range(cycles):
        actions = actions_at(t, n * worlds)
        got = vec.step(actions)
        for k, env in enumerate(envs):
            expected = dict_step(env, actions[k * n:(k + 1) * n])
            rows = slice(k * n, (k + 1) * n)
            assert np.array_equal(got[0][rows], expected[0]) and np.array_equal(got[1][rows], expected[1])
            assert np.array_equal(got[3][rows], expected[3])
    assert got[3].all()


def run(vec, seed, steps):
    obs, _ = vec.reset(seed=seed)
    history = [obs]
    for t in range(steps):
        obs, rewards, _, truncs, infos = vec.step(actions_at(t, vec.num_envs))
        history += [obs, rewards, truncs, infos["pose"]]
    return history


def same(a, b):
    return len(a) == len(b) and all(np.array_equal(x, y) for x, y in zip(a, b))


@pytest.mark.parametrize("fresh_layouts", [False, True])
def test_reset_seed_makes_every_later_episode_deterministic(fresh_layouts):
    def make():
        return colony.vector_env("aggregate", 5, num_worlds=2, world_size=14, max_cycles=6, sensor_noise=0.2,
                                 fresh_layouts=fresh_layouts)

    vec = make()
    first = run(vec, 3, 20)
    assert same(first, run(make(), 3, 20))
    assert same(first, run(vec, 3, 20))  # re-seeding the same env starts the same run again
    assert not same(first, run(make(), 4, 20))
    # Episodes after the first keep their layout unless fresh_layouts draws new ones.
    vec = make()
    vec.reset(seed=3)
    start = [w.solid.tobytes() for w in vec.worlds]
    assert len(set(start)) == 2
    for t in range(7):
        vec.step(actions_at(t, vec.num_envs))
    assert ([w.solid.tobytes() for w in vec.worlds] != start) == fresh_layouts


def test_same_step_autoreset_returns_the_next_episode_and_keeps_the_last_observation():
    kwargs = {"world": "maze", "num_robots": 3, "num_worlds": 2, "world_size": 14, "max_cycles": 4}
    nxt = colony.vector_env(**kwargs)
    same_step = colony.vector_env(**kwargs, autoreset_mode="SameStep")
    assert same_step.metadata["autoreset_mode"] is AutoresetMode.SAME_STEP
    assert nxt.metadata["autoreset_mode"] is AutoresetMode.NEXT_STEP
    nxt.reset(seed=1)
    same_step.reset(seed=1)
    for t in range(3):
        a, b = nxt.step(actions_at(t, 6)), same_step.step(actions_at(t, 6))
        assert np.array_equal(a[0], b[0]) and "final_obs" not in b[4]
    last = nxt.step(actions_at(3, 6))
    obs, rewards, terms, truncs, infos = same_step.step(actions_at(3, 6))
    assert truncs.all() and np.array_equal(rewards, last[1])
    assert infos["_final_obs"].all() and np.array_equal(np.stack(infos["final_obs"]), last[0])
    assert np.array_equal(infos["final_info"]["distance"], last[4]["distance"])
    following = nxt.step(actions_at(4, 6))  # next-step mode starts the new episode only now
    assert np.array_equal(obs, following[0]) and not infos["distance"].any()
    later = same_step.step(actions_at(5, 6))
    assert not later[3].any() and "final_obs" not in later[4] and later[1].any()


def test_bad_arguments_and_actions_are_refused_by_name():
    with pytest.raises(ConfigError, match="num_worlds"):
        colony.vector_env(num_worlds=0)
    with pytest.raises(ConfigError, match="num_robots"):
        colony.vector_env(num_robots=True)
    with pytest.raises(ConfigError, match="autoreset_mode"):
        colony.vector_env(autoreset_mode=AutoresetMode.DISABLED)
    with pytest.raises(ConfigError, match="max_cycles"):
        colony.vector_env(max_cycles=0)
    vec = colony.vector_env("maze", 4, num_worlds=2, world_size=12)
    with pytest.raises(ConfigError, match="reset"):
        vec.step(np.zeros((8, 2)))
    vec.reset(seed=0)
    with pytest.raises(ActionError, match=r"shape \(8, 2\)"):
        vec.step(np.zeros((4, 2)))
    bad = np.zeros((8, 2))
    bad[6, 1] = np.nan
    with pytest.raises(ActionError, match="not finite"):
        vec.step(bad)
    with pytest.raises(ConfigError, match=r"shape \(8, 3\)"):
        vec.reset(options={"poses": np.ones((4, 3))})
    with pytest.raises(ConfigError, match="solid"):
        vec.reset(options={"poses": np.zeros((8, 3))})
    assert vec.single_action_space.shape == (2,) and vec.action_space.shape == (8, 2)
    assert vec.observation_space.shape == (8, 7) and vec.single_observation_space.high.max() == 5.0
