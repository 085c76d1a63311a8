"""StudyConfig: the paper's defaults, every key checked with a message naming key, value and range."""

import warnings
from pathlib import Path

import pytest

from colony import cli
from colony.errors import ConfigError
from colony.learning.training import TrainingConfig
from colony.study.config import (MarginBasis, StudyConfig, config_from_mapping, format_seeds, layered, load_toml,
                                 parse_seeds)
from colony.study.paper_settings import choices, departures


def test_defaults_are_the_papers_where_it_is_explicit():
    c = StudyConfig()
    assert (c.robots, c.repetitions, c.train_world, c.train_steps) == (10, 3, "maze", 50)
    assert c.steps == {"maze": 1000, "aggregate": 1000, "empty": 100}
    assert c.training.bias is False and c.training.acceptance == "example" and c.training.base_mutate_prob is None
    assert c.training.trials == 1_000_000 and c.evolution.bias is False  # the paper's eq. 3 for every learner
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
    ("sensor_noise", -0.1, "number from 0 to 5"),
    ("sensor_noise", float("nan"), "number from 0"),
    ("train_world", "forest", "'maze', 'aggregate', 'empty'"),
    ("test_layouts", "new", "'training', 'unseen'"),
    ("controllers", ("random", "neural"), "'rule' is needed"),
    ("controllers", ("rule", "rule"), "give distinct names"),
])
def test_bad_values_name_key_value_and_range(key, value, allowed):
    with pytest.raises(ConfigError) as err:
        StudyConfig(**{key: value})
    assert str(err.value).startswith(f"{key} = ") and allowed in str(err.value)


@pytest.mark.parametrize(("key", "value", "allowed"), [
    ("trials", True, "integer from 1 to 1000000000"),
    ("hidden", 1001, "integer from 1 to 1000"),
    ("bias", 1, "true or false"),
    ("acceptance", "population", "'dataset', 'example'"),
    ("base_mutate_prob", 0.0, "number > 0 and <= 1"),
])
def test_bad_training_values_name_the_training_key_and_its_one_bound(key, value, allowed):
    for form in ({"training": {key: value}}, {key: value}):  # the [training] table, and results.json's settings
        with pytest.raises(ConfigError) as err:
            config_from_mapping(form)
        assert str(err.value).startswith("config: [training]") and allowed in str(err.value)
    with pytest.raises(ConfigError) as direct:  # the same bound where TrainingConfig is made directly
        TrainingConfig(**{key: value})
    assert allowed in str(direct.value)


def test_a_study_refuses_a_wall_time_training_budget():
    with pytest.raises(ConfigError, match="must be a number of trials"):
        StudyConfig(training=TrainingConfig(trials=None, max_seconds=5.0))


def test_the_evolution_table_sets_the_evolved_learners_config_but_not_the_studys_world_or_seed():
    c = config_from_mapping({"evolution": {"generations": 7, "fitness": "distance"}})
    assert (c.evolution.generations, c.evolution.fitness, c.evolution.bias) == (7, "distance", False)
    assert c.settings()["evolution"]["generations"] == 7 and "evolution" not in StudyConfig().settings()
    assert config_from_mapping(c.settings()) == c  # settings() reads back as the same config
    assert c.key() != StudyConfig().key()  # the evolved runs change: a resumed task is not reused
    for key in ("world_size", "steps", "seed", "max_seconds"):
        with pytest.raises(ConfigError, match=f"unknown key {key!r} in \\[evolution\\]"):
            config_from_mapping({"evolution": {key: 1}})
    with pytest.raises(ConfigError, match="\\[evolution\\] generations"):
        config_from_mapping({"evolution": {"generations": 0}})


def test_a_training_key_outside_its_table_is_read_with_a_deprecation_naming_the_table(tmp_path):
    path = tmp_path / "old.toml"
    path.write_text('trials = 5000\n[variants.a]\nbias = true\n[variants.b.training]\nhidden = 4\n')
    with pytest.warns(FutureWarning) as caught:
        base, variants = load_toml(path)
    texts = [str(w.message) for w in caught]
    assert any("'trials' outside a [training] table is deprecated" in t and "under [training]" in t for t in texts)
    assert any("'bias'" in t and "(variants.a.training)" in t for t in texts) and len(texts) == 2
    assert base == {"training": {"trials": 5000}} and variants["a"] == {"training": {"bias": True}}
    # A variant's [training] table is laid over the base's key by key, as the study command does.
    from colony.study.config import layered

    both = config_from_mapping(layered(base, variants["b"]))
    assert (both.training.trials, both.training.hidden) == (5000, 4)
    with pytest.raises(ConfigError, match="given both at the top level and in \\[training\\]"):
        config_from_mapping({"trials": 10, "training": {"trials": 20}})


def test_unknown_keys_are_refused(tmp_path):
    with pytest.raises(ConfigError, match="unknown key 'robot'"):
        config_from_mapping({"robot": 3})
    path = tmp_path / "s.toml"
    path.write_text('seeds = "0-1"\n[variants.a]\nbias = true\nhiden = 3\n')
    with pytest.raises(ConfigError, match="variants|unknown key 'hiden'"):
        load_toml(path)


def test_mutation_size_outside_the_papers_range_warns_not_refuses():
    with pytest.warns(UserWarning, match="outside the paper's 1% to 5%") as caught:
        c = config_from_mapping({"training": {"mutation_fraction": 0.2}})
    assert len(caught) == 1  # warned once, where the training config is made
    assert c.notes and "mutation_fraction" in departures(c)[-1]
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        config_from_mapping({"training": {"mutation_fraction": 0.05}})


def test_flags_override_the_config_file(tmp_path, capsys):
    path = tmp_path / "s.toml"
    path.write_text('robots = 0\n')
    assert cli.main(["reproduce", "--config", str(path), "--out", str(tmp_path / "o")]) == 2
    assert "robots = 0: allowed is an integer from 1" in capsys.readouterr().err
    path.write_text('seeds = "0-1"\n[variants.x.training]\nbias = true\n')
    assert cli.main(["reproduce", "--config", str(path), "--out", str(tmp_path / "o")]) == 2
    assert "colony study" in capsys.readouterr().err


STUDY_TOML = b"""seeds = "0-9"
robots = 10
world_size = 40
train_world = "maze"
sensor_noise = 0.1
controllers = ["rule", "random", "neural"]

[training]
bias = false
trials = 1_000_000

[variants.paper]

[variants.noisy]
sensor_noise = 0.5
actuator_noise = 0.2
"""
TOML_TOKENS = (b"1e999", b"inf", b"nan", b"-1", b"99999999999999999999", b"1_000_000_000", b'"0-1000000000"',
               b'"0-1_000_000_000"', b"[[", b"]]", b"{}", b"[]", b"true", b'"/srv/x"', b'"../.."', b"\xff\xfe",
               b"1979-05-27T07:32:00Z", b"0x7fffffff", b"[" * 60, b"[variants.x]\n", b'"con"', b"seeds = ")


def test_mutated_study_configs_are_refused_with_config_errors_only(tmp_path):
    """Seeded mutations of a valid study TOML: each loads to valid configs or raises ConfigError."""
    import warnings

    from colony import validate
    from mutation import Mutator, fuzz_files

    def load(path):
        base, variants = load_toml(path)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            return [config_from_mapping({**base, **over}, where=name) for name, over in (variants or {"": {}}).items()] \
                + [list(variants)]

    def check(loaded, data):
        for name in loaded[-1]:
            assert validate.path_component(name, "variant") == name

    outcome = fuzz_files(load, STUDY_TOML, tmp_path, ".toml", count=3000, mutator=Mutator(7, TOML_TOKENS),
                         allowed=ConfigError, check=check)
    print(f"study TOML: {outcome}")
    assert outcome.escapes == [], outcome.escapes[:5]
    assert outcome.accepted > 30 and outcome.refused > 1000  # the mutants reach the checks of both kinds


@pytest.mark.parametrize("name", ["{elsewhere}", "../../escaped", "..", "a/b", "con", ".colony.lock"])
def test_a_variant_name_that_is_not_one_folder_name_is_refused_before_anything_is_written(tmp_path, capsys, name):
    elsewhere = tmp_path / "srv" / "elsewhere"
    name = name.format(elsewhere=elsewhere)
    config = tmp_path / "v.toml"
    config.write_text(f'seeds = "0"\n[variants."{name}"]\n')
    out = tmp_path / "deep" / "o"
    assert cli.main(["study", str(config), "--out", str(out), "--quiet", "--jobs", "1"]) == 2
    assert f"variant name = {name!r}: allowed is a single file name" in capsys.readouterr().err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["v.toml"]  # neither --out nor anything beside it


def test_variant_names_that_differ_only_in_case_are_refused(tmp_path):
    config = tmp_path / "v.toml"
    config.write_text('[variants.Paper]\n[variants.paper.training]\nbias = true\n')
    with pytest.raises(ConfigError, match="'Paper' and 'paper' differ only in case"):
        load_toml(config)


@pytest.mark.parametrize("seeds", ['"0-1_000_000_000"', '"0-1000000000"', '"0-20000000"'])
def test_a_huge_seeds_range_is_refused_at_once(tmp_path, seeds):
    import time

    config = tmp_path / "s.toml"
    config.write_text(f"seeds = {seeds}\n")
    start = time.process_time()
    with pytest.raises(ConfigError, match=r"^seeds = .*allowed is"):
        config_from_mapping(load_toml(config)[0])
    assert time.process_time() - start < 1.0


def test_a_huge_seeds_flag_is_a_message(tmp_path, capsys):
    with pytest.raises(SystemExit):
        cli.main(["reproduce", "--seeds", "0-20000000", "--out", str(tmp_path / "o")])
    assert "at most 100000 ids" in capsys.readouterr().err
    assert not (tmp_path / "o").exists()


def test_a_config_that_is_not_utf8_names_the_byte(tmp_path):
    config = tmp_path / "bad.toml"
    config.write_bytes(b'seeds = "0-2"\nrobots = 1\xff0\n')
    with pytest.raises(ConfigError, match=r"bad.toml' is not UTF-8 text: byte 0xff at offset 24 \(line 2, column 11\)"):
        load_toml(config)


def test_an_oversized_or_deeply_nested_config_is_refused(tmp_path):
    config = tmp_path / "big.toml"
    config.write_text("# " + "x" * (1 << 20) + "\n")
    with pytest.raises(ConfigError, match="larger than 1,048,576 bytes, more than a study config holds"):
        load_toml(config)
    config.write_text("x = " + "[" * 100_000 + "]" * 100_000 + "\n")
    with pytest.raises(ConfigError, match="big.toml"):
        load_toml(config)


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
    assert c.replace(margin_basis="half_rule_advantage", power_difference=0.2,
                     families={"f": ["maze_neural_cells_vs_rule"]}).key() == c.key()
    assert c.replace(random_spread=0.5).key() != c.key()  # the random controller changes the runs
    assert any("N(mean, 0.5 x the rule controller's" in text for text in choices(c.replace(random_spread=0.5)))
    with pytest.raises(ConfigError, match="adjust = 'yes'"):
        StudyConfig(adjust="yes")


def test_a_config_names_controllers_and_the_study_checks_them_against_the_registry(monkeypatch):
    from colony.study import controllers

    loaded = []
    monkeypatch.setattr(controllers, "_load_plugins", lambda: loaded.append(1))
    config = StudyConfig(controllers=("rule", "gradient_lbfgs"))  # built without the registry
    assert loaded == []
    with pytest.raises(ConfigError, match="unknown controller 'gradient_lbfgs'; registered are rule, random, neural"):
        controllers.check(config.controllers)


def test_a_study_refuses_an_unregistered_controller_before_any_work(tmp_path):
    from colony.study.runner import Task, run_tasks

    config = StudyConfig(seeds=(0,), controllers=("rule", "nope"))
    with pytest.raises(ConfigError, match="variant 'default': controllers: unknown controller 'nope'"):
        run_tasks([Task("default", config, 0)], tmp_path, jobs=1, progress=False)
    assert not any(tmp_path.iterdir())


def test_the_confirmatory_studys_settings_are_read_and_leave_its_task_key_the_papers(tmp_path):
    base, variants = load_toml(Path(__file__).resolve().parents[3] / "studies" / "confirm.toml")
    c = config_from_mapping(layered(base, variants["confirm"]))
    assert c.seeds == tuple(range(1000, 1040)) and c.margin == 0.41 and c.power_difference == 0.10
    assert c.families == (("neural explores", ("maze_neural_cells_as_rule", "maze_neural_cells_vs_rule")),)
    assert c.key() == StudyConfig().key()  # statistics only: the paper's tasks
    assert config_from_mapping(c.settings()) == c and c.settings()["families"] == {
        "neural explores": ["maze_neural_cells_as_rule", "maze_neural_cells_vs_rule"]}


def test_the_stuck_window_enters_the_key_only_when_it_departs_from_100():
    assert StudyConfig(stuck_window=100).key() == StudyConfig().key()
    assert StudyConfig(stuck_window=50).key() != StudyConfig().key()
    assert "stuck_window" in StudyConfig().settings()
    with pytest.raises(ConfigError, match="stuck_window"):
        StudyConfig(stuck_window=0)


@pytest.mark.parametrize(("families", "match"), [
    ({"a": ["x"], "b": ["x"]}, "in both 'a' and 'b'"),
    ({"a": []}, "non-empty list"),
    ({"a": "x"}, "non-empty list|give a name"),
    ([1, 2], "give a table"),
])
def test_bad_families_are_refused_naming_the_problem(families, match):
    with pytest.raises(ConfigError, match=match):
        StudyConfig(families=families)


def test_the_margin_basis_is_one_of_two():
    assert StudyConfig(margin_basis="half_rule_advantage").margin_basis is MarginBasis.HALF_RULE_ADVANTAGE
    with pytest.raises(ConfigError, match="margin_basis"):
        StudyConfig(margin_basis="derived")
