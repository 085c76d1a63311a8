"""The explore fitness (travel and explore at least as the rule controller, in every world) and extra worlds."""

import numpy as np
import pytest

from colony.errors import ConfigError
from colony.learning.evolution import EvolutionConfig, evolve, explore_score, scenarios, score
from colony.learning.population import PopulationResult


def _result(distance, cells):
    distance, cells = np.atleast_2d(np.asarray(distance, float)), np.atleast_2d(np.asarray(cells))
    zeros = np.zeros(distance.shape)
    return PopulationResult(distance=distance, refused=zeros.astype(np.int64), stuck=zeros.astype(bool), steps=10,
                            cells=cells.astype(np.int64), displacement=zeros, turning=zeros,
                            stuck_steps=zeros.astype(np.int64), first_stuck=zeros.astype(np.int64) - 1,
                            floreano=zeros)


def test_explore_is_the_worst_world_of_the_worse_measure_against_the_rule():
    # Three candidates (rows), one robot each; the rule travels 10 and covers 20 cells in every layout.
    rule = _result([[10.0]], [[20]])
    maze = [_result([[20.0], [12.0], [20.0]], [[60], [24], [60]]), _result([[10.0], [12.0], [8.0]], [[40], [24], [40]])]
    aggregate = _result([[15.0], [11.0], [13.0]], [[10], [22], [30]])
    fitness = explore_score([*maze, aggregate], [rule] * 3, ["maze", "maze", "aggregate"])
    # Candidate 0: maze min(2, 3) and min(1, 2) average 1.5, but Aggregate's cells are half the rule's: 0.5.
    # Candidate 1: maze 1.2, Aggregate min(1.1, 1.1) = 1.1.
    # Candidate 2: maze layouts 2 and 0.8 average 1.4 (a world's layouts are averaged), Aggregate min(1.3, 1.5).
    np.testing.assert_allclose(fitness, [0.5, 1.1, 1.3])
    assert fitness.argmin() == 0  # no surplus in mazes buys a shortfall in Aggregate World


def test_explore_cannot_be_scored_per_robot():
    with pytest.raises(ConfigError, match="explore_score"):
        score(EvolutionConfig(fitness="explore"), _result([[1.0]], [[1]]))


def test_extra_worlds_add_their_layouts_and_leave_the_first_worlds_draws_alone():
    base = EvolutionConfig(worlds=2, world_size=16, robots=3)
    both = EvolutionConfig(worlds=2, world_size=16, robots=3, extra_worlds=["aggregate"])
    alone, mixed = scenarios(base, 4), scenarios(both, 4)
    assert [w.name for w, _ in mixed] == ["maze", "maze", "aggregate", "aggregate"]
    for (w1, p1), (w2, p2) in zip(alone, mixed[:2]):
        assert np.array_equal(w1.solid, w2.solid) and np.array_equal(p1, p2)
    assert not np.array_equal(scenarios(both, 5)[2][1], mixed[2][1])  # fresh every generation
    fixed = EvolutionConfig(worlds=1, world_size=16, robots=3, extra_worlds=["aggregate"], fresh_worlds=False)
    g0, g1 = scenarios(fixed, 0), scenarios(fixed, 1)
    assert np.array_equal(g0[1][0].solid, g1[1][0].solid) and not np.array_equal(g0[1][1], g1[1][1])


def test_extra_worlds_are_checked_and_kept_out_of_the_settings_when_none():
    assert "extra_worlds" not in EvolutionConfig().to_dict()
    config = EvolutionConfig(extra_worlds=("aggregate",))
    assert config.to_dict()["extra_worlds"] == ["aggregate"]
    assert EvolutionConfig.from_mapping(config.to_dict()) == config
    for bad, told in (("aggregate", "list"), (["maze"], "other than"), (["empty", "empty"], "distinct"),
                      (["moon"], "extra_worlds")):
        with pytest.raises(ConfigError, match=told):
            EvolutionConfig(extra_worlds=bad)


def test_an_explore_run_keeps_the_network_that_meets_the_rule_best():
    config = EvolutionConfig(fitness="explore", extra_worlds=["aggregate"], worlds=1, world_size=16, robots=2,
                             steps=60, generations=2, population=4, seed=3)
    result = evolve(config)
    assert result.generations == 2 and np.isfinite(result.curve[:, 2:5]).all()
    assert result.curve[:, 2].max() >= result.curve[:, 3].max()  # best >= mean, on the rule-relative scale
    assert 0 <= result.curve[-1, 4] < 5


def test_an_ideal_robot_is_kept_out_of_the_settings_so_earlier_runs_resume():
    # studies/evolved_networks.py and `colony evolve --resume` reuse a run whose stamped settings match.
    assert not {"robot_model", "randomise_robot_model"} & set(EvolutionConfig().to_dict())
    for config in (EvolutionConfig(robot_model="worn"), EvolutionConfig(randomise_robot_model=True)):
        settings = config.to_dict()
        assert (settings["robot_model"], settings["randomise_robot_model"]) == (config.robot_model,
                                                                                config.randomise_robot_model)
        assert EvolutionConfig.from_mapping(settings) == config
