"""Fitness evolution on a robot model and under domain randomisation: the draws, their seeds, the held-out check."""

import numpy as np
import pytest

from colony.errors import ConfigError
from colony.learning import evolution
from colony.learning.evolution_config import EvolutionConfig
from colony.sim.robot_model import preset

SMALL = {"world_size": 12, "worlds": 2, "robots": 3, "steps": 40, "generations": 2, "population": 4}


def test_the_ideal_robot_draws_nothing():
    config = EvolutionConfig(**SMALL, randomise_robot_model=True)
    cases = evolution.scenarios(config, 0)
    assert evolution.robots(config, 0, cases) == [(None, None)] * 2


def test_randomised_robots_differ_per_robot_and_case_and_follow_the_seed():
    config = EvolutionConfig(**SMALL, robot_model="worn", randomise_robot_model=True)
    cases = evolution.scenarios(config, 3)
    drawn = evolution.robots(config, 3, cases)
    models = [m for model, _ in drawn for m in model]
    assert len(models) == 6 and len(set(models)) == 6 and preset("worn") not in models
    again = evolution.robots(config, 3, cases)
    assert [m for model, _ in again for m in model] == models
    assert [m for model, _ in evolution.robots(config, 4, cases) for m in model] != models
    fixed = evolution.robots(EvolutionConfig(**SMALL, robot_model="worn"), 3, cases)
    assert [model for model, _ in fixed] == [preset("worn")] * 2


def test_evolution_on_a_model_is_reproducible_and_differs_from_the_ideal_robot():
    worn = EvolutionConfig(**SMALL, robot_model="worn", randomise_robot_model=True)
    first, second = evolution.evolve(worn), evolution.evolve(worn)
    assert np.array_equal(first.curve[:, 2:], second.curve[:, 2:])
    ideal = evolution.evolve(EvolutionConfig(**SMALL))
    assert not np.array_equal(ideal.curve[:, 2:], first.curve[:, 2:])
    on_worn = evolution.held_out(worn, first.controller, layouts=2)
    on_ir = evolution.held_out(worn, first.controller, layouts=2, robot_model="ir-sensors")
    assert on_worn["rule_distance"] != on_ir["rule_distance"]
    assert on_worn == evolution.held_out(worn, first.controller, layouts=2, robot_model="worn")


def test_a_bad_robot_model_is_refused_before_a_run():
    with pytest.raises(ConfigError, match="EvolutionConfig.robot_model = 'shiny'"):
        EvolutionConfig(robot_model="shiny")
    with pytest.raises(ConfigError, match="randomise_robot_model"):
        EvolutionConfig(randomise_robot_model=1)


def test_a_model_whose_period_the_simulator_step_cannot_count_is_refused_before_a_run(tmp_path):
    odd = tmp_path / "odd.toml"
    preset("worn").replace(period_s=0.03).save(odd)
    with pytest.raises(ConfigError, match="cycles of 0.03 s, but it runs in steps of 0.1 s"):
        EvolutionConfig(robot_model=str(odd))
    control = tmp_path / "control.toml"
    preset("worn").replace(latency_cycles=5, period_s=0.02).save(control)  # five 0.02 s cycles: one 0.1 s step
    assert EvolutionConfig(robot_model=str(control)).robot_model == str(control)


def test_colony_evolve_takes_the_robot_model_flags(tmp_path, capsys):
    import argparse

    from colony import cli
    from colony.commands.evolve import _config

    assert cli.main(["evolve", "--out", str(tmp_path / "n.npz"), "--eval-robot-model", "shiny"]) == 2
    assert "--eval-robot-model = 'shiny'" in capsys.readouterr().err and not any(tmp_path.iterdir())
    assert cli.main(["evolve", "--out", str(tmp_path / "n.npz"), "--robot-model", "shiny"]) == 2
    assert "robot_model = 'shiny'" in capsys.readouterr().err and not any(tmp_path.iterdir())
    flags = dict.fromkeys(("world", "seed", "optimizer", "fitness", "generations", "seconds", "config", "extra_worlds"))
    config = _config(argparse.Namespace(**flags, robot_model="worn", randomise=True))
    assert config.robot_model == "worn" and config.randomise_robot_model is True
    plain = _config(argparse.Namespace(**flags, robot_model=None, randomise=None))
    assert plain == EvolutionConfig()
