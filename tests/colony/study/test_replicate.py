"""One replicate: seeded, controllers share starting poses, the random controller is the paper's."""

import numpy as np
import pytest

from colony.control.rollout import run_side_by_side
from colony.study import controllers
from colony.study.learners import Learned
from colony.study.replicate import run_task, task_worlds


def test_same_seed_same_result_and_another_seed_differs(tiny):
    a, b, c = run_task(tiny, 0), run_task(tiny, 0), run_task(tiny, 1)
    for r in (a, b, c):
        r.pop("seconds")
    assert a == b
    assert a["worlds"]["maze"] != c["worlds"]["maze"]


def test_every_controller_starts_from_the_same_poses(tiny, monkeypatch):
    """A second copy of the rule controller must travel exactly what the first does, robot by robot."""
    monkeypatch.setitem(controllers.REGISTRY, "rule_copy",
                        controllers.ControllerEntry("rule_copy", "rule copy", "k", lambda data: Learned(data.rule, {})))
    config = tiny.replace(controllers=("rule", "random", "neural", "rule_copy"))
    result = run_task(config, 3)
    for world in ("maze", "aggregate", "empty"):
        cells = result["worlds"][world]["controllers"]
        assert cells["rule_copy"]["distance"] == cells["rule"]["distance"]
        assert cells["rule_copy"]["stuck"] == cells["rule"]["stuck"]
        assert cells["rule"]["distance"] != cells["neural"]["distance"]
    # Registering a learner changes no other controller's result.
    plain = run_task(tiny, 3)
    assert plain["worlds"]["maze"]["controllers"]["neural"] == result["worlds"]["maze"]["controllers"]["neural"]


def test_random_controller_moves_as_fast_and_as_variably_as_the_rule_one(tiny):
    """Section IV: wheel speeds N(mean, spread) of the rule controller's in the training world."""
    config = tiny.replace(robots=6, steps_maze=400)
    result = run_task(config, 2)
    mean, spread = result["random_speed"]
    maze = result["worlds"]["maze"]["controllers"]
    assert maze["random"]["speed_mean"] == pytest.approx(mean, abs=0.05)
    assert maze["random"]["speed_std"] == pytest.approx(spread, rel=0.05)
    # The rule controller's own commanded speeds in that world (other poses): same size.
    assert spread == pytest.approx(maze["rule"]["speed_std"], rel=0.25)
    assert mean == pytest.approx(maze["rule"]["speed_mean"], rel=0.25)


def test_the_coverage_rule_records_until_enough_corner_escapes(tiny):
    fixed = run_task(tiny.replace(controllers=("rule",)), 0)["recording"]
    assert fixed["steps"] == tiny.train_steps and fixed["examples"] == tiny.train_steps * tiny.robots
    wanted = fixed["corner_escapes"] + 25
    more = run_task(tiny.replace(controllers=("rule",), min_corner_escapes=wanted), 0)["recording"]
    assert more["corner_escapes"] >= wanted and more["steps"] > tiny.train_steps
    capped = run_task(tiny.replace(controllers=("rule",), min_corner_escapes=10**6, max_record_steps=45), 0)
    assert capped["recording"]["steps"] == 45


def test_unseen_layouts_are_other_worlds(tiny):
    train, same = task_worlds(tiny, 0)
    assert same["maze"] is train
    train2, unseen = task_worlds(tiny.replace(test_layouts="unseen"), 0)
    assert train2 == train and unseen["maze"] != train


def test_noise_changes_the_runs_and_stays_seeded(tiny):
    base = run_task(tiny, 0)["worlds"]["maze"]["controllers"]["rule"]["distance"]
    noisy = [run_task(tiny.replace(sensor_noise=0.5, actuator_noise=0.2), 0) for _ in range(2)]
    assert noisy[0]["worlds"] == noisy[1]["worlds"]
    assert noisy[0]["worlds"]["maze"]["controllers"]["rule"]["distance"] != base


def test_side_by_side_equals_separate_runs_and_refuses_bad_poses(tiny):
    from colony.control.controllers import RuleController
    from colony.control.rollout import run

    _, worlds = task_worlds(tiny, 0)
    world = worlds["aggregate"]
    poses = np.stack([np.array([[w.free_cells[i][1] + 0.5, w.free_cells[i][0] + 0.5, 0.3 * i] for i in range(4)])
                      for w in (world, world)])
    poses[1, :, 2] += 1.0
    both = run_side_by_side(world, [RuleController(), RuleController(threshold=5.0)], poses, 50)
    for k, rule in enumerate([RuleController(), RuleController(threshold=5.0)]):
        alone = np.concatenate([run(world, rule, p, 50).distance for p in poses])
        np.testing.assert_array_equal(both[k].distance, alone)
    with pytest.raises(Exception, match="repetitions, N, 3"):
        run_side_by_side(world, [RuleController()], poses[0], 5)


def test_interacting_robots_run_in_a_swarm_per_controller_and_repetition(tiny):
    apart = run_task(tiny, 0)["worlds"]["maze"]["controllers"]["rule"]["distance"]
    together = [run_task(tiny.replace(interact=True), 0)["worlds"]["maze"]["controllers"] for _ in range(2)]
    assert together[0] == together[1]
    assert together[0]["rule"]["distance"] != apart


def test_each_learner_draws_from_a_seed_of_its_own(tiny, monkeypatch):
    """Two copies of the paper's learner under two names must train two different networks."""
    monkeypatch.setitem(controllers.REGISTRY, "neural_twin",
                        controllers.ControllerEntry("neural_twin", "copy", "k", controllers.entry("neural").build))
    result = run_task(tiny.replace(controllers=("rule", "neural", "neural_twin")), 0)
    assert result["training"]["neural"]["chromosome"] != result["training"]["neural_twin"]["chromosome"]


def test_every_repetition_starts_from_new_poses(tiny):
    """The rule controller is deterministic: repetitions from the same poses would travel the same."""
    result = run_task(tiny.replace(repetitions=3), 0)
    for world in ("maze", "aggregate", "empty"):
        rows = result["worlds"][world]["controllers"]["rule"]["distance"]
        assert rows[0] != rows[1] and rows[1] != rows[2] and rows[0] != rows[2]


def test_a_task_keeps_every_behaviour_measure_of_every_robot(tiny):
    from colony.study.replicate import MEASURES

    config = tiny.replace(steps_maze=250)
    result = run_task(config, 1)
    cell = result["worlds"]["maze"]["controllers"]["random"]
    assert set(MEASURES) <= set(cell)
    shape = (config.repetitions, config.robots)
    for name in MEASURES:
        assert np.shape(cell[name]) == shape, name
    first = np.array(cell["first_stuck"])
    fraction = np.array(cell["stuck_fraction"])
    # A robot stuck at the end was stuck from some step on; one never stuck spent no step stuck.
    assert ((first >= 100) | (first == -1)).all() and (fraction[first == -1] == 0).all()
    assert (first[np.array(cell["stuck"])] >= 100).all()
    assert (np.array(cell["cells"]) >= 1).all()
    assert (np.array(cell["displacement"]) <= np.array(cell["distance"]) + 1e-9).all()


def test_the_random_spread_setting_scales_the_random_controllers_spread(tiny):
    base = run_task(tiny.replace(controllers=("rule", "random")), 0)["random_speed"]
    half = run_task(tiny.replace(controllers=("rule", "random"), random_spread=0.5), 0)["random_speed"]
    assert half[0] == base[0] and half[1] == pytest.approx(0.5 * base[1])
