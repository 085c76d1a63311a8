"""The robot model as a value: validation, presets, TOML files with standard errors, draws for randomisation."""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from colony.errors import ConfigError
from colony.sim.robot_model import (MAX_LATENCY_CYCLES, PRESETS, RobotModel, RobotModelDistribution, draw_models,
                                    latency_at, per_robot, preset, preset_distribution, presets, resolve_robot_model)


def test_the_default_is_the_ideal_robot_and_only_it_is_ideal():
    assert RobotModel() == RobotModel.ideal() and RobotModel.ideal().is_ideal
    assert RobotModel(name="relabelled").is_ideal  # the name is not physics
    for change in ({"wheel_gain": (1.0, 0.9)}, {"latency_cycles": 1}, {"lag_s": 0.1}, {"wheel_base_wu": 0.5},
                   {"noise_sd_wu": 0.01}, {"dead_zone_wu": 0.1}, {"ceiling_wu": 4.0}, {"dropout_probability": 0.1},
                   {"response_distance_wu": (0, 5), "response_reading_wu": (0, 4)}, {"speed_limit_wu_s": 1.0},
                   {"dead_band_wu_s": 0.1}, {"wheel_offset_wu_s": (0.0, 0.1)}):
        assert not RobotModel(**change).is_ideal, change


def test_one_number_stands_for_both_wheels():
    model = RobotModel(wheel_gain=0.8, lag_s=0.2)
    assert model.wheel_gain == (0.8, 0.8) and model.lag_s == (0.2, 0.2)


@pytest.mark.parametrize(("change", "words"), [
    ({"wheel_gain": (1.0, 0.0)}, "wheel_gain[1] (right)"),
    ({"wheel_gain": (1.0, 2.0, 3.0)}, "two numbers"),
    ({"wheel_gain": "fast"}, "two numbers"),
    ({"dead_band_wu_s": -0.1}, "dead_band_wu_s[0] (left)"),
    ({"lag_s": (0.1, math.nan)}, "lag_s[1]"),
    ({"speed_limit_wu_s": 0.0}, "or inf for no limit"),
    ({"latency_cycles": 1.5}, "latency_cycles"),
    ({"latency_cycles": 65}, "latency_cycles"),
    ({"wheel_base_wu": 0.0}, "wheel_base_wu"),
    ({"noise_sd_wu": -1.0}, "noise_sd_wu"),
    ({"dropout_probability": 1.0}, "dropout_probability"),
    ({"dead_zone_wu": 1.0, "ceiling_wu": 1.0}, "ceiling_wu"),
    ({"response_distance_wu": (0.0, 1.0), "response_reading_wu": (0.0,)}, "one reading per distance"),
    ({"response_distance_wu": (1.0,), "response_reading_wu": (1.0,)}, "at least two"),
    ({"response_distance_wu": (0.0, 2.0, 2.0), "response_reading_wu": (0, 1, 2)}, "rise strictly"),
    ({"response_distance_wu": (0.0, 1.0, 2.0), "response_reading_wu": (0, 2, 1)}, "monotone"),
    ({"response_distance_wu": (0.0, -1.0), "response_reading_wu": (0, 1)}, "response_distance_wu[1]"),
    ({"response_distance_wu": (0.0, 0.5, 0.5), "response_reading_wu": (0, 1, 2)}, "point 2 (0.5) does not exceed"),
    ({"response_distance_wu": "0 1", "response_reading_wu": (0, 1)}, "give a list of numbers"),
    ({"response_distance_wu": tuple(range(65)), "response_reading_wu": tuple(range(65))}, "at most 64"),
    ({"lag_s": -0.1}, "lag_s[0] (left)"),
    ({"wheel_offset_wu_s": (0.0, math.inf)}, "wheel_offset_wu_s[1] (right)"),
    ({"speed_limit_wu_s": (1.0, -1.0)}, "speed_limit_wu_s[1]"),
    ({"latency_cycles": -1}, "latency_cycles"),
    ({"dead_zone_wu": -0.1}, "RobotModel.dead_zone_wu"),
    ({"name": 3}, "RobotModel.name"),
])
def test_a_bad_parameter_is_refused_naming_it(change, words):
    with pytest.raises(ConfigError, match=None) as caught:
        RobotModel(**change)
    assert words in str(caught.value)


def test_a_falling_or_flat_response_curve_and_the_longest_table_are_allowed():
    model = RobotModel(response_distance_wu=(0.0, 1.0, 5.0), response_reading_wu=(5.0, 2.0, 0.5))
    assert model.response_reading_wu == (5.0, 2.0, 0.5)
    assert RobotModel(response_distance_wu=(0, 1, 2), response_reading_wu=(5, 5, 2)).response_reading_wu == (5, 5, 2)
    assert len(RobotModel(response_distance_wu=tuple(range(64)), response_reading_wu=(1,) * 64).response_distance_wu) \
        == 64
    assert RobotModel(latency_cycles=0, lag_s=0.0, dead_zone_wu=0.0).is_ideal


def test_presets_are_named_and_differ_where_their_names_say():
    assert presets() == ("ideal", "worn", "ir-sensors")
    assert preset("ideal").is_ideal
    worn, ir = preset("worn"), preset("ir-sensors")
    assert worn.wheel_gain[0] != worn.wheel_gain[1] and worn.latency_cycles >= 1 and min(worn.lag_s) > 0
    assert ir.wheel_gain == (1.0, 1.0) and ir.ceiling_wu < math.inf and ir.dropout_probability > 0
    assert len(ir.response_distance_wu) >= 2
    with pytest.raises(ConfigError, match="'ideal', 'worn', 'ir-sensors'"):
        preset("new")


pairs = st.tuples(st.floats(0.05, 3.0), st.floats(0.05, 3.0))


@st.composite
def models(draw):
    points = draw(st.integers(0, 5))
    distances = tuple(sorted(set(draw(st.lists(st.floats(0.0, 10.0), min_size=points, max_size=points)))))
    if len(distances) == 1:
        distances = ()
    readings = tuple(sorted(draw(st.lists(st.floats(0.0, 10.0), min_size=len(distances), max_size=len(distances)))))
    dead_zone = draw(st.floats(0.0, 1.0))
    return RobotModel(
        wheel_gain=draw(pairs), wheel_offset_wu_s=draw(st.tuples(st.floats(-1, 1), st.floats(-1, 1))),
        dead_band_wu_s=draw(st.tuples(st.floats(0, 0.5), st.floats(0, 0.5))), lag_s=draw(pairs),
        latency_cycles=draw(st.integers(0, 64)),
        speed_limit_wu_s=draw(st.tuples(st.floats(0.1, 5) | st.just(math.inf), st.floats(0.1, 5))),
        wheel_base_wu=draw(st.none() | st.floats(0.1, 2.0)), response_distance_wu=distances,
        response_reading_wu=readings, noise_sd_wu=draw(st.floats(0, 1)), dead_zone_wu=dead_zone,
        ceiling_wu=draw(st.just(math.inf) | st.floats(dead_zone + 0.01, 10.0)),
        dropout_probability=draw(st.floats(0.0, 0.99)), period_s=draw(st.none() | st.floats(1e-3, 1.0)),
        name=draw(st.sampled_from(["", "robot 3", "wörn"])),
    )


@settings(max_examples=60, deadline=None)
@given(models(), st.floats(0.0, 0.5))
def test_a_model_and_its_standard_errors_survive_a_toml_round_trip_exactly(model, error):
    errors = {"wheel_gain": (error, error / 2), "latency_cycles": error, "noise_sd_wu": error,
              "response_reading_wu": tuple([error] * len(model.response_reading_wu))}
    original = RobotModelDistribution(model, errors)
    again = RobotModelDistribution.from_toml(original.to_toml())
    assert again == original and again.mean.name == model.name
    assert again.mean.wheel_base_wu == model.wheel_base_wu  # None stays None


def test_a_model_file_saves_and_loads(tmp_path):
    path = tmp_path / "robot.toml"
    preset_distribution("worn").save(path)
    assert RobotModelDistribution.load(path) == preset_distribution("worn")
    assert RobotModel.load(path) == preset("worn")
    assert resolve_robot_model(str(path)) == preset_distribution("worn")
    preset("ir-sensors").save(path)
    assert RobotModelDistribution.load(path).is_exact and RobotModel.load(path) == preset("ir-sensors")


@pytest.mark.parametrize(("text", "words"), [
    ("format = 'other'\nversion = 1\n", "format = 'other'"),
    ("format = 'colony.robot_model'\nversion = 2\n", "reads version 1"),
    ("format = 'colony.robot_model'\nversion = 1\n[motors]\n", "unknown table [motors]"),
    ("format = 'colony.robot_model'\nversion = 1\n[actuators]\ngain = 1\n", "unknown key 'gain' in [actuators]"),
    ("format = 'colony.robot_model'\nversion = 1\n[sensors]\nnoise_sd_wu = -1\n", "noise_sd_wu"),
    ("format = 'colony.robot_model'\nversion = 1\n[standard_error]\nspin = 1\n", "unknown parameter 'spin'"),
    ("format = 'colony.robot_model'\nversion = 1\n[standard_error]\nlag_s = -1\n", "lag_s[0]"),
    ("format = = 1", "not valid TOML"),
    ("format = 'colony.robot_model'\nversion = 1\nperiod_s = -0.02\n", "period_s = -0.02"),
    ("format = 'colony.robot_model'\nversion = 1\nperiod_s = 'fast'\n", "period_s = 'fast'"),
    ("format = 'colony.robot_model'\nversion = 1\nperiod_s = true\n", "period_s = True"),
])
def test_a_bad_model_file_is_refused_naming_the_file_and_the_problem(tmp_path, text, words):
    path = tmp_path / "bad.toml"
    path.write_text(text, encoding="utf-8")
    with pytest.raises(ConfigError) as caught:
        RobotModelDistribution.load(path)
    assert words in str(caught.value) and "bad.toml" in str(caught.value)


def test_an_oversized_file_is_refused(tmp_path):
    path = tmp_path / "big.toml"
    path.write_text("# " + "x" * (1 << 20) + "\n", encoding="utf-8")
    with pytest.raises(ConfigError, match="larger than 1,048,576 bytes, more than a robot model holds"):
        RobotModelDistribution.load(path)


def test_an_error_in_a_file_names_the_file_once(tmp_path):
    path = tmp_path / "bad.toml"
    path.write_text("format = 'colony.robot_model'\nversion = 1\n[sensors]\nnoise_sd_wu = -1\n", encoding="utf-8")
    with pytest.raises(ConfigError) as caught:
        RobotModelDistribution.load(path)
    assert str(caught.value).count("bad.toml") == 1 and "RobotModel.noise_sd_wu" in str(caught.value)


def test_models_and_distributions_resolve_to_themselves():
    assert resolve_robot_model(preset("worn")) == RobotModelDistribution(preset("worn"))
    assert resolve_robot_model(PRESETS["worn"]) is PRESETS["worn"]
    assert resolve_robot_model(None) is PRESETS["ideal"]
    with pytest.raises(ConfigError, match=r"robot_model\[1\] = 'shiny'"):
        per_robot(["worn", "shiny"], 2)
    with pytest.raises(ConfigError, match="^robot_model = 'shiny'"):
        per_robot("shiny", 2)
    with pytest.raises(ConfigError, match="mean = None: give a RobotModel"):
        RobotModelDistribution(None)  # type: ignore[arg-type]


def test_a_missing_file_or_unknown_name_is_refused():
    with pytest.raises(ConfigError, match="robot model 'nowhere.toml'"):
        resolve_robot_model("nowhere.toml")
    with pytest.raises(ConfigError, match="give a preset"):
        resolve_robot_model("shiny")
    with pytest.raises(ConfigError, match="give a preset name"):
        resolve_robot_model(3)


def test_standard_errors_must_match_the_response_table():
    with pytest.raises(ConfigError, match="2 values for 6 points"):
        RobotModelDistribution(preset("ir-sensors"), {"response_reading_wu": (0.1, 0.1)})


def test_draws_follow_the_standard_errors_and_the_seed():
    dist = RobotModelDistribution(RobotModel(wheel_gain=(0.9, 0.8), lag_s=0.2, latency_cycles=2),
                                  {"wheel_gain": (0.05, 0.0), "lag_s": (0.02, 0.02), "latency_cycles": 1.0})
    drawn = dist.samples(np.random.default_rng(4), 2000)
    left = np.array([m.wheel_gain[0] for m in drawn])
    assert abs(left.mean() - 0.9) < 0.005 and abs(left.std() - 0.05) < 0.005
    assert {m.wheel_gain[1] for m in drawn} == {0.8}  # no standard error: exact
    latencies = np.array([m.latency_cycles for m in drawn])
    assert set(latencies) <= set(range(0, 7)) and 0.6 < (latencies != 2).mean() < 0.7  # |N(0,1)| > 0.5
    assert drawn == dist.samples(np.random.default_rng(4), 2000)
    assert drawn != dist.samples(np.random.default_rng(5), 2000)


def test_every_uncertain_parameter_is_drawn_whatever_comes_before_it():
    dist = RobotModelDistribution(RobotModel(lag_s=0.2, noise_sd_wu=0.05), {
        "wheel_gain": (0.0, 0.0), "lag_s": (0.02, 0.02), "wheel_base_wu": 0.1, "noise_sd_wu": 0.01})
    drawn = dist.samples(np.random.default_rng(1), 50)
    assert len({m.lag_s for m in drawn}) == 50 and len({m.noise_sd_wu for m in drawn}) == 50
    assert {m.wheel_base_wu for m in drawn} == {None}  # the spec's base: not known here, so exact
    assert dist.samples(np.random.default_rng(1), 0) == ()


def test_draws_are_kept_in_range_but_not_moved_when_they_are_in_it():
    zero = RobotModelDistribution(RobotModel(), {"latency_cycles": 1.0, "dropout_probability": 0.05, "lag_s": 0.1,
                                                 "dead_band_wu_s": 0.1, "noise_sd_wu": 0.05})
    drawn = zero.samples(np.random.default_rng(2), 400)
    # Half the draws fall below 0 and are kept at 0; a latency rounds to 0 below half a cycle (69%).
    for name, zeros in (("latency_cycles", 0.69), ("dropout_probability", 0.5), ("noise_sd_wu", 0.5)):
        values = np.array([getattr(m, name) for m in drawn])
        assert (values >= 0).all() and abs((values == 0).mean() - zeros) < 0.1, name
    lags = np.array([m.lag_s for m in drawn])
    assert (lags >= 0).all() and 0.4 < (lags == 0).mean() < 0.6 and lags.max() < 0.5
    ir = preset("ir-sensors")
    near = RobotModelDistribution(ir, {"response_distance_wu": (0.01,) * 6, "response_reading_wu": (0.01,) * 6})
    for model in near.samples(np.random.default_rng(3), 50):
        assert np.abs(np.subtract(model.response_distance_wu, ir.response_distance_wu)).max() < 0.06
        assert np.abs(np.subtract(model.response_reading_wu, ir.response_reading_wu)).max() < 0.06
    falling = RobotModel(response_distance_wu=(0.0, 2.0, 4.0), response_reading_wu=(3.0, 2.95, 1.0))
    for model in RobotModelDistribution(falling, {"response_reading_wu": (0.1, 0.1, 0.1)}).samples(
            np.random.default_rng(4), 50):
        assert model.response_reading_wu[0] >= model.response_reading_wu[1] >= model.response_reading_wu[2]
        assert abs(model.response_reading_wu[0] - 3.0) < 0.5


def test_draws_stay_valid_far_out_in_the_tails():
    dist = RobotModelDistribution(preset("ir-sensors"), {
        "response_reading_wu": (3.0,) * 6, "response_distance_wu": (3.0,) * 6, "dead_zone_wu": 2.0,
        "ceiling_wu": 3.0, "dropout_probability": 2.0, "noise_sd_wu": 1.0, "wheel_gain": 5.0})
    for model in dist.samples(np.random.default_rng(0), 300):  # each is validated as it is made
        assert 0 <= model.dropout_probability < 1 and min(model.wheel_gain) > 0
        assert model.ceiling_wu > model.dead_zone_wu


def test_an_exact_distribution_draws_nothing():
    rng = np.random.default_rng(0)
    assert PRESETS["ideal"].sample(rng) is PRESETS["ideal"].mean
    assert rng.random() == np.random.default_rng(0).random()


def test_per_robot_models_and_their_draws():
    assert per_robot(None, 3) == (PRESETS["ideal"],) * 3
    assert per_robot(["worn", "ideal"], 2) == (PRESETS["worn"], PRESETS["ideal"])
    with pytest.raises(ConfigError, match="lists 2 robot models for 3 robots"):
        per_robot(["worn", "ideal"], 3)
    assert draw_models(per_robot("ideal", 4), np.random.default_rng(0), True) is None
    means = draw_models(per_robot("worn", 2), np.random.default_rng(0), False)
    assert means == (preset("worn"),) * 2
    drawn = draw_models(per_robot("worn", 2), np.random.default_rng(0), True)
    assert drawn is not None and drawn[0] != drawn[1] and preset("worn") not in drawn


def test_a_model_states_the_period_its_latency_counts_and_an_old_file_none(tmp_path):
    path = tmp_path / "robot.toml"
    RobotModel(latency_cycles=3, period_s=0.02).save(path)
    assert "period_s = 0.02" in path.read_text(encoding="utf-8")
    assert RobotModel.load(path).period_s == 0.02 and RobotModel.load(path).latency_cycles == 3
    preset("worn").save(path)  # no period: written as before (a study's task key holds this text)
    assert "period_s" not in path.read_text(encoding="utf-8") and RobotModel.load(path).period_s is None
    assert RobotModel(latency_cycles=3, period_s=0.02) != RobotModel(latency_cycles=3, period_s=0.1)
    assert RobotModel(period_s=0.02).is_ideal  # no latency: the period changes nothing
    assert not RobotModel(latency_cycles=1, period_s=0.02).is_ideal


@pytest.mark.parametrize(("cycles", "period_s", "step_s", "steps"), [
    (2, 0.1, 0.02, 10),   # a step five times finer: exact
    (1, 0.02, 0.02, 1),   # the same period
    (7, 0.02, 0.1, 1),    # five times coarser: 1.4 steps, rounded
    (8, 0.02, 0.1, 2),    # 1.6 steps
    (5, 0.02, 0.1, 1),    # exactly one step
    (3, 0.05, 0.1, 2),    # 1.5 steps, half to even
    (0, 0.03, 0.3, 0),
])
def test_a_latency_is_converted_to_a_simulator_step_a_whole_ratio_away(cycles, period_s, step_s, steps):
    model = RobotModel(latency_cycles=cycles, period_s=period_s, wheel_gain=0.9)
    converted = model.at_step(step_s)
    assert converted.latency_cycles == steps and converted.period_s == pytest.approx(step_s)
    assert converted.wheel_gain == model.wheel_gain
    assert RobotModel(latency_cycles=cycles, wheel_gain=0.9).at_step(step_s).latency_cycles == cycles  # no period


@pytest.mark.parametrize(("model", "step_s", "words"), [
    (RobotModel(latency_cycles=2, period_s=0.03), 0.1, ["cycles of 0.03 s", "steps of 0.1 s", "colony calibrate --step-s"]),
    (RobotModel(latency_cycles=2, period_s=0.1), 0.04, ["cycles of 0.1 s", "steps of 0.04 s"]),
    (RobotModel(latency_cycles=20, period_s=0.1, name="slow"), 0.02, ["robot model 'slow'", "100 steps of 0.02 s",
                                                                     "beyond the 64"]),
])
def test_a_latency_that_does_not_convert_is_refused_naming_both_periods(model, step_s, words):
    with pytest.raises(ConfigError) as caught:
        model.at_step(step_s)
    assert all(w in str(caught.value) for w in words), str(caught.value)


def test_the_conversion_at_its_edges_and_what_a_refusal_suggests():
    assert latency_at(3, 0.02, 0.02) == 3  # one period: nothing to convert (colony calibrate --step-s 0.02)
    assert latency_at(32, 0.04, 0.02) == 64 == MAX_LATENCY_CYCLES  # the most a model holds
    with pytest.raises(ConfigError, match=r"e\.g\. 0\.03 s or 0\.09 s"):  # the period, or its multiple nearest the step
        latency_at(1, 0.03, 0.1)
    with pytest.raises(ConfigError, match=r"e\.g\. 0\.1 s or 0\.2 s"):
        latency_at(1, 0.1, 0.04)
    for bad in (0.0, -0.1):
        with pytest.raises(ConfigError, match="step_s"):
            RobotModel(latency_cycles=1, period_s=0.1).at_step(bad)


def test_a_distributions_latency_error_converts_with_its_mean():
    dist = RobotModelDistribution(RobotModel(latency_cycles=1, period_s=0.1), {"latency_cycles": 0.4, "lag_s": 0.01})
    fine = dist.at_step(0.02)
    assert fine.mean.latency_cycles == 5 and fine.standard_error["latency_cycles"] == pytest.approx(2.0)
    assert fine.standard_error["lag_s"] == (0.01, 0.01)
    assert dist.at_step(0.1) is dist and PRESETS["worn"].at_step(0.02) is PRESETS["worn"]
