"""The study's robot_model setting: absent from settings and keys at the ideal default, the model's contents otherwise."""

import pytest

from colony.errors import ConfigError
from colony.sim.robot_model import RobotModelDistribution, preset, preset_distribution
from colony.study.config import StudyConfig, config_from_mapping
from colony.study.replicate import robot_model


def test_the_ideal_default_leaves_settings_and_key_as_they_were():
    config = StudyConfig()
    assert "robot_model" not in config.settings() and "randomise_robot_model" not in config.settings()
    assert config_from_mapping({"robot_model": "ideal"}).key() == config.key()
    assert robot_model(config) is None


def test_another_model_or_randomisation_is_a_task_of_its_own():
    keys = {StudyConfig().key(), config_from_mapping({"robot_model": "worn"}).key(),
            config_from_mapping({"robot_model": "ir-sensors"}).key(),
            config_from_mapping({"robot_model": "worn", "randomise_robot_model": True}).key()}
    assert len(keys) == 4
    worn = config_from_mapping({"robot_model": "worn", "randomise_robot_model": True})
    assert worn.settings()["robot_model"] == "worn" and worn.settings()["randomise_robot_model"] is True
    assert config_from_mapping(worn.settings()) == worn
    assert robot_model(worn) == preset("worn")


def test_a_model_file_s_key_follows_its_contents_not_its_path(tmp_path):
    first, second = tmp_path / "a.toml", tmp_path / "b.toml"
    preset_distribution("worn").save(first)
    preset_distribution("worn").save(second)
    key = config_from_mapping({"robot_model": str(first)}).key()
    assert config_from_mapping({"robot_model": str(second)}).key() == key
    assert key == config_from_mapping({"robot_model": "worn"}).key()
    RobotModelDistribution(preset("worn").replace(latency_cycles=2)).save(first)
    assert config_from_mapping({"robot_model": str(first)}).key() != key


@pytest.mark.parametrize(("value", "words"), [("shiny", "give a preset (ideal, worn, ir-sensors)"),
                                              ("missing.toml", "robot model 'missing.toml'"), (3, "give a preset name")])
def test_a_bad_robot_model_is_refused_naming_it(value, words):
    with pytest.raises(ConfigError) as caught:
        config_from_mapping({"robot_model": value})
    assert words in str(caught.value)
    with pytest.raises(ConfigError, match="randomise_robot_model"):
        config_from_mapping({"randomise_robot_model": "yes"})
