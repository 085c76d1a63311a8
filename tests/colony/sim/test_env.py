"""The PettingZoo environment: PettingZoo's own checks plus our contract."""

import functools
import gc
import types
import warnings
import weakref

import numpy as np
import pytest
from pettingzoo.test import (
    api_test,
    max_cycles_test,
    parallel_api_test,
    parallel_seed_test,
    render_test,
    state_test,
)

import colony
from colony import ActionError, ConfigError, World, WORLD_NAMES


@pytest.mark.parametrize("num_robots", [1, 8, 100])
@pytest.mark.parametrize("world", WORLD_NAMES)
def test_pettingzoo_checks(world, num_robots):
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # any PettingZoo warning is a failure
        parallel_api_test(colony.parallel_env(world=world, num_robots=num_robots), num_cycles=60)
        # PettingZoo's seed test plays whole episodes whatever num_cycles says: keep them short.
        parallel_seed_test(lambda: colony.parallel_env(world=world, num_robots=num_robots, max_cycles=60), num_cycles=60)
        api_test(colony.env(world=world, num_robots=num_robots), num_cycles=20)
        state_test(
            colony.env(world=world, num_robots=num_robots),
            colony.parallel_env(world=world, num_robots=num_robots),
        )


@pytest.mark.parametrize("num_robots", [1, 8, 100])
@pytest.mark.parametrize("world", WORLD_NAMES)
def test_max_cycles_and_render_checks(world, num_robots):
    kwargs = {"world": world, "num_robots": num_robots}
    module = types.SimpleNamespace(
        parallel_env=functools.partial(colony.parallel_env, **kwargs), env=functools.partial(colony.env, **kwargs)
    )
    max_cycles_test(module)
    render_test(lambda render_mode=None: colony.env(render_mode=render_mode, **kwargs))


def test_pettingzoo_checks_with_interacting_robots():
    make = functools.partial(colony.parallel_env, world="maze", num_robots=20, interact=True)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        parallel_api_test(make(), num_cycles=60)
        parallel_seed_test(functools.partial(make, max_cycles=60), num_cycles=60)
        api_test(colony.env(world="maze", num_robots=20, interact=True), num_cycles=20)


def test_envs_are_not_kept_alive_by_their_spaces():
    env = colony.parallel_env(num_robots=2)
    env.observation_space("robot_0")
    ref = weakref.ref(env)
    del env
    gc.collect()
    assert ref() is None


def test_bad_world_params_and_overlapping_discs_are_refused():
    with pytest.raises(ConfigError, match="aggregate world"):
        colony.parallel_env(world="aggregate", world_params={"densty": 0.3})
    env = colony.parallel_env(world="empty", num_robots=2, interact=True)
    with pytest.raises(ConfigError, match="robot_0 and robot_1 .* closer than two radii"):
        env.reset(seed=0, options={"poses": np.array([[5.0, 5.0, 0.0], [5.1, 5.0, 0.0]])})


def rollout(env, seed, steps):
    rng = np.random.default_rng(seed)
    obs, infos = env.reset(seed=seed)
    trace = [np.stack([obs[a] for a in env.possible_agents])]
    poses = [np.stack([infos[a]["pose"] for a in env.possible_agents])]
    for _ in range(steps):
        acts = {a: rng.uniform(-3, 3, 2).astype(np.float32) for a in env.agents}
        obs, rew, term, trunc, infos = env.step(acts)
        trace.append(np.stack([obs[a] for a in env.possible_agents]))
        poses.append(np.stack([infos[a]["pose"] for a in env.possible_agents]))
    return np.stack(trace), np.stack(poses)


@pytest.mark.parametrize("noise", [0.0, 0.05])
def test_long_episode_is_bit_for_bit_deterministic(noise):
    make = lambda: colony.parallel_env(world="aggregate", num_robots=12, sensor_noise=noise, max_cycles=800)
    obs_a, poses_a = rollout(make(), 11, 800)
    obs_b, poses_b = rollout(make(), 11, 800)
    assert obs_a.tobytes() == obs_b.tobytes()
    assert poses_a.tobytes() == poses_b.tobytes()
    obs_c, poses_c = rollout(make(), 12, 800)
    assert not np.array_equal(poses_a, poses_c)
    assert np.abs(poses_a[-1] - poses_a[0]).max() > 1.0  # the robots really moved


def test_seed_fixes_the_generated_world():
    env = colony.parallel_env(world="maze")
    env.reset(seed=4)
    first = env.world
    env.reset(seed=4)
    assert env.world == first
    env.reset(seed=5)
    assert env.world != first


def test_reset_observations_are_readings_at_the_initial_poses():
    env = colony.parallel_env(world="maze", num_robots=5)
    obs, infos = env.reset(seed=1)
    poses = np.stack([infos[a]["pose"] for a in env.agents])
    expected = colony.Swarm(env.world, poses, env.robot).sense()
    np.testing.assert_array_equal(np.stack([obs[a] for a in env.agents]), expected)
    assert env.world.is_free(poses[:, 0], poses[:, 1]).all()


def test_options_place_robots_exactly_and_rewards_are_distance():
    env = colony.parallel_env(world="empty", num_robots=2, max_cycles=3)
    poses = np.array([[5.0, 5.0, 0.0], [10.0, 10.0, np.pi / 2]])
    obs, infos = env.reset(seed=0, options={"poses": poses})
    np.testing.assert_array_equal(infos["robot_0"]["pose"], poses[0])
    obs, rew, term, trunc, infos = env.step({"robot_0": [1.0, 1.0], "robot_1": [-1.0, 1.0]})
    assert rew["robot_0"] == pytest.approx(0.1)
    assert rew["robot_1"] == 0.0
    assert infos["robot_0"]["pose"][0] == pytest.approx(5.1)
    env.step({"robot_0": [1.0, 1.0], "robot_1": [1.0, 1.0]})
    obs, rew, term, trunc, infos = env.step({"robot_0": [1.0, 1.0], "robot_1": [1.0, 1.0]})
    assert infos["robot_0"]["distance"] == pytest.approx(0.3)
    assert infos["robot_1"]["distance"] == pytest.approx(0.2)
    assert all(trunc.values()) and not any(term.values())
    assert env.agents == []
    with pytest.raises(ConfigError, match="reset"):
        env.step({})


def test_out_of_range_actions_are_clipped():
    env = colony.parallel_env(world="empty", num_robots=1)
    env.reset(seed=0, options={"poses": np.array([[5.0, 5.0, 0.0]])})
    _, rew, *_ = env.step({"robot_0": np.array([99.0, 99.0], np.float32)})
    assert rew["robot_0"] == pytest.approx(env.robot.max_step)


@pytest.mark.parametrize(
    ("actions", "phrase"),
    [
        ({"robot_0": [np.nan, 0.0], "robot_1": [0.0, 0.0]}, "'robot_0' is not finite"),
        ({"robot_0": [0.0, 0.0], "robot_1": [np.inf, 0.0]}, "'robot_1' is not finite"),
        ({"robot_0": [0.0, 0.0], "robot_1": [0.0, 0.0, 1.0]}, "'robot_1' must have shape"),
        ({"robot_0": [0.0, 0.0], "robot_9": [0.0, 0.0]}, "'robot_9'"),
        ({"robot_0": [0.0, 0.0]}, "no action for agent 'robot_1'"),
    ],
)
def test_bad_actions_name_the_agent(actions, phrase):
    env = colony.parallel_env(world="empty", num_robots=2)
    env.reset(seed=0)
    with pytest.raises(ActionError, match=phrase) as info:
        env.step(actions)
    assert isinstance(info.value, ValueError)


def test_spaces_are_the_same_objects():
    env = colony.parallel_env(num_robots=3)
    assert env.observation_space("robot_0") is env.observation_space("robot_0")
    assert env.action_space("robot_2") is env.action_space("robot_2")
    assert env.observation_space("robot_0").shape == (7,)
    assert env.action_space("robot_0").high.tolist() == [env.robot.max_wheel_speed] * 2


def test_world_from_object_and_map_file(tmp_path):
    world = World.from_text("#######\n#.....#\n#.#...#\n#######\n")
    env = colony.parallel_env(world=world, num_robots=3)
    env.reset(seed=0)
    assert env.world is world
    path = tmp_path / "room.txt"
    world.save(path)
    env = colony.parallel_env(world=str(path), num_robots=3)
    env.reset(seed=0)
    assert env.world == world
    assert env.state_space.shape == (9,)


def test_unknown_world_lists_valid_names():
    with pytest.raises(ConfigError, match="maze, aggregate, empty"):
        colony.parallel_env(world="forest")


@pytest.mark.parametrize(
    "kwargs",
    [{"num_robots": 0}, {"max_cycles": 0}, {"render_mode": "ascii"}, {"sensor_noise": -1.0}, {"world_size": 2}],
)
def test_bad_construction_arguments(kwargs):
    with pytest.raises(ConfigError):
        colony.parallel_env(**kwargs)


def test_rgb_array_frame():
    env = colony.parallel_env(world="empty", num_robots=1, world_size=10, render_mode="rgb_array")
    env.reset(seed=0, options={"poses": np.array([[5.0, 5.0, 0.0]])})
    frame = env.render()
    assert frame.shape == (120, 120, 3) and frame.dtype == np.uint8
    # Corner pixel is the solid border; the robot's centre pixel is its colour.
    assert tuple(frame[2, 2]) == (60, 60, 70)
    assert tuple(frame[60, 58]) == (200, 40, 40)
    # A sensor ray runs east from the robot towards the wall.
    assert tuple(frame[60, 100]) == (30, 120, 220)


def test_interacting_env_places_discs_apart():
    env = colony.parallel_env(world="maze", num_robots=30, interact=True)
    _, infos = env.reset(seed=2)
    poses = np.stack([infos[a]["pose"] for a in env.agents])
    gaps = np.hypot(*(poses[:, None, :2] - poses[None, :, :2]).transpose(2, 0, 1))
    np.fill_diagonal(gaps, np.inf)
    assert gaps.min() >= 2 * env.robot.radius


@pytest.mark.parametrize(
    ("actions", "phrase"),
    [
        ({"robot_0": ["1", "2"], "robot_1": [0.0, 0.0]}, "'robot_0' must be two numbers"),
        ({"robot_0": [0.0, 0.0], "robot_1": [1 + 1j, 0]}, "'robot_1' must be two numbers"),
        ({"robot_0": [True, False], "robot_1": [True, True]}, "'robot_0' must be two numbers"),
        ({"robot_0": [0.0, 0.0], "robot_1": ["1", 2.0]}, "'robot_1' must be two numbers"),
        ([[0.0, 0.0], [0.0, 0.0]], "actions must be a dict"),
        (np.zeros((2, 2)), "actions must be a dict"),
    ],
)
def test_actions_that_are_not_numbers_or_not_a_dict_are_refused(actions, phrase):
    env = colony.parallel_env(world="empty", num_robots=2)
    env.reset(seed=0)
    with pytest.raises(ActionError, match=phrase):
        env.step(actions)


def test_reset_options_and_poses_must_be_what_they_say():
    env = colony.parallel_env(world="empty", num_robots=2)
    with pytest.raises(ConfigError, match=r"options = \[1, 2\]: allowed is None or a dict"):
        env.reset(seed=0, options=[1, 2])
    with pytest.raises(ConfigError, match="options\\['poses'\\] must be numbers"):
        env.reset(seed=0, options={"poses": [["a", "b", "c"], ["1", "2", "3"]]})
    with pytest.raises(ConfigError, match="options\\['poses'\\] must be numbers"):
        env.reset(seed=0, options={"poses": [["5", "5", "0"], ["6", "6", "0"]]})


def test_step_before_reset_says_to_reset():
    env = colony.parallel_env(world="empty", num_robots=1)
    with pytest.raises(ConfigError, match="has not been reset; call reset\\(\\) first"):
        env.step({"robot_0": [0.0, 0.0]})


def test_the_aec_env_takes_the_parallel_envs_arguments_by_position_and_name():
    import inspect

    import colony

    aec = colony.env("empty", 3, max_cycles=5)
    aec.reset(seed=0)
    assert aec.possible_agents == ["robot_0", "robot_1", "robot_2"]
    assert list(inspect.signature(colony.env).parameters)[:2] == ["world", "num_robots"]
