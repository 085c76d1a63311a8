"""Population evaluation: the compiled controllers move robots exactly as the env and the core do."""

from __future__ import annotations

import numba
import numpy as np
import pytest

import colony
from colony.control.controllers import Centre, RandomController, RuleController
from colony.control.mlp import MLPController
from colony.control.rollout import Trajectory, run
from colony.errors import ConfigError
from colony.sim import dispatch
from colony.sim.robot import RobotSpec
from colony.learning.population import evaluate_controllers, evaluate_networks, evaluate_rule, floreano_term

STEPS = 150
N_WEIGHTS = MLPController.chromosome_length(7, 10, 2)


@pytest.fixture(scope="module")
def maze() -> colony.World:
    return colony.make_world("maze", 16, seed=4)


def _networks(count: int, seed: int) -> np.ndarray:
    """Random networks that drive forward (positive output biases) and turn on what they see.

    The first ignores its sensors, so it runs into walls and has moves refused.
    """
    rng = np.random.default_rng(seed)
    chromosomes = rng.normal(0.0, 0.7, (count, N_WEIGHTS))
    chromosomes[:, -2:] = rng.uniform(0.3, 0.8, (count, 2))
    chromosomes[0, :-2] = 0.0
    return chromosomes


def _env_run(world, controller, poses, steps, interact=False):
    """Distance, refused moves and stuck flags of one controller driven through the PettingZoo env."""
    n = len(poses)
    env = colony.parallel_env(world=world, num_robots=n, max_cycles=steps, interact=interact)
    obs, infos = env.reset(seed=0, options={"poses": poses})
    history = [np.stack([infos[a]["pose"] for a in env.possible_agents])]
    travelled, chosen = [], []
    while env.agents:
        actions = controller.act(np.stack([obs[a] for a in env.agents]))
        obs, rewards, _, _, infos = env.step(dict(zip(env.agents, actions)))
        travelled.append([rewards[a] for a in env.possible_agents])
        chosen.append(actions)
        history.append(np.stack([infos[a]["pose"] for a in env.possible_agents]))
    trajectory = Trajectory(np.array(history), np.array(travelled), np.array(chosen))
    wheels = np.clip(trajectory.actions.astype(np.float64), -2.0, 2.0)
    driven = 0.5 * (wheels[..., 0] + wheels[..., 1]) != 0.0
    refused = (driven & (trajectory.travelled == 0.0)).sum(axis=0)
    distance = np.zeros(n)
    for step in trajectory.travelled:  # summed step by step, as the env's infos["distance"]
        distance += step
    return distance, refused, trajectory.stuck()


def test_each_network_moves_its_robots_as_the_env_does(maze):
    rng = np.random.default_rng(1)
    chromosomes = _networks(3, seed=2)
    poses = np.stack([colony.random_poses(maze, 4, rng) for _ in range(3)])
    result = evaluate_networks(maze, chromosomes, poses, STEPS)
    assert result.distance.shape == result.refused.shape == result.stuck.shape == (3, 4)
    for p in range(3):
        distance, refused, stuck = _env_run(maze, MLPController.from_chromosome(chromosomes[p]), poses[p], STEPS)
        np.testing.assert_array_equal(result.distance[p], distance)
        np.testing.assert_array_equal(result.refused[p], refused)
        np.testing.assert_array_equal(result.stuck[p], stuck)
    # The comparison means something: robots moved, some were refused, not all ended stuck.
    assert (result.distance > 1.0).mean() > 0.5
    assert result.refused.sum() > 0
    assert not result.stuck.all()


def test_interacting_robots_match_the_env_with_interaction(maze):
    rng = np.random.default_rng(3)
    poses = colony.random_poses(maze, 6, rng, min_separation=0.5)
    chromosomes = _networks(1, seed=5)
    result = evaluate_networks(maze, chromosomes, poses[None], STEPS, interact=True)
    distance, refused, stuck = _env_run(maze, MLPController.from_chromosome(chromosomes[0]), poses, STEPS, True)
    np.testing.assert_array_equal(result.distance[0], distance)
    np.testing.assert_array_equal(result.refused[0], refused)
    np.testing.assert_array_equal(result.stuck[0], stuck)


def test_controllers_block_each_other_only_when_interacting():
    world = colony.make_world("empty", 12)
    # Two robots of two controllers drive head on along one row.
    poses = np.array([[[3.5, 5.5, 0.0]], [[5.0, 5.5, np.pi]]])
    forward = np.zeros((2, N_WEIGHTS))
    forward[:, -2:] = 0.5  # both wheels at 1 cell/s, whatever the readings
    apart = evaluate_networks(world, forward, poses, 20)
    together = evaluate_networks(world, forward, poses, 20, interact=True)
    np.testing.assert_allclose(apart.distance, 2.0)
    assert apart.refused.sum() == 0
    assert (together.distance < 1.5).all() and (together.refused > 0).all()


def test_a_network_does_the_same_alone_or_in_a_population(maze):
    rng = np.random.default_rng(6)
    chromosomes = _networks(4, seed=7)
    poses = colony.random_poses(maze, 5, rng)
    together = evaluate_networks(maze, chromosomes, poses, STEPS)
    alone = evaluate_networks(maze, chromosomes[2:3], poses, STEPS)
    np.testing.assert_array_equal(together.distance[2], alone.distance[0])
    np.testing.assert_array_equal(together.refused[2], alone.refused[0])
    # Shared (R, 3) poses give every network the same start: different networks, different runs.
    assert not np.array_equal(together.distance[0], together.distance[1])


@pytest.mark.parametrize("interact", [False, True])
def test_results_do_not_depend_on_the_thread_count(monkeypatch, interact):
    from colony.learning import population_loops

    world = colony.make_world("maze", 64, seed=1)
    rng = np.random.default_rng(8)
    chromosomes = _networks(8, seed=9)
    # Enough robots for the parallel loops (with interaction, the core's threshold), in many chunks.
    per = dispatch.PARALLEL_THRESHOLD // 8 if interact else 8
    poses = colony.random_poses(world, 8 * per, rng, min_separation=0.5).reshape(8, per, 3)
    ran = []
    for name in ("independent_parallel", "interacting_parallel", "independent_serial", "interacting_serial"):
        monkeypatch.setattr(population_loops, name, _logged(getattr(population_loops, name), name, ran))
    with colony.threads.budget(1):
        one = evaluate_networks(world, chromosomes, poses, 40, interact=interact)
    with colony.threads.budget(2):
        many = evaluate_networks(world, chromosomes, poses, 40, interact=interact)
    kind = "interacting" if interact else "independent"
    assert ran == [f"{kind}_serial", f"{kind}_parallel"]
    for name in ("distance", "refused", "stuck", "cells", "displacement", "turning", "stuck_steps", "first_stuck",
                 "floreano"):
        np.testing.assert_array_equal(getattr(one, name), getattr(many, name), err_msg=name)


class _Logged:
    """A compiled driver that notes its name each time population evaluation takes it."""

    def __init__(self, driver, name, ran):
        self.driver, self.name, self.ran = driver, name, ran

    @property
    def overloads(self):
        return self.driver.overloads

    def compile(self, signature):
        return self.driver.compile(signature)

    def get_overload(self, signature):
        self.ran.append(self.name)
        return self.driver.get_overload(signature)


def _logged(driver, name, ran):
    return _Logged(driver, name, ran)


@pytest.mark.parametrize(("rule", "sensors"), [
    (RuleController(), 7),
    (RuleController(gain=0.11, threshold=9.7, centre=Centre.BOTH), 7),
    # Rows of 8 or more readings, which numpy's sum adds pairwise, and a numpy float gain.
    (RuleController(gain=np.float64(2 / 15), centre=Centre.BOTH), 17),
])
def test_compiled_rule_matches_the_rule_controller_on_the_core(maze, rule, sensors):
    spec = RobotSpec(num_sensors=sensors, sensor_spacing_deg=90 / (sensors - 1))
    poses = colony.random_poses(maze, 8, np.random.default_rng(10))
    result = evaluate_rule(maze, poses, 300, spec, rule=rule)
    trajectory = run(maze, rule, poses, 300, spec)
    np.testing.assert_array_equal(result.distance[0], trajectory.distance)
    np.testing.assert_array_equal(result.stuck[0], trajectory.stuck())
    assert result.distance.min() > 5.0


def test_controller_objects_are_run_as_their_chromosomes(maze):
    chromosomes = _networks(2, seed=11)
    controllers = [MLPController.from_chromosome(c) for c in chromosomes]
    poses = colony.random_poses(maze, 3, np.random.default_rng(12))
    a = evaluate_controllers(maze, controllers, poses, 50)
    b = evaluate_networks(maze, chromosomes, poses, 50)
    np.testing.assert_array_equal(a.distance, b.distance)
    # Each controller's twin carries its own scaling: one run of two, as two runs of one.
    slower = MLPController.from_chromosome(chromosomes[1], output_scale=1.0)
    both = evaluate_controllers(maze, [controllers[0], slower], poses, 50)
    np.testing.assert_array_equal(both.distance[1], evaluate_controllers(maze, [slower], poses, 50).distance[0])
    np.testing.assert_array_equal(both.distance[0], a.distance[0])
    smaller = MLPController.from_chromosome(np.zeros(MLPController.chromosome_length(7, 4, 2)), n_hidden=4)
    with pytest.raises(ConfigError, match="differs in kind or shape"):
        evaluate_controllers(maze, [controllers[0], smaller], poses, 5)
    with pytest.raises(ConfigError, match="no compiled twin"):
        evaluate_controllers(maze, [RandomController(1.0, 0.1, np.random.default_rng(0))], poses, 5)


def test_bad_input_is_refused_with_the_value(maze):
    poses = colony.random_poses(maze, 2, np.random.default_rng(13))
    with pytest.raises(ConfigError, match=r"needs shape \(102,\)"):
        evaluate_networks(maze, np.zeros((2, 101)), poses, 5)
    with pytest.raises(ConfigError, match="solid cell"):
        evaluate_networks(maze, np.zeros((1, N_WEIGHTS)), np.array([[0.5, 0.5, 0.0]]), 5)
    with pytest.raises(ConfigError, match="poses of their own"):
        evaluate_networks(maze, np.zeros((2, N_WEIGHTS)), poses, 5, interact=True)
    with pytest.raises(ConfigError, match="steps = -1: allowed is an integer >= 0"):
        evaluate_networks(maze, np.zeros((1, N_WEIGHTS)), poses, -1)
    with pytest.raises(ConfigError, match="NaN"):
        evaluate_networks(maze, np.full((1, N_WEIGHTS), np.nan), poses, 5)


class _Readings:
    """A recorder keeping every step's readings and chosen actions."""

    columns = ()

    def __init__(self):
        self.observations, self.actions = [], []

    def append(self, observations, actions, robot_ids, step, **columns):
        self.observations.append(np.array(observations))
        self.actions.append(np.array(actions))


def _assert_measures_match(result, p, trajectory, steps):
    np.testing.assert_array_equal(result.cells[p], trajectory.cells_visited())
    np.testing.assert_allclose(result.displacement[p], trajectory.displacement, rtol=0, atol=1e-12)
    np.testing.assert_allclose(result.turning[p], trajectory.turning, rtol=0, atol=1e-12)
    np.testing.assert_array_equal(result.stuck_steps[p], trajectory.stuck_steps()[1:].sum(axis=0))
    np.testing.assert_array_equal(result.first_stuck[p], trajectory.first_stuck())
    np.testing.assert_array_equal(result.stuck_steps[p] / steps, trajectory.stuck_fraction())


def test_behaviour_measures_equal_the_trajectorys(maze):
    rng = np.random.default_rng(21)
    chromosomes = _networks(4, seed=22)
    poses = np.stack([colony.random_poses(maze, 5, rng) for _ in range(4)])
    result = evaluate_networks(maze, chromosomes, poses, 400)
    for p in range(4):
        net = MLPController.from_chromosome(chromosomes[p])
        readings = _Readings()
        trajectory = run(maze, net, poses[p], 400, writer=readings)
        _assert_measures_match(result, p, trajectory, 400)
        # Floreano and Mondada's term from the recorded readings and actions, step by step.
        wheels = np.clip(np.array(readings.actions, np.float64), -2.0, 2.0)
        nearest = np.array(readings.observations, np.float64).min(axis=2)
        term = ((wheels[..., 0] + wheels[..., 1]) / 4.0 * (1 - np.sqrt(np.abs(wheels[..., 0] - wheels[..., 1]) / 4.0))
                * (nearest / 5.0))
        np.testing.assert_allclose(result.floreano[p], term.mean(axis=0), rtol=1e-9, atol=1e-12)
    # The comparison means something: some robots got stuck part-way, some explored.
    assert (result.first_stuck > 0).any() and (result.first_stuck == -1).any()
    assert result.cells.max() > 10 and (result.stuck_steps > 0).any()
    rule = evaluate_rule(maze, poses[0], 400)
    _assert_measures_match(rule, 0, run(maze, RuleController(), poses[0], 400), 400)


def test_behaviour_measures_of_interacting_robots_equal_the_envs(maze):
    rng = np.random.default_rng(23)
    poses = colony.random_poses(maze, 6, rng, min_separation=0.5)
    chromosomes = _networks(1, seed=24)
    result = evaluate_networks(maze, chromosomes, poses[None], 300, interact=True)
    net = MLPController.from_chromosome(chromosomes[0])
    env = colony.parallel_env(world=maze, num_robots=6, max_cycles=300, interact=True)
    obs, infos = env.reset(seed=0, options={"poses": poses})
    history = [np.stack([infos[a]["pose"] for a in env.possible_agents])]
    travelled = []
    while env.agents:
        actions = net.act(np.stack([obs[a] for a in env.agents]))
        obs, rewards, _, _, infos = env.step(dict(zip(env.agents, actions)))
        travelled.append([rewards[a] for a in env.possible_agents])
        history.append(np.stack([infos[a]["pose"] for a in env.possible_agents]))
    trajectory = Trajectory(np.array(history), np.array(travelled), np.zeros((300, 6, 2), np.float32))
    _assert_measures_match(result, 0, trajectory, 300)


def test_floreano_term_by_hand():
    assert floreano_term(2.0, 2.0, 5.0, 2.0, 5.0) == 1.0  # full speed, straight, nothing in sight
    assert floreano_term(2.0, -2.0, 5.0, 2.0, 5.0) == 0.0  # spinning on the spot
    assert floreano_term(2.0, 1.0, 2.5, 2.0, 5.0) == pytest.approx(0.75 * 0.5 * 0.5)
    assert floreano_term(-2.0, -2.0, 5.0, 2.0, 5.0) == -1.0  # backwards counts against
    assert floreano_term(9.0, 9.0, 0.0, 2.0, 5.0) == 0.0  # clipped speed, touching a wall


def test_a_robot_walled_in_is_stuck_from_the_window_on():
    world = colony.make_world("empty", 8)
    poses = np.array([[1.5, 1.5, np.pi]])  # facing the border: every forward move is refused
    forward = np.zeros((1, N_WEIGHTS))
    forward[:, -2:] = 0.5
    r = evaluate_networks(world, forward, poses, 250, stuck_window=100)
    assert r.distance[0, 0] < 1.0 and r.cells[0, 0] == 1 and r.displacement[0, 0] < 1.0
    assert r.first_stuck[0, 0] == 100 and r.stuck_steps[0, 0] == 151  # steps 100..250
    short = evaluate_networks(world, forward, poses, 60, stuck_window=100)
    assert short.first_stuck[0, 0] == -1 and short.stuck_steps[0, 0] == 0 and short.stuck[0, 0]
