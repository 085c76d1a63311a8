"""A stored task is reused only when its digest, settings and every pooled value check out; else it is recomputed, saying why."""

from __future__ import annotations

import copy
import json
import re

import pytest

from colony import cli
from colony.errors import ConfigError
from colony.files import json_digest
from colony.study import task_file
from colony.study.config import StudyConfig
from colony.study.runner import Task, run_tasks

from tiny_study import TINY
from test_reproduce import TINY as TINY_FLAGS


@pytest.fixture(scope="module")
def stored(tmp_path_factory):
    """A finished task on disk, its config and its result as written."""
    out = tmp_path_factory.mktemp("tasks")
    config = StudyConfig(seeds=(1,), **TINY)
    run_tasks([Task("default", config, 1)], out, jobs=1, progress=False)
    path = task_file.path(out, "default", 1)
    return path, config, json.loads(path.read_text())


def rewritten(tmp_path, result, *, stamp=True):
    """``result`` written as a task file, with its digest made to match unless ``stamp`` is False."""
    path = tmp_path / "seed_1.json"
    if stamp:
        result = {**result, "digest": json_digest(result)}
    path.write_text(json.dumps(result))
    return path


def test_a_stored_task_reads_back_as_it_was_computed(stored):
    path, config, result = stored
    got, why = task_file.read(path, config, 1)
    assert why is None and got == {k: v for k, v in result.items() if k != "digest"}
    assert result["digest"] == json_digest(result)


def test_an_edited_distance_breaks_the_digest(tmp_path, stored):
    _, config, result = stored
    edited = copy.deepcopy(result)
    edited["worlds"]["maze"]["controllers"]["rule"]["distance"][0][1] *= 10
    assert task_file.read(rewritten(tmp_path, edited, stamp=False), config, 1) == (
        None, "does not match its digest: it was edited or damaged")


def edit(result, change):
    edited = copy.deepcopy(result)
    change(edited)
    edited.pop("digest")
    return edited


def _cell(result, world="maze", name="rule"):
    return result["worlds"][world]["controllers"][name]


@pytest.mark.parametrize(("change", "why"), [
    (lambda r: _cell(r)["distance"][0].__setitem__(1, _cell(r)["distance"][0][1] * 10 + 20),
     "worlds.maze.controllers.rule.distance holds a value outside 0 to 12"),
    (lambda r: _cell(r)["distance"][0].pop(), "worlds.maze.controllers.rule.distance is ragged"),
    (lambda r: _cell(r)["distance"].pop(), r"distance has shape \(1, 3\); the settings give \(2, 3\)"),
    (lambda r: _cell(r)["distance"][1].__setitem__(0, float("nan")), "distance holds values other than finite"),
    (lambda r: _cell(r, "empty", "neural")["distance"][1].__setitem__(0, "7"), "distance holds values other than"),
    (lambda r: _cell(r)["stuck"][0].__setitem__(0, 1), "stuck holds values other than true and false"),
    (lambda r: r.pop("worlds"), "the result lacks .worlds."),
    (lambda r: r.__setitem__("worlds", []), "worlds is not a table"),
    (lambda r: r["worlds"].pop("aggregate"), "worlds lacks 'aggregate'"),
    (lambda r: r["worlds"]["maze"]["controllers"].pop("random"), "controllers lacks 'random'"),
    (lambda r: r["worlds"]["maze"].__setitem__("steps", 61), "worlds.maze.steps = 61; the settings give 60"),
    (lambda r: r["training"]["neural"].__setitem__("chromosome", [0.5] * 3), r"chromosome has shape \(3,\)"),
    (lambda r: r["training"]["neural"].__setitem__("n_hidden", 10**9), "training.neural names no network"),
    (lambda r: r.__setitem__("random_speed", [1.0]), "random_speed is not"),
    (lambda r: r["recording"].__setitem__("steps", -5), "recording.steps = -5 is not a count"),
    (lambda r: r.__setitem__("seed", 2), "holds seed 2, not 1"),
    (lambda r: r.__setitem__("key", "0" * 16), "was made with other settings"),
])
def test_a_task_whose_values_do_not_fit_its_settings_is_not_reused_even_with_a_valid_digest(tmp_path, stored, change,
                                                                                            why):
    _, config, result = stored
    got, reason = task_file.read(rewritten(tmp_path, edit(result, change)), config, 1)
    assert got is None
    assert reason is not None and re.search(why, reason), reason


def test_a_file_without_a_digest_or_of_another_kind_is_not_reused(tmp_path, stored):
    _, config, result = stored
    assert task_file.read(rewritten(tmp_path, edit(result, lambda r: None), stamp=False), config, 1)[1] == \
        "has no digest (written by an older colony)"
    (tmp_path / "torn.json").write_text('{"format": 1, "seed"')
    assert task_file.read(tmp_path / "torn.json", config, 1) == (None, "is not valid JSON (cut short or damaged)")
    (tmp_path / "deep.json").write_text("[" * 100_000 + "]" * 100_000)
    assert task_file.read(tmp_path / "deep.json", config, 1)[1] == "is not valid JSON (cut short or damaged)"
    assert task_file.read(tmp_path / "none.json", config, 1) == (None, None)


@pytest.mark.parametrize("variant", ["../../escaped", "/srv/elsewhere", ".."])
def test_a_task_path_never_leaves_the_output_folder(tmp_path, variant):
    with pytest.raises(ConfigError, match="variant name"):
        task_file.path(tmp_path, variant, 0)


def test_resume_recomputes_an_edited_task_says_so_and_gives_the_results_of_a_fresh_run(tmp_path, capsys):
    run = ["reproduce", "--quiet", "--seeds", "0-1", "--jobs", "1", *TINY_FLAGS]
    fresh, resumed = tmp_path / "fresh", tmp_path / "resumed"
    assert cli.main([*run, "--out", str(fresh)]) == 0
    assert cli.main([*run, "--out", str(resumed)]) == 0
    capsys.readouterr()
    edited = resumed / "tasks" / "default" / "seed_1.json"
    result = json.loads(edited.read_text())
    result["worlds"]["maze"]["controllers"]["rule"]["distance"][0][0] *= 10
    edited.write_text(json.dumps(result))
    torn = resumed / "tasks" / "default" / "seed_0.json"
    torn.write_text(torn.read_text()[:-200])
    assert cli.main([*run, "--out", str(resumed), "--resume"]) == 0
    captured = capsys.readouterr()
    assert "2 computed, 0 reused" in captured.out
    assert f"recomputed {edited}: the file does not match its digest" in captured.err
    assert f"recomputed {torn}: the file is not valid JSON" in captured.err
    assert (resumed / "results.json").read_bytes() == (fresh / "results.json").read_bytes()
    assert json.loads((fresh / "results.json").read_text())["digest"] == json_digest(
        json.loads((fresh / "results.json").read_text()))
