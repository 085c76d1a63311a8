"""StudyConfig: the paper's defaults, every key checked with a message naming key, value and range."""

import warnings

import pytest

from colony import cli
from colony.errors import ConfigError
from colony.study.config import (StudyConfig, choices, config_from_mapping, departures, format_seeds, load_toml,
                                 parse_seeds)


def test_defaults_are_the_papers_where_it_is_explicit():
    c = StudyConfig()
    assert (c.robots, c.repetitions, c.train_world, c.train_steps) == (10, 3, "maze", 50)
    assert c.steps == {"maze": 1000, "aggregate": 1000, "empty": 100}
    assert c.bias is False and c.acceptance == "example" and c.base_mutate_prob is None
    assert c.seeds == tuple(range(10)) and c.controllers == ("rule", "random", "neural")
    assert departures(c) == []
    assert departures(c.replace(bias=True)) == ["bias = True (paper: False, no bias term in eq. 3)"]


@pytest.mark.parametrize(("text", "seeds"), [("0-9", tuple(range(10))), ("3,5,20-22", (3, 5, 20, 21, 22)),
                                             ("7", (7,)), ([2, 1, 2], (1, 2)), (4, (4,))])
def test_seeds_parse(text, seeds):
    assert parse_seeds(text) == seeds


@pytest.mark.parametrize("text", ["", "a", "5-2", "-1", "1,,x", True, [-1]])
def test_bad_seeds_are_refused(text):
    with pytest.raises(ConfigError, match="seeds"):
        parse_seeds(text)


def test_seeds_format_back():
    assert format_seeds((0, 1, 2, 5, 7, 8)) == "0-2,5,7-8"


@pytest.mark.parametrize(("key", "value", "allowed"), [
    ("robots", 0, "integer from 1 to 10000"),
    ("robots", 2.5, "integer from 1"),
    ("trials", True, "integer from 1"),
    ("sensor_noise", -0.1, "number from 0 to 5"),
    ("sensor_noise", float("nan"), "number from 0"),
    ("bias", 1, "true or false"),
    ("acceptance", "population", "'dataset', 'example'"),
    ("train_world", "forest", "'maze', 'aggregate', 'empty'"),
    ("test_layouts", "new", "'training', 'unseen'"),
    ("base_mutate_prob", 0.0, "could be 0 never ends"),
    ("base_mutate_prob", 1e-9, "number from 0.0001 to 1"),
    ("controllers", ("random", "neural"), "'rule' is needed"),
    ("controllers", ("rule", "gradient_lbfgs"), "allowed is one of 'rule', 'random', 'neural'"),
])
def test_bad_values_name_key_value_and_range(key, value, allowed):
    with pytest.raises(ConfigError) as err:
        StudyConfig(**{key: value})
    assert str(err.value).startswith(f"{key} = ") and allowed in str(err.value)


def test_unknown_keys_are_refused(tmp_path):
    with pytest.raises(ConfigError, match="unknown key 'robot'"):
        config_from_mapping({"robot": 3})
    path = tmp_path / "s.toml"
    path.write_text('seeds = "0-1"\n[variants.a]\nbias = true\nhiden = 3\n')
    with pytest.raises(ConfigError, match="variants|unknown key 'hiden'"):
        load_toml(path)


def test_mutation_size_outside_the_papers_range_warns_not_refuses():
    with pytest.warns(UserWarning, match="outside the paper's 1-5%"):
        c = StudyConfig(mutation_fraction=0.2)
    assert c.notes and "mutation_fraction" in departures(c)[-1]
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        StudyConfig(mutation_fraction=0.05)


def test_flags_override_the_config_file(tmp_path, capsys):
    path = tmp_path / "s.toml"
    path.write_text('robots = 0\n')
    assert cli.main(["reproduce", "--config", str(path), "--out", str(tmp_path / "o")]) == 2
    assert "robots = 0: allowed is an integer from 1" in capsys.readouterr().err
    path.write_text('seeds = "0-1"\n[variants.x]\nbias = true\n')
    assert cli.main(["reproduce", "--config", str(path), "--out", str(tmp_path / "o")]) == 2
    assert "colony study" in capsys.readouterr().err


def test_one_simulation_per_controller_is_a_reading_of_the_paper_not_a_departure():
    c = StudyConfig(repetitions=1)
    assert departures(c) == []
    assert any(text.startswith("repetitions = 1: 'three simulations") and "one per controller" in text
               for text in choices(c))
    assert any(text.startswith("repetitions = 3:") and "three per controller" in text for text in choices(StudyConfig()))
    assert departures(StudyConfig(repetitions=2)) == [
        "repetitions = 2 (paper: 3, three simulations per environment (Sec. V))"]


def test_the_statistics_settings_do_not_change_a_tasks_key():
    c = StudyConfig()
    assert c.adjust is True and c.power is False and c.random_spread == 1.0
    assert c.replace(adjust=False, power=True, margin=0.1).key() == c.key()
    assert c.replace(random_spread=0.5).key() != c.key()  # the random controller changes the runs
    assert any("N(mean, 0.5 x the rule controller's" in text for text in choices(c.replace(random_spread=0.5)))
    with pytest.raises(ConfigError, match="adjust = 'yes'"):
        StudyConfig(adjust="yes")
