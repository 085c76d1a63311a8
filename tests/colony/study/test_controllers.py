"""The study's controllers as a user meets them: the random controller is calibrated on the test world's length."""

from __future__ import annotations

from colony.study import controllers
from colony.study.config import StudyConfig
from colony.study.replicate import run_task

from conftest import TINY


def test_the_random_controller_is_calibrated_over_the_test_worlds_steps_not_the_training_steps(monkeypatch):
    config = StudyConfig(seeds=(0,), **{**TINY, "train_steps": 20, "steps_maze": 60})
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
