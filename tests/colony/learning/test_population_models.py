"""Population evaluation runs the robot models as the Swarm does: the same numbers, noise included."""

import numpy as np
import pytest

import colony
from colony.control.mlp import MLPController
from colony.control.rollout import run, run_side_by_side
from colony.controllers import RuleController
from colony.errors import ConfigError
from colony.learning.population import evaluate_networks, evaluate_rule
from colony.sim.robot_model import RobotModel, preset

WORLD = colony.make_world("maze", 30, seed=3)
POSES = colony.random_poses(WORLD, 6, np.random.default_rng(0))


@pytest.mark.parametrize("name", ["worn", "ir-sensors"])
@pytest.mark.parametrize("interact", [False, True])
def test_the_rule_controller_runs_as_under_the_swarm(name, interact):
    poses = colony.random_poses(WORLD, 6, np.random.default_rng(1), min_separation=0.6) if interact else POSES
    result = evaluate_rule(WORLD, poses, 200, robot_model=preset(name), rng=np.random.default_rng(5),
                           interact=interact)
    trajectory = run(WORLD, RuleController(), poses, 200, robot_model=preset(name), rng=np.random.default_rng(5),
                     interact=interact)
    assert np.array_equal(result.distance[0], trajectory.distance)
    ideal = evaluate_rule(WORLD, poses, 200, interact=interact)
    assert not np.array_equal(ideal.distance, result.distance)


def test_networks_meet_the_same_robot_in_each_slot():
    weights = np.random.default_rng(2).normal(0.0, 0.5, MLPController.chromosome_length(7, 10, 2, True))
    net = MLPController.from_chromosome(weights, n_inputs=7, n_hidden=10, n_outputs=2, bias=True,
                                        input_scale=1 / 5.0, output_scale=2.0)
    models = [preset("worn").replace(noise_sd_wu=0.0), RobotModel(wheel_gain=0.5)] * 3
    chromosomes = np.stack([net.to_chromosome()] * 2)
    result = evaluate_networks(WORLD, chromosomes, POSES, 150, robot_model=models)
    assert np.array_equal(result.distance[0], result.distance[1])
    runs = run_side_by_side(WORLD, [net], POSES[None], 150, robot_model=models)
    assert np.array_equal(result.distance[0], runs[0].distance)
    assert evaluate_networks(WORLD, chromosomes, POSES, 150, robot_model=RobotModel()).distance.tolist() == \
        evaluate_networks(WORLD, chromosomes, POSES, 150).distance.tolist()


def test_model_counts_and_generators_are_checked():
    with pytest.raises(ConfigError, match="give one, 6 .* or 12"):
        evaluate_rule(WORLD, np.stack([POSES, POSES]), 5, robot_model=[preset("worn")] * 5)
    with pytest.raises(ConfigError, match="seeded numpy.random.Generator"):
        evaluate_rule(WORLD, POSES, 5, robot_model=preset("ir-sensors"))
