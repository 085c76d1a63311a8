import numpy as np
import pytest

import colony
from colony import ConfigError, make_world, random_poses
from colony.control.controllers import Centre, Controller, RandomController, RuleController
from colony.control.mlp import MLPController
from colony.control.random_speed import rule_speed_stats
from colony.control.rollout import run, run_env


def test_all_controllers_satisfy_the_protocol():
    rng = np.random.default_rng(0)
    mlp = MLPController.from_chromosome(
        rng.normal(size=MLPController.chromosome_length(7, 4, 2)), n_inputs=7, n_hidden=4, n_outputs=2,
        input_scale=0.2, output_scale=2.0,
    )
    for controller in (RuleController(), RandomController(1.0, 0.5, rng), mlp):
        assert isinstance(controller, Controller)
        for n in (0, 1, 13):
            actions = controller.act(np.full((n, 7), 2.0, dtype=np.float32))
            assert actions.shape == (n, 2) and actions.dtype == np.float32


def test_rule_one_wheels_follow_the_opposite_side():
    rule = RuleController(gain=0.1, threshold=0.0)
    obs = np.array([[1, 2, 3, 9, 4, 5, 6]], dtype=np.float32)
    left, right = rule.act(obs)[0]
    assert left == pytest.approx(0.1 * (1 + 2 + 3))  # right-hand sensors 0..2
    assert right == pytest.approx(0.1 * (4 + 5 + 6))  # left-hand sensors 4..6
    both = RuleController(gain=0.1, threshold=0.0, centre=Centre.BOTH).act(obs)[0]
    assert both.tolist() == pytest.approx([0.1 * 10.5, 0.1 * 19.5])


def test_rule_one_veers_away_from_a_near_obstacle():
    # Wall close on the left (sensors 4..6 short): the right wheel slows, so the robot turns right.
    obs = np.array([[5, 5, 5, 3, 0.5, 0.5, 0.5]], dtype=np.float32)
    left, right = RuleController().act(obs)[0]
    assert left > right > 0


def test_rule_two_reverses_the_right_wheel_in_corners():
    rule = RuleController(gain=0.1, threshold=7.0)
    obs = np.full((2, 7), 0.9, dtype=np.float32)
    obs[1] = 1.1
    actions = rule.act(obs)
    assert actions[0, 1] == pytest.approx(-0.1 * 2.7) and actions[0, 0] == pytest.approx(0.27)
    assert actions[1, 1] == pytest.approx(0.1 * 3.3)


def test_rule_controller_wanders_the_maze_without_getting_stuck():
    world = make_world("maze", 40, seed=3)
    poses = random_poses(world, 10, np.random.default_rng(3))
    trajectory = run(world, RuleController(), poses, 1000)
    assert trajectory.stuck().sum() <= 1
    assert trajectory.distance.mean() > 0.6 * 1000 * colony.RobotSpec().max_step


def test_random_controller_is_seeded_and_ignores_sensors():
    a = RandomController(1.0, 0.5, np.random.default_rng(4)).act(np.zeros((500, 7)))
    b = RandomController(1.0, 0.5, np.random.default_rng(4)).act(np.full((500, 7), 5.0))
    np.testing.assert_array_equal(a, b)
    assert a.mean() == pytest.approx(1.0, abs=0.05) and a.std() == pytest.approx(0.5, abs=0.05)


def test_random_speed_is_measured_from_the_rule_controller():
    world = make_world("maze", 30, seed=0)
    mean, spread = rule_speed_stats(world, num_robots=5, steps=300, rng=np.random.default_rng(0))
    trajectory = run(world, RuleController(), random_poses(world, 5, np.random.default_rng(0)), 300)
    assert mean == pytest.approx(float(trajectory.actions.mean()))
    assert spread == pytest.approx(float(trajectory.actions.std()))
    assert 0 < mean < colony.RobotSpec().max_wheel_speed and spread > 0


@pytest.mark.parametrize("kwargs", [{"gain": 0.0}, {"gain": np.nan}, {"threshold": -1.0}, {"centre": "left"}])
def test_bad_rule_parameters(kwargs):
    with pytest.raises((ConfigError, ValueError)):
        RuleController(**kwargs)


def test_random_controller_requires_a_generator():
    with pytest.raises(ConfigError, match="Generator"):
        RandomController(1.0, 0.5, rng=0)
    with pytest.raises(ConfigError, match="spread"):
        RandomController(1.0, -0.5, rng=np.random.default_rng())


def test_bad_observation_shape():
    with pytest.raises(ConfigError, match="shape"):
        RuleController().act(np.zeros(7))


def test_env_helper_matches_the_batched_core():
    env = colony.parallel_env(world="aggregate", num_robots=6, max_cycles=200)
    env.reset(seed=9)
    poses = env.swarm.poses.copy()
    totals = run_env(env, RuleController(), seed=9, options={"poses": poses})
    trajectory = run(env.world, RuleController(), poses, 200)
    np.testing.assert_allclose([totals[a] for a in env.possible_agents], trajectory.distance, rtol=0, atol=1e-9)


def test_stuck_means_confined_not_back_where_it_was():
    from colony.control.rollout import Trajectory

    steps = 150
    t = np.arange(steps + 1)
    circling = np.stack([10 + 2 * np.cos(t / 10), 10 + 2 * np.sin(t / 10), t / 10], axis=1)
    pinned = np.stack([5 + 0.05 * np.sin(t), np.full(steps + 1, 5.0), np.zeros(steps + 1)], axis=1)
    escaped = pinned.copy()
    escaped[-30:, 0] += np.linspace(0, 3, 30)
    poses = np.stack([circling, pinned, escaped], axis=1)
    trajectory = Trajectory(poses=poses, travelled=np.zeros((steps, 3)), actions=np.zeros((steps, 3, 2), np.float32))
    assert trajectory.stuck().tolist() == [False, True, False]
