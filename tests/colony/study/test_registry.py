"""The controller registry: one entry adds a controller to the study, its figures and population evaluation."""

import csv
import json
from dataclasses import dataclass

import numba
import numpy as np
import pytest

import colony
from colony import cli
from colony.control import twin
from colony.control.rollout import run
from colony.errors import ConfigError
from colony.learning.population import evaluate_controllers
from colony.study import controllers
from colony.study.config import StudyConfig
from colony.study.controllers import ControllerEntry, entry, register
from colony.study.learners import Learned

from tiny_study import TINY as TINY_STUDY



@numba.njit
def _straight_twin(params, obs, i, scratch):
    speed = np.float64(np.float32(params[0]))
    return speed, speed


@dataclass(frozen=True)
class Straight:
    """Both wheels at one speed, whatever the sensors say; its twin beside it."""

    speed: float

    def act(self, observations):
        return np.full((len(observations), 2), self.speed, dtype=np.float32)

    def twin(self):
        return twin.Twin(twin.compiled(_straight_twin), np.array([self.speed]))


@pytest.fixture
def straight(monkeypatch):
    monkeypatch.setattr(controllers, "REGISTRY", dict(controllers.REGISTRY))
    return register(ControllerEntry("straight", "straight ahead", "#64b5cd", lambda data: Learned(Straight(1.5))))


TINY = dict(robots=3, repetitions=2, world_size=16, train_steps=20, steps_maze=60, steps_aggregate=60,
            steps_empty=20, trials=3000, resamples=199)  # flags: --trials sets [training] trials


def test_a_registered_controller_runs_through_colony_reproduce(straight, tmp_path):
    flags = [f"--{k.replace('_', '-')}={v}" for k, v in TINY.items()]
    status = cli.main(["reproduce", "--out", str(tmp_path), "--quiet", "--seeds", "0-1", "--jobs", "1",
                       "--controllers", "rule,straight", *flags])
    assert status == 0
    results = json.loads((tmp_path / "results.json").read_text())
    assert {world: list(row) for world, row in results["distance"].items()} == {
        world: ["rule", "straight"] for world in ("maze", "aggregate", "empty")}
    # In Empty World only the border stops it: no robot travels more than its speed for every step.
    with (tmp_path / "robots.csv").open() as handle:
        empty = [float(row["distance"]) for row in csv.DictReader(handle)
                 if row["world"] == "empty" and row["controller"] == "straight"]
    assert len(empty) == 2 * TINY["repetitions"] * TINY["robots"]
    assert max(empty) == pytest.approx(1.5 * 0.1 * TINY["steps_empty"]) and min(empty) >= 0
    assert results["settings"]["controllers"] == ["rule", "straight"]
    assert "straight" in json.loads((tmp_path / "tasks" / "default" / "seed_0.json").read_text())["training"]
    assert (tmp_path / "figure4_distance.png").stat().st_size > 0


def test_a_twin_beside_the_class_is_enough_for_population_evaluation():
    world = colony.make_world("maze", 24, seed=5)
    poses = colony.random_poses(world, 6, np.random.default_rng(6))
    pair = [Straight(1.0), Straight(0.4)]
    result = evaluate_controllers(world, pair, poses, 120)
    for p, controller in enumerate(pair):
        trajectory = run(world, controller, poses, 120)
        np.testing.assert_array_equal(result.distance[p], trajectory.distance)
        np.testing.assert_array_equal(result.stuck[p], trajectory.stuck())


def test_the_registry_names_every_controller_and_refuses_a_clash(straight):
    assert controllers.names()[:5] == ("rule", "random", "neural", "gradient", "evolved")
    assert entry("straight") is straight and entry("rule").label == "rule-based"
    assert not entry("random").learned and entry("neural").learned
    with pytest.raises(ConfigError, match="registered already"):
        register(ControllerEntry("straight", "other", "k", lambda data: Learned(Straight(1.0))))
    with pytest.raises(ConfigError, match="lower-case letters"):
        ControllerEntry("../escape", "x", "k", lambda data: None)
    for device in ("con", "nul", "com1"):  # names of results' files: Windows keeps these for devices
        with pytest.raises(ConfigError, match=f"controller name = '{device}': allowed is a single file name"):
            ControllerEntry(device, "x", "k", lambda data: None)
    with pytest.raises(ConfigError, match="unknown controller 'nope'; registered are rule, random"):
        entry("nope")
    with pytest.raises(ConfigError, match="unknown controller 'nope'; registered are .*'?straight"):
        controllers.check(StudyConfig(controllers=("rule", "nope")).controllers)
    assert controllers.learned(StudyConfig(controllers=("rule", "straight")).controllers) == ("straight",)
    assert controllers.untrained()[:2] == ("rule", "random") and "straight" not in controllers.untrained()


def test_a_broken_entry_point_is_named_and_tried_again(monkeypatch):
    class Broken:
        name, value = "wobbly", "nowhere:WOBBLY"

        def load(self):
            raise ImportError("no module named 'nowhere'")

    monkeypatch.setattr(controllers, "_plugins_loaded", False)
    monkeypatch.setattr(controllers.metadata, "entry_points", lambda group: [Broken()])
    for _ in range(2):  # not marked loaded after a failure: every lookup says so
        with pytest.raises(ConfigError, match="entry point 'wobbly' .* failed to load: no module named 'nowhere'"):
            controllers.names()


def test_the_random_controller_is_calibrated_over_the_test_worlds_steps_not_the_training_steps(monkeypatch):
    from colony.study import controllers
    from colony.study.config import StudyConfig
    from colony.study.replicate import run_task

    config = StudyConfig(seeds=(0,), **{**TINY_STUDY, "train_steps": 20, "steps_maze": 60})
    calls = []
    real = controllers.calibrated_random

    def calibrated(world, rule, spec, **kw):
        calls.append((world.name, kw["steps"], kw["num_robots"]))
        return real(world, rule, spec, **kw)
    monkeypatch.setattr(controllers, "calibrated_random", calibrated)
    result = run_task(config, 0)
    assert calls == [(config.train_world, config.steps[config.train_world], config.robots)]
    assert calls[0][1] == 60 != config.train_steps
    assert result["random_speed"][1] >= 0
