"""Learners on equal terms: [ppo] settings, learning curves and head-to-head pairs in a study."""

import dataclasses

import numpy as np
import pytest

import colony
from colony.control.controllers import RuleController
from colony.errors import ConfigError
from colony.study import task_file
from colony.study.claims import COMPARISON_FAMILY, PAIR_FAMILY, claims_for, families, pair_claims
from colony.study.config import StudyConfig, config_from_mapping
from colony.study.curves import checkpoints, curve_cases, curve_point
from colony.study.kinds import KINDS
from colony.study.claims import CLAIMS, Kind
from colony.study.learners import LearningInput, evolved_network, paper_network
from colony.study.replicate import record

from tiny_study import TINY


def test_new_settings_stay_out_of_the_settings_and_the_key_at_their_defaults():
    plain = StudyConfig()
    assert not {"ppo", "curve_points", "pairs"} & set(plain.settings())
    with_ppo = plain.replace(ppo={"timesteps": 1000})
    assert with_ppo.settings()["ppo"]["timesteps"] == 1000 and with_ppo.key() != plain.key()
    assert plain.replace(curve_points=3).key() != plain.key()
    learners = plain.replace(controllers=["rule", "neural", "evolved"])
    paired = learners.replace(pairs=[["evolved", "neural"]])
    assert paired.key() == learners.key()  # pairs are statistics: the tasks are the same
    assert paired.settings()["pairs"] == [["evolved", "neural"]]
    assert config_from_mapping(paired.settings()) == paired  # results.json's settings read back


@pytest.mark.parametrize("pairs, told", [
    ([["ppo", "ppo"]], "two different"), ([["rule", "neural"]], "learned"), ([["evolved", "neural"]], "learned"),
    ("neural", "list of"), ([["neural"]], "list of"), ([["neural", "gradient"], ["neural", "gradient"]], "twice"),
])
def test_pairs_must_name_two_learned_controllers_of_the_study(pairs, told):
    with pytest.raises(ConfigError, match=told):
        StudyConfig(controllers=("rule", "neural", "gradient"), pairs=pairs)


def test_ppo_knobs_added_later_enter_the_settings_only_away_from_their_defaults():
    # A [ppo] study run before reward, log_std_init and use_sde existed keeps its task key.
    table = config_from_mapping({"ppo": {"timesteps": 1000}})
    assert not {"reward", "log_std_init", "use_sde", "sde_sample_freq"} & set(table.settings()["ppo"])
    for change in ({"reward": "coverage"}, {"log_std_init": -1.0}, {"use_sde": True}, {"use_sde": True, "sde_sample_freq": 8}):
        changed = config_from_mapping({"ppo": {"timesteps": 1000, **change}})
        assert changed.settings()["ppo"].items() >= change.items() and changed.key() != table.key()


def test_a_ppo_table_is_checked_and_named_as_the_file_names_it():
    with pytest.raises(ConfigError, match=r"\[ppo\] layers"):
        config_from_mapping({"ppo": {"layers": 0}})
    with pytest.raises(ConfigError, match="unknown key 'width' in \\[ppo\\]"):
        config_from_mapping({"ppo": {"width": 3}})
    assert config_from_mapping({"ppo": {"hidden": 10, "layers": 1}}).ppo.layers == 1


def test_pairs_are_a_family_of_their_own_so_the_comparisons_keep_theirs():
    controllers = ("rule", "neural", "evolved", "ppo")
    alone = claims_for(controllers)
    paired = claims_for(controllers, pairs=(("ppo", "evolved"),))
    assert paired[:len(alone)] == alone
    head = paired[len(alone):]
    assert head == pair_claims("ppo", "evolved") and len(head) == 6
    assert {(c.world, c.measure.value) for c in head} == {(w, m) for w in ("maze", "aggregate", "empty")
                                                          for m in ("distance", "cells")}
    assert all((c.a, c.b, c.kind) == ("ppo", "evolved", Kind.FARTHER) for c in head)
    groups = families(paired)
    assert {name: keys for name, keys in groups.items() if name != PAIR_FAMILY} == families(alone)
    assert {f"{COMPARISON_FAMILY}: evolved", f"{COMPARISON_FAMILY}: ppo"} <= set(groups)
    assert groups[PAIR_FAMILY] == [c.key for c in head]
    assert PAIR_FAMILY not in families(alone)


def test_all_three_move_is_about_the_papers_three_controllers_only():
    claim = next(c for c in CLAIMS if c.kind is Kind.ALL_MOVE)
    cells = {name: {"distance": np.full(5, d)} for name, d in (("rule", 9.0), ("random", 4.0), ("neural", 6.0),
                                                                ("evolved", 0.0))}
    assert KINDS[Kind.ALL_MOVE].values(claim, {"empty": cells})[0] == 4.0


def test_checkpoints_span_the_budget_and_end_on_it():
    assert checkpoints(1_000_000, 4, first=500) == [500, 6300, 79370, 1_000_000]
    assert checkpoints(10, 1) == [10]
    points = checkpoints(100, 50)
    assert points == sorted(set(points)) and points[-1] == 100 and points[0] == 1


def _data(config, seed=5):
    world = colony.make_world("maze", config.world_size, seed=0)
    rule = RuleController()
    recording = record(world, rule, colony.RobotSpec(), config, np.random.default_rng(0))
    return LearningInput(recording.observations, recording.actions, world, colony.RobotSpec(), rule, config, seed)


def test_a_curve_point_measures_the_controller_in_held_out_layouts():
    world = colony.make_world("maze", 16, seed=0)
    cases = curve_cases(world, 16, 3, 150)
    again = curve_cases(world, 16, 3, 150)
    assert len(cases.cases) == 2 and all(np.array_equal(a[0].solid, b[0].solid) and np.array_equal(a[1], b[1])
                                         for a, b in zip(cases.cases, again.cases))
    assert not any(np.array_equal(w.solid, world.solid) for w, _ in cases.cases)
    rule = curve_point(7, RuleController(), cases)
    still = curve_point(7, type("Still", (), {"act": lambda self, r: np.zeros((len(r), 2), np.float32)})(), cases)
    assert rule[0] == 7 and rule[1] > 0 and rule[2] > 1
    assert still[1:] == [0.0, 1.0, pytest.approx(still[3])] and still[3] > 0.3  # never moves: one cell, stuck


def test_a_curve_point_runs_the_studys_robots_model_noise_and_interaction():
    from colony.control.rollout import run_side_by_side
    from colony.sim.robot_model import preset

    world = colony.make_world("maze", 16, seed=0)
    ideal = curve_cases(world, 16, 4, 150)
    rule = RuleController()
    worn = preset("worn")
    for settings in ({"robot_model": worn}, {"sensor_noise": 0.3}, {"actuator_noise": 0.3}, {"interact": True}):
        cases = curve_cases(world, 16, 4, 150, **settings)
        if "interact" not in settings:
            assert all(np.array_equal(a[1], b[1]) for a, b in zip(cases.cases, ideal.cases))  # the same poses
        point = curve_point(3, rule, cases)
        assert point[1:] != curve_point(3, rule, ideal)[1:], settings
        assert curve_point(3, rule, cases) == point  # every point meets the same noise draws
        expected = []
        for k, (w, poses) in enumerate(cases.cases):
            rng = np.random.default_rng(cases.noise_seeds[k])
            trajectory, = run_side_by_side(w, [rule], poses[None], 150, rng=rng, **settings)
            expected.append(trajectory.distance.mean())
        assert point[1] == pytest.approx(float(np.mean(expected)), rel=1e-12), settings


def test_a_study_with_a_robot_model_measures_its_curves_on_that_model():
    config = StudyConfig(**TINY, controllers=("rule", "neural"), robot_model="worn", curve_points=2)
    data = _data(config)
    curved = paper_network(data)
    from colony.sim.robot_model import preset

    on_worn = curve_point(0, curved.controller, curve_cases(data.world, config.world_size, config.robots,
                                                            config.steps_maze, robot_model=preset("worn")))
    assert curved.info["curve"][-1][1:] == on_worn[1:]


def test_learners_report_curves_and_their_budget_only_when_asked():
    config = StudyConfig(**TINY, controllers=("rule", "neural", "evolved"),
                         evolution=dataclasses.replace(StudyConfig().evolution, generations=4, population=3, robots=2,
                                                       worlds=1))
    data = _data(config)
    plain = paper_network(data)
    assert "curve" not in plain.info and "agent_steps" not in plain.info
    curved = paper_network(_data(config.replace(curve_points=3)))
    examples = len(data.observations)
    assert curved.info["agent_steps"] == examples
    assert [p[0] for p in curved.info["curve"]] == checkpoints(examples, 3, first=min(examples, 50 * 3))
    assert curved.info["curve"][-1][1:] == curve_point(0, curved.controller, curve_cases(
        data.world, config.world_size, config.robots, config.steps_maze))[1:]
    evolved = evolved_network(_data(config.replace(curve_points=2)))
    per_generation = (3 + 1) * 1 * 2 * config.steps_maze
    assert evolved.info["agent_steps"] == 4 * per_generation
    assert [p[0] for p in evolved.info["curve"]] == [2 * per_generation, 4 * per_generation]
    for info in (curved.info, evolved.info):
        task_file._training(info, "training.x")  # a task holding them is read back on --resume


@pytest.mark.parametrize("fact, value, told", [
    ("curve", [[1, 2, 3]], "shape"), ("curve", [[-1, 2, 3, 0]], "negative"), ("curve", [], "shape"),
    ("curve", [[1, 2, float("nan"), 0]], "finite"), ("settings", {"a": [1]}, "table"),
    ("settings", {"a": float("inf")}, "table"), ("layers", [[[[1.0, 2.0]], [1.0, 2.0]]], "shape"),
    ("layers", [[[1.0]]], "layers"), ("layers", [], "layers"),
])
def test_bad_curves_settings_and_layers_are_refused(fact, value, told):
    with pytest.raises(task_file._Refused, match=told):
        task_file._training({fact: value}, "training.x")


def test_ppo_facts_are_accepted():
    task_file._training({"settings": {"timesteps": 5, "scale_observations": True, "learning_rate": 3e-4},
                         "layers": [[[[1.0, 2.0]], [0.5]], [[[1.0], [2.0]], [0.0, 1.0]]],
                         "curve": [[10, 1.5, 3, 0.0]]}, "training.ppo")
