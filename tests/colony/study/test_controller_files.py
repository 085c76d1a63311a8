"""Saved controllers in a study (``[controller_files]``) and file paths read from the study TOML's folder."""

import json
import os
import warnings
from pathlib import Path

import numpy as np
import pytest

from colony import cli
from colony.control.mlp import MLPController
from colony.control.policy import PolicyController
from colony.errors import ConfigError
from colony.sim.robot import RobotSpec
from colony.sim.robot_model import preset_distribution
from colony.sim.worldgen import WORLD_NAMES
from colony.study import controllers as registry
from colony.study import runner
from colony.study.claims import claims_for
from colony.study.config import StudyConfig, config_from_mapping, layered, load_toml
from colony.study.controllers import FILE_COLOURS, ControllerEntry, check, entry, learned
from colony.study.learners import Learned
from colony.study.replicate import MEASURES, run_task

from tiny_study import TINY, tiny_toml

ROOT = Path(__file__).resolve().parents[3]
KEYS = json.loads((Path(__file__).with_name("study_keys.json")).read_text())["keys"]


def _policy(seed: int, inputs: int = 7) -> PolicyController:
    """A small two-layer policy with seeded weights, biased forward so that it moves."""
    rng = np.random.default_rng(seed)
    return PolicyController([(rng.normal(0, 0.5, (8, inputs)), rng.normal(0, 0.1, 8)),
                             (rng.normal(0, 0.5, (2, 8)), np.array([1.0, 1.0]))], RobotSpec().max_wheel_speed)


def _config(tmp_path: Path, text: str, name: str = "s.toml") -> Path:
    folder = tmp_path / "cfg"
    folder.mkdir(exist_ok=True)
    (folder / name).write_text(text)
    return folder / name


def _study(path: Path, variant: str = "base") -> StudyConfig:
    base, variants = load_toml(path)
    return config_from_mapping(layered(base, variants.get(variant, {})))


# -- the keys of the studies that had results before controller files -------------------------------------------

def test_every_existing_study_keeps_its_task_keys():
    assert sum(len(v) for v in KEYS.values()) == 35  # every variant of the 13 studies on main
    for name, stored in KEYS.items():
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", FutureWarning)  # the deprecated top-level training keys some still use
            base, variants = load_toml(ROOT / "studies" / name)
        keys = {v: config_from_mapping(layered(base, over)).key() for v, over in (variants or {"base": {}}).items()}
        assert keys == stored, f"studies/{name}: task keys changed, so --resume would recompute its finished tasks"


# -- robot_model: a relative TOML path is the config's folder's ---------------------------------------------------

def test_a_relative_robot_model_path_is_read_from_the_configs_folder(tmp_path, monkeypatch):
    path = _config(tmp_path, 'robot_model = "models/robots.toml"\n[variants.same]\n[variants.absolute]\n'
                             f'robot_model = "{(tmp_path / "cfg" / "models" / "robots.toml").as_posix()}"\n'
                             '[variants.preset]\nrobot_model = "worn"\n')
    (tmp_path / "cfg" / "models").mkdir()
    preset_distribution("worn").save(tmp_path / "cfg" / "models" / "robots.toml")
    elsewhere = tmp_path / "elsewhere"
    (elsewhere / "models").mkdir(parents=True)
    preset_distribution("ir-sensors").save(elsewhere / "models" / "robots.toml")  # the same name in the cwd: not read
    monkeypatch.chdir(elsewhere)
    worn = config_from_mapping({"robot_model": "worn"}).key()
    assert _study(path, "same").key() == worn
    assert _study(path, "same").robot_model == str(tmp_path / "cfg" / "models" / "robots.toml")
    assert _study(path, "absolute").key() == worn
    assert _study(path, "preset").robot_model == "worn"
    assert config_from_mapping({"robot_model": "models/robots.toml"}).key() != worn  # a flag's path: the cwd's


def test_a_robot_model_file_of_another_suffix_beside_the_config_is_read_too(tmp_path, monkeypatch):
    path = _config(tmp_path, 'robot_model = "robots.model"\n')
    preset_distribution("worn").save(tmp_path / "cfg" / "robots.model")
    monkeypatch.chdir(tmp_path)
    assert _study(path).key() == config_from_mapping({"robot_model": "worn"}).key()


def test_a_toml_controller_file_that_is_no_path_is_refused(tmp_path):
    with pytest.raises(ConfigError, match="give a table of controller names"):
        _study(_config(tmp_path, 'controllers = ["rule", "mine"]\n[controller_files]\nmine = 3\n'))


def test_a_missing_relative_robot_model_is_named_where_it_was_looked_for(tmp_path, monkeypatch):
    path = _config(tmp_path, 'robot_model = "gone.toml"\n')
    monkeypatch.chdir(tmp_path)
    (tmp_path / "gone.toml").write_text("")  # in the cwd, not beside the config
    with pytest.raises(ConfigError, match=str(tmp_path / "cfg" / "gone.toml")):
        _study(path)


# -- controller_files: reading, keys, refusals -------------------------------------------------------------------

def test_a_controller_file_is_read_from_the_configs_folder_and_keyed_by_its_contents(tmp_path, monkeypatch):
    path = _config(tmp_path, 'controllers = ["rule", "mine"]\n[controller_files]\nmine = "mine.npz"\n')
    _policy(0).save(tmp_path / "cfg" / "mine.npz")
    monkeypatch.chdir(tmp_path)
    _policy(1).save(tmp_path / "mine.npz")  # the same name in the cwd: not read
    config = _study(path)
    assert config.controller_files == (("mine", str(tmp_path / "cfg" / "mine.npz")),)
    key = config.key()
    moved = tmp_path / "moved.npz"
    moved.write_bytes((tmp_path / "cfg" / "mine.npz").read_bytes())
    assert config_from_mapping({"controllers": ["rule", "mine"], "controller_files": {"mine": str(moved)}}).key() == key
    assert config_from_mapping({"controllers": ["rule", "mine"],
                                "controller_files": {"mine": str(tmp_path / "mine.npz")}}).key() != key
    _policy(2).save(tmp_path / "cfg" / "mine.npz")  # the file edited: a new task
    assert _study(path).key() != key
    assert config_from_mapping({"controllers": ["rule", "other"], "controller_files": {"other": str(moved)}}).key() \
        != key  # its name is in the results, so in the key


def test_a_file_no_variant_runs_leaves_the_key_alone_and_a_variant_can_add_one(tmp_path):
    path = _config(tmp_path, 'controllers = ["rule", "random"]\n[controller_files]\nmine = "mine.npz"\n'
                             '[variants.without]\n[variants.with]\ncontrollers = ["rule", "random", "mine"]\n'
                             '[variants.with.controller_files]\nyours = "yours.npz"\n')
    _policy(0).save(tmp_path / "cfg" / "mine.npz")
    _policy(1).save(tmp_path / "cfg" / "yours.npz")
    assert _study(path, "without").key() == StudyConfig(controllers=("rule", "random")).key()
    with_ = _study(path, "with")
    assert dict(with_.controller_files) == {"mine": str(tmp_path / "cfg" / "mine.npz"),
                                            "yours": str(tmp_path / "cfg" / "yours.npz")}  # laid over key by key
    assert with_.key() != _study(path, "without").key()
    assert with_.replace(seeds="3-4").controller_files == with_.controller_files
    assert with_.replace(seeds="3-4").key() == with_.key()


def test_a_saved_network_is_a_controller_file_too(tmp_path):
    rng = np.random.default_rng(0)
    MLPController(rng.normal(size=(7, 4)), rng.normal(size=(4, 2)), bias=False).save(tmp_path / "net.npz")
    config = StudyConfig(controllers=("rule", "net"), controller_files={"net": str(tmp_path / "net.npz")})
    assert config.settings()["controller_files"] == {"net": str(tmp_path / "net.npz")}
    built = entry("net", config.controller_files).build(_input(config))
    assert isinstance(built.controller, MLPController)
    obs = rng.uniform(0, 5, (4, 7))
    np.testing.assert_array_equal(built.controller.act(obs), MLPController.load(tmp_path / "net.npz").act(obs))


def _input(config):
    from colony.study.learners import LearningInput
    from colony.control.controllers import RuleController
    from colony.sim.worldgen import make_world

    return LearningInput(np.zeros((1, 7)), np.zeros((1, 2)), make_world("empty", 16, seed=0), RobotSpec(),
                         RuleController(), config, 0)


@pytest.mark.parametrize("files, words", [
    ({"mine": "mine.npz"}, r"relative path; name the file in a study TOML"),
    ({"mine": "{tmp}/gone.npz"}, r"gone.npz.*no such file; give a file that PolicyController.save"),
    ({"mine": "{tmp}/text.npz"}, r"text.npz.* is not a controller file .*; give a file that PolicyController.save"),
    ({"mine": "{tmp}/five.npz"}, r"does not take the study robots' 7 range readings"),
    ({"mine": "{tmp}/three.npz"}, r"gives \(3,\) actions per robot, not the 2 wheel speeds"),
    ("mine.npz", r"give a table of controller names"),
    ({"mine": 3}, r"give a table of controller names"),
    ((("mine", "{tmp}/ok.npz"), ("mine", "{tmp}/ok.npz")), r"a name is given twice"),
    (3, r"give a table of controller names"),
    ((("mine",),), r"give a table of controller names"),
    ((("mine", "{tmp}/ok.npz", "{tmp}/ok.npz"),), r"give a table of controller names"),
    ((3,), r"give a table of controller names"),
    ((("mine", 3),), r"give a table of controller names"),
    (((3, "{tmp}/ok.npz"),), r"give a table of controller names"),
    (["ab"], r"give a table of controller names"),
])
def test_a_bad_controller_file_is_refused_naming_it_and_the_fix(tmp_path, files, words):
    (tmp_path / "text.npz").write_text("not an archive")
    _policy(0, inputs=5).save(tmp_path / "five.npz")
    MLPController(np.ones((7, 2)), np.ones((2, 3)), bias=False).save(tmp_path / "three.npz")
    _policy(0).save(tmp_path / "ok.npz")
    fill = (lambda v: v.replace("{tmp}", str(tmp_path)) if isinstance(v, str) else v)
    if isinstance(files, dict):
        files = {k: fill(v) for k, v in files.items()}
    elif isinstance(files, tuple):
        files = tuple(tuple(fill(v) for v in pair) if isinstance(pair, tuple) else pair for pair in files)
    with pytest.raises(ConfigError, match=words):
        config_from_mapping({"controllers": ["rule", "mine"], "controller_files": files})


def test_a_controller_file_named_as_a_registered_controller_or_badly_is_refused_when_the_study_starts(tmp_path):
    _policy(0).save(tmp_path / "p.npz")
    clash = config_from_mapping({"controllers": ["rule", "neural"], "controller_files": {"neural": str(tmp_path / "p.npz")}})
    with pytest.raises(ConfigError, match=r"'neural' is the name of a registered controller; give the file another "
                                          r"name \(e.g. 'neural_file'\)"):
        check(clash.controllers, files=clash.controller_files)
    with pytest.raises(ConfigError, match="registered controller"):  # and so is a study with it, before any task
        runner.run_tasks([runner.Task("v", clash, 0)], tmp_path / "out", jobs=1, progress=False)
    bad = config_from_mapping({"controllers": ["rule", "Mine"], "controller_files": {"Mine": str(tmp_path / "p.npz")}})
    with pytest.raises(ConfigError, match=r"controller_files: controller name 'Mine': use lower-case letters"):
        check(bad.controllers, files=bad.controller_files)
    unknown = config_from_mapping({"controllers": ["rule", "mien"], "controller_files": {"mine": str(tmp_path / "p.npz")}})
    with pytest.raises(ConfigError, match=r"unknown controller 'mien'.*named in \[controller_files\], as 'mine' are"):
        check(unknown.controllers, files=unknown.controller_files)


def test_the_study_machinery_takes_a_file_controller_wherever_it_takes_a_name(tmp_path):
    _policy(0).save(tmp_path / "a.npz")
    _policy(1).save(tmp_path / "b.npz")
    files = {"a": str(tmp_path / "a.npz"), "b": str(tmp_path / "b.npz")}
    config = config_from_mapping({"controllers": ["rule", "neural", "a", "b"], "controller_files": files,
                                  "pairs": [["a", "neural"]]})
    check(config.controllers, files=config.controller_files)
    assert learned(config.controllers, config.controller_files) == ("neural",)  # a file is not trained here
    assert [entry(n, files).colour for n in ("a", "b")] == list(FILE_COLOURS[:2])
    assert entry("a", files).label == "a" and not entry("a", files).learned
    with pytest.raises(ConfigError, match=r"unknown controller 'c'; registered are rule, .*, the study's files a, b"):
        entry("c", files)
    keys = {c.key for c in claims_for(config.controllers, pairs=config.pairs)}
    assert {"maze_a_as_rule", "maze_a_cells_as_rule", "maze_a_never_stuck", "aggregate_b_as_rule"} <= keys
    assert any("_a_" in k and "neural" in k for k in keys)  # the pair's own claims


def test_a_file_changed_after_the_study_read_it_is_refused_not_run(tmp_path):
    _policy(0).save(tmp_path / "mine.npz")
    config = StudyConfig(seeds=(0,), controllers=("rule", "mine"), controller_files={"mine": str(tmp_path / "mine.npz")},
                         **TINY)
    _policy(1).save(tmp_path / "mine.npz")
    with pytest.raises(ConfigError, match="changed while the study ran"):
        runner.run_tasks([runner.Task("v", config, 0)], tmp_path / "out", jobs=1, progress=False)
    assert not (tmp_path / "out" / "tasks" / "v" / "seed_0.json").exists()


def test_a_result_made_with_other_settings_than_its_task_is_refused(tmp_path, monkeypatch, tiny):
    real = runner.run_task
    monkeypatch.setattr(runner, "run_task", lambda config, seed: {**real(config, seed), "key": "0" * 16})
    with pytest.raises(ConfigError, match="changed while the study ran"):
        runner.run_tasks([runner.Task("v", tiny, 0)], tmp_path / "out", jobs=1, progress=False)


# -- end to end: colony study runs the saved policy as its own controller ----------------------------------------

def test_colony_study_runs_a_saved_policy_as_the_policy_itself(tmp_path, monkeypatch, capsys):
    policy = _policy(0)
    path = _config(tmp_path, tiny_toml(seeds="0-1", controllers=["rule", "random", "mine"]).replace(
        "[training]", '[controller_files]\nmine = "policies/mine.npz"\n[training]'))
    (tmp_path / "cfg" / "policies").mkdir()
    policy.save(tmp_path / "cfg" / "policies" / "mine.npz")
    (tmp_path / "elsewhere").mkdir()
    monkeypatch.chdir(tmp_path / "elsewhere")
    out = tmp_path / "out"
    run = ["study", os.path.join("..", "cfg", "s.toml"), "--out", str(out), "--jobs", "1", "--quiet"]
    assert cli.main(run) == 0
    printed = capsys.readouterr().out
    assert "Maze: mine performs as well as rule (comparison)" in printed

    # The reference: the same policy, in memory, through the same replicate.
    monkeypatch.setitem(registry.REGISTRY, "direct", ControllerEntry("direct", "direct", "k", lambda d: Learned(policy),
                                                                     learned=False))
    direct = StudyConfig(seeds=(0, 1), controllers=("rule", "random", "direct"), **TINY)
    study = json.loads((out / "study.json").read_text())["variants"]["base"]
    assert study["settings"]["controller_files"] == {"mine": str(tmp_path / "cfg" / "policies" / "mine.npz")}
    pooled = {w: {m: [] for m in MEASURES} for w in WORLD_NAMES}
    for seed in (0, 1):
        task = json.loads((out / "tasks" / "base" / f"seed_{seed}.json").read_text())
        reference = run_task(direct, seed)
        for w in WORLD_NAMES:
            mine = task["worlds"][w]["controllers"]["mine"]
            assert {m: mine[m] for m in MEASURES} == {m: reference["worlds"][w]["controllers"]["direct"][m]
                                                      for m in MEASURES}
            assert mine["distance"] != task["worlds"][w]["controllers"]["rule"]["distance"]
            for m in MEASURES:
                pooled[w][m] += np.ravel(mine[m]).tolist()
    for w in WORLD_NAMES:  # the summary tables: distance with its stuck count, cells, stuck fraction
        assert study["distance"][w]["mine"]["mean"] == pytest.approx(np.mean(pooled[w]["distance"]))
        assert study["distance"][w]["mine"]["stuck"] == sum(pooled[w]["stuck"])
        assert study["behaviour"][w]["mine"]["cells"] == pytest.approx(np.mean(pooled[w]["cells"]))
        assert study["behaviour"][w]["mine"]["stuck_fraction"] == pytest.approx(np.mean(pooled[w]["stuck_fraction"]))
    assert {"maze_mine_as_rule", "maze_mine_cells_as_rule", "maze_mine_never_stuck"} <= {
        f["key"] for f in study["findings"]}
    robots = (out / "robots.csv").read_text().splitlines()
    assert sum(",mine," in line for line in robots) == 2 * len(WORLD_NAMES) * TINY["repetitions"] * TINY["robots"]

    assert cli.main([*run, "--resume"]) == 0
    assert "Tasks: 0 computed, 2 reused" in capsys.readouterr().out
    _policy(1).save(tmp_path / "cfg" / "policies" / "mine.npz")  # another policy in the file: recomputed
    assert cli.main([*run, "--resume"]) == 0
    assert "Tasks: 2 computed, 0 reused" in capsys.readouterr().out
