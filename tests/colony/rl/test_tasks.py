"""Registered tasks: gymnasium.make and make_vec by id, PettingZoo-style constructors by name."""

import subprocess
import sys

import gymnasium
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import colony
from colony.controllers import RuleController
from colony.errors import ConfigError
from colony.rl.tasks import TASKS, RobotEnv
from colony.rl.vector_env import ColonyVectorEnv
from colony.sim.worldgen import WORLD_NAMES


@pytest.mark.filterwarnings("ignore:.*symmetric and normalized space")  # wheel speeds keep their units
@pytest.mark.parametrize("world", [w.value for w in WORLD_NAMES])
def test_every_world_is_a_gymnasium_id_whose_env_is_parallel_envs_one_robot(world):
    gym_id = f"colony/{world.capitalize()}-v0"
    env = gymnasium.make(gym_id, world_size=14, max_cycles=30, reward="coverage")
    check_env(env.unwrapped, skip_render_check=True)
    observation, info = env.reset(seed=3)
    reference = colony.parallel_env(world=world, num_robots=1, world_size=14, max_cycles=30, reward="coverage")
    expected, expected_info = reference.reset(seed=3)
    np.testing.assert_array_equal(observation, expected["robot_0"])
    np.testing.assert_array_equal(info["pose"], expected_info["robot_0"]["pose"])
    rule = RuleController()
    for step in range(30):
        observation, reward, terminated, truncated, _ = env.step(rule.act(observation[None])[0])
        expected, rewards, _, truncations, _ = reference.step({"robot_0": rule.act(expected["robot_0"][None])[0]})
        assert reward == rewards["robot_0"] and not terminated and truncated == truncations["robot_0"]
    assert truncated  # after max_cycles
    assert getattr(colony, TASKS[f"{world}_v0"].name).parallel_env(num_robots=2).possible_agents == ["robot_0",
                                                                                                     "robot_1"]


def test_make_vec_gives_the_batched_vector_env_not_copies():
    envs = gymnasium.make_vec("colony/Maze-v0", num_envs=12, num_worlds=3, world_size=14, max_cycles=20)
    assert isinstance(envs, ColonyVectorEnv) and envs.num_envs == 12 and envs.num_worlds == 3
    direct = colony.vector_env("maze", 4, num_worlds=3, world_size=14, max_cycles=20)
    np.testing.assert_array_equal(envs.reset(seed=5)[0], direct.reset(seed=5)[0])
    assert gymnasium.make_vec("colony/Empty-v0", num_envs=5).robots_per_world == 5
    with pytest.raises(ConfigError, match="split evenly"):
        gymnasium.make_vec("colony/Maze-v0", num_envs=10, num_worlds=3)


def test_the_pettingzoo_style_constructors_name_their_world():
    assert colony.aggregate_v0.parallel_env(world_size=14).world_source == "aggregate"
    assert colony.empty_v0.vector_env(world_size=14).reset(seed=0)[0].shape == (10, 7)
    assert colony.maze_v0.env(num_robots=2).possible_agents == ["robot_0", "robot_1"]
    assert colony.maze_v0.gym_id == "colony/Maze-v0" and colony.maze_v0.name == "maze_v0"


def test_registering_again_changes_nothing_and_one_robot_env_refuses_many():
    from colony.rl.tasks import register_tasks

    spec = gymnasium.spec("colony/Maze-v0")
    register_tasks()
    assert gymnasium.spec("colony/Maze-v0") is spec
    with pytest.raises(ConfigError, match="make_vec"):
        RobotEnv(num_robots=3)


def test_the_module_colon_id_form_imports_colony_itself():
    code = ("import gymnasium, sys; env = gymnasium.make('colony:colony/Maze-v0', world_size=12); "
            "print(env.reset(seed=0)[0].shape)")
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    assert done.stdout.strip() == "(7,)"
