"""A task file is checked whole: every field the report and the pooled statistics read. A property test:
any task file the check accepts goes through the report (results.json, robots.csv, the summary) with no
exception and no NaN; the attacks on the old check (a measure the check skipped, a training fact)
are refused, naming the field."""

from __future__ import annotations

import copy
import json
import math
import re

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from mutation import SCALE

from colony.files import json_digest
from colony.study import report, task_file
from colony.study.config import StudyConfig
from colony.study.runner import Task, run_tasks

from tiny_study import TINY


@pytest.fixture(scope="module")
def stored(tmp_path_factory):
    """A finished task's result (seed 1), as written, its config, and seed 2's result (the report pools both)."""
    out = tmp_path_factory.mktemp("tasks")
    config = StudyConfig(seeds=(1, 2), **{**TINY, "resamples": 99})
    run_tasks([Task("default", config, 1), Task("default", config, 2)], out, jobs=1, progress=False)
    other, _ = task_file.read(task_file.path(out, "default", 2), config, 2)
    STORED["other"] = other
    return config, json.loads(task_file.path(out, "default", 1).read_text())


STORED: dict = {}


def stamped(result):
    result = {k: v for k, v in result.items() if k != "digest"}
    return {**result, "digest": json_digest(result)}


def accepted(tmp_path, config, result):
    path = tmp_path / "seed_1.json"
    path.write_text(json.dumps(stamped(result)))
    return task_file.read(path, config, 1)


def goes_through_the_report(config, result, tmp_path):
    results = [result, STORED["other"]]
    made = report.variant_report(config, results)
    plain = {**made, "findings": [finding.to_json() for finding in made["findings"]]}  # as results.json holds it
    json.dumps(plain, allow_nan=False)  # ValueError on a NaN or an infinity
    report.write_robots_csv({"default": results}, tmp_path / "robots.csv")
    report.summary_lines(made)


def _cell(result, world="maze", name="rule"):
    return result["worlds"][world]["controllers"][name]


@pytest.mark.parametrize("change, why", [
    (lambda r: _cell(r)["cells"][0].__setitem__(0, float("nan")), r"cells holds values other than integers"),
    (lambda r: _cell(r)["cells"][0].__setitem__(0, 0), r"cells holds a value outside 1 to 61"),
    (lambda r: _cell(r)["cells"].pop(), r"cells has shape \(1, 3\)"),
    (lambda r: _cell(r).pop("displacement"), r"lacks 'displacement'"),
    (lambda r: _cell(r)["displacement"][1].__setitem__(2, float("inf")), r"displacement holds values other than finite"),
    (lambda r: _cell(r)["first_stuck"][0].__setitem__(0, 0), r"first_stuck holds a value outside 1 to 60"),
    (lambda r: _cell(r)["first_stuck"][0].__setitem__(0, 1.5), r"first_stuck holds values other than integers"),
    (lambda r: _cell(r)["stuck_fraction"][0].__setitem__(0, 2.0), r"stuck_fraction holds a value outside 0 to 1"),
    (lambda r: _cell(r)["turning"][0].__setitem__(0, "x"), r"turning holds values other than finite numbers"),
    (lambda r: _cell(r)["turning"][0].__setitem__(0, 4.0), r"turning holds a value outside 0 to 3.14159"),
    (lambda r: r["training"]["neural"].__setitem__("final_error", float("nan")), r"training.neural.final_error"),
    (lambda r: r["training"]["neural"].__setitem__("trials", "many"), r"training.neural.trials = 'many' is not a count"),
    (lambda r: r["training"]["neural"].__setitem__("note", [1, 2]), r"training.neural.note = \[1, 2\] is not a finite"),
    (lambda r: r["training"].__setitem__("ghost", {}), r"training holds 'ghost'"),
    (lambda r: r["worlds"]["maze"]["controllers"].__setitem__("ghost", {}), r"controllers holds 'ghost'"),
    (lambda r: r["worlds"].__setitem__("moon", {}), r"worlds holds 'moon'"),
    (lambda r: r.__setitem__("random_speed", [1.0, -1.0]), r"random_speed spread = -1.0"),
    (lambda r: r.__setitem__("seed", True), r"holds seed True"),
])
def test_each_field_the_report_reads_is_checked_even_with_a_valid_digest(tmp_path, stored, change, why):
    config, result = stored
    edited = copy.deepcopy(result)
    change(edited)
    got, reason = accepted(tmp_path, config, edited)
    assert got is None and reason is not None and re.search(why, reason), reason


HOSTILE = st.sampled_from([float("nan"), float("inf"), -float("inf"), -1, 0, 1, -1.5, 0.5, 1e308, 2**64, True,
                           False, None, "x", "", [], {}, [[1]], {"a": 1}, 3.2, 100, 7, -7])


def _paths(value, prefix=()):
    """Every (path, leaf or container) in a JSON tree, the chromosome's numbers left out (too many to draw from)."""
    yield prefix
    if isinstance(value, dict):
        for key, item in value.items():
            if key != "chromosome":
                yield from _paths(item, (*prefix, key))
    elif isinstance(value, list):
        for index, item in enumerate(value):
            yield from _paths(item, (*prefix, index))


@settings(max_examples=150 * SCALE, deadline=None, derandomize=True,
          suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow])
@given(data=st.data())
def test_any_task_file_the_check_accepts_goes_through_the_report(tmp_path, stored, data):
    config, result = stored
    edited = copy.deepcopy(result)
    edited.pop("digest")
    paths = [p for p in _paths(edited) if p]
    for _ in range(data.draw(st.integers(1, 3))):
        where = data.draw(st.sampled_from(paths))
        parent = edited
        try:
            for key in where[:-1]:
                parent = parent[key]
            if data.draw(st.booleans()) and isinstance(parent, dict):
                parent.pop(where[-1], None)
            else:
                parent[where[-1]] = data.draw(HOSTILE)
        except (KeyError, IndexError, TypeError):
            continue  # an earlier edit took this path away
    got, why = accepted(tmp_path, config, edited)
    if got is not None:
        goes_through_the_report(config, got, tmp_path)


def test_the_task_as_written_goes_through_the_report(tmp_path, stored):
    config, result = stored
    got, why = accepted(tmp_path, config, result)
    assert why is None
    goes_through_the_report(config, got, tmp_path)
    assert math.isfinite(report.behaviour_table([got])["maze"]["rule"]["turning"])
    assert STORED["other"]["seed"] == 2


def _training_fact(name, key, value):
    return lambda r: r["training"][name].__setitem__(key, value)


@pytest.mark.parametrize("change", [
    lambda r: _cell(r).__setitem__("speed_std", 0.0),  # a controller that never changes speed
    lambda r: r.__setitem__("random_speed", [0.0, 0.0]),
    lambda r: r.__setitem__("seconds", 0),
    _training_fact("neural", "trials", 0),
    _training_fact("neural", "final_error", 0.0),
    _training_fact("neural", "note", None),
    _training_fact("neural", "note", True),
    _training_fact("neural", "note", "x" * 199),
    _training_fact("neural", "note", -3.5),
    _training_fact("neural", "final_fitness", -5.0),  # a fitness may be below zero
    lambda r: _cell(r)["first_stuck"][0].__setitem__(0, -1),
    lambda r: _cell(r)["first_stuck"][0].__setitem__(0, 60),
    lambda r: _cell(r)["cells"][0].__setitem__(0, 61),
    lambda r: _cell(r)["turning"][0].__setitem__(0, math.pi),
    lambda r: r["recording"].__setitem__("corner_escapes", 0),
])
def test_values_at_the_edge_of_what_a_run_gives_are_accepted(tmp_path, stored, change):
    config, result = stored
    edited = copy.deepcopy(result)
    change(edited)
    got, why = accepted(tmp_path, config, edited)
    assert why is None and got is not None


@pytest.mark.parametrize("change, why", [
    (_training_fact("neural", "n_hidden", 0), r"training.neural.n_hidden = 0 is not a count >= 1"),
    (_training_fact("neural", "trials", -1), r"training.neural.trials = -1 is not a count >= 0"),
    (_training_fact("neural", "accepted", True), r"training.neural.accepted = True is not a count"),
    (_training_fact("neural", "final_error", -0.5), r"training.neural.final_error = -0.5 is not a finite number >= 0"),
    (_training_fact("neural", "bias", 1), r"training.neural.bias = 1 is not true or false"),
    (_training_fact("neural", "note", "x" * 200), r"training.neural.note = 'x+' is not a finite number, a flag, a short"),
    (_training_fact("neural", "note", float("inf")), r"training.neural.note = inf is not a finite number"),
    (_training_fact("neural", "n_hidden", 10_001), r"training.neural names no network \(n_hidden 10001"),
    (lambda r: _cell(r).__setitem__("speed_std", -1e-9), r"speed_std = -1e-09 is not a finite number >= 0"),
    (lambda r: r["training"].__setitem__("neural", []), r"training.neural is not a table"),
    (lambda r: r.__setitem__("seconds", -1.0), r"seconds = -1.0 is not a finite number >= 0"),
    (lambda r: _cell(r).__setitem__("speed_mean", True), r"speed_mean = True is not a finite number"),
    (lambda r: r["recording"].__setitem__("injected", 1), r"recording holds 'injected'"),
    (lambda r: r.__setitem__("injected", 1), r"the result holds 'injected'"),
])
def test_training_facts_are_checked_by_kind(tmp_path, stored, change, why):
    config, result = stored
    edited = copy.deepcopy(result)
    change(edited)
    got, reason = accepted(tmp_path, config, edited)
    assert got is None and reason is not None and re.search(why, reason), reason


def test_a_network_with_bias_terms_is_checked_against_its_own_length(tmp_path, stored):
    from colony.control.mlp import MLPController

    config, result = stored
    for bias in (True, False):
        for hidden in (1, 3):
            edited = copy.deepcopy(result)
            info = edited["training"]["neural"]
            info.update(n_hidden=hidden, bias=bias, chromosome=[0.1] * MLPController.chromosome_length(7, hidden, 2, bias))
            assert accepted(tmp_path, config, edited)[1] is None
            info["chromosome"] = info["chromosome"][:-1]
            assert "chromosome has shape" in accepted(tmp_path, config, edited)[1]
