"""The printed report (colony.study.report): each finding's line and notes, and the summary's verdict lines."""

import pytest

import dataclasses

from colony.study.claims import CLAIMS, SUBSTANTIVE, Kind, Measure
from colony.study.finding import Counterexamples, Effect, Finding
from colony.study.kinds import Verdict
from colony.study.report import finding_line, format_p, summary_lines


def _finding(key="k", verdict="holds", p_value=0.004, p_raw=0.001, adjustment="holm", counterexamples=None):
    return Finding(key=key, claim="Maze: A travels farther than B", kind=Kind.FARTHER, measure=Measure.DISTANCE,
                   world="maze", a="a", b="b", mean_a=2.0, mean_b=1.0,
                   effect=Effect("ratio", 1.234, (1.1, 1.4), 1.0, 0.95), p_value=p_value, p_raw=p_raw, p_exact=True,
                   p_floor=False, adjustment=adjustment, test="two-sided", pass_rate=0.9, passes=9, seeds=10,
                   verdict=Verdict(verdict), per_seed=(), counterexamples=counterexamples)


@pytest.mark.parametrize(("robots", "seeds", "text"), [(1, 1, "1 robot stuck on 1 of 10 seeds"),
                                                       (4, 2, "4 robots stuck on 2 of 10 seeds"),
                                                       (0, 0, "no robot stuck on any of 10 seeds")])
def test_a_universal_claims_counterexamples_are_counted_in_words_below_its_line(robots, seeds, text):
    finding = _finding(verdict="refuted" if robots else "holds", p_value=None, p_raw=None, adjustment="none",
                       counterexamples=Counterexamples(robots, seeds))
    line, note = finding_line(finding).split("\n")
    assert line.startswith(finding.verdict) and "p=-" in line and "holds on 9/10 seeds" in line
    assert note == " " * 20 + text


def test_a_findings_line_gives_effect_interval_p_and_pass_rate():
    line = finding_line(_finding())
    assert line == (f"{'holds':<19} {'Maze: A travels farther than B':<62} effect 1.23 [1.1, 1.4] 95.0%  p=0.004  "
                    "holds on 9/10 seeds")
    assert format_p(0.00012) == "p=0.00012"
    assert format_p(0.0001, floor=True) == "p<0.0001"
    assert format_p(0.0137, floor=False) == "p=0.0137" and format_p(None) == "p=-"


def test_a_p_value_the_holm_adjustment_lifted_over_alpha_is_noted_with_its_raw_value():
    lines = finding_line(_finding(verdict="not significant", p_value=0.08, p_raw=0.02)).split("\n")
    assert lines[1].strip() == "raw p=0.02 before the Holm adjustment"
    assert "\n" not in finding_line(_finding(p_value=0.01, p_raw=0.002))  # significant either way: no note


def _report(verdicts, departures=(), claims=CLAIMS):
    universal = {"p_value": None, "p_raw": None, "adjustment": "none", "counterexamples": Counterexamples(3, 2)}
    findings = [_finding(key=claim.key, verdict=verdict, **(universal if verdict == "refuted" else {"p_value": 0.01}))
                for claim, verdict in zip(claims, verdicts)]
    return {"findings": findings, "settings": {"seeds": list(range(10)), "alpha": 0.05, "adjust": True},
            "departures": list(departures), "choices": [], "notes": []}


def test_the_summary_counts_the_papers_substantive_and_control_claims_apart():
    substantive = [c for c in CLAIMS if c.key in SUBSTANTIVE]
    controls = [c for c in CLAIMS if c.key not in SUBSTANTIVE]
    lines = summary_lines(_report(["holds", "not significant", "refuted", "holds", "holds", "holds"],
                                  claims=substantive + controls[:2]))
    assert lines[0].startswith("Findings over 10 seeds (effect [interval over seeds], sign-flip test, p Holm-adjusted")
    text = "\n".join(lines)
    assert ("The paper's substantive claims (its network against the rule controller): 2 of 4 hold "
            "(1 not significant, 1 refuted)") in text
    assert "The paper's control claims (the random controller, Empty World): 2 of 2 hold." in text
    assert lines[-1] == "No setting departs from one the paper states."


def test_the_summary_names_a_counterexample_and_a_claim_significantly_below():
    lines = summary_lines(_report(["significantly below", "refuted"], departures=["robots = 5 (paper: 10)"],
                                  claims=[c for c in CLAIMS if c.key in ("maze_neural_as_rule", "maze_neural_never_stuck")]))
    assert any(line.startswith("Refuted by counterexample: Maze: A travels farther than B: 3 robots on 2 of 10")
               for line in lines)
    assert any(line.startswith("Significantly below: Maze: A travels farther than B: A / B = 1.23") for line in lines)
    assert "0 of 2 hold (1 significantly below, 1 refuted)" in "\n".join(lines)
    assert lines[-1] == "Settings that depart from the paper's stated ones: robots = 5 (paper: 10)"


def test_the_summary_heads_each_holm_family_with_its_size():
    claims = [c for c in CLAIMS if c.key in SUBSTANTIVE]
    report = _report(["holds"] * 4, claims=claims)
    report["findings"] = [dataclasses.replace(f, family="the paper's claims" if i < 3 else "comparisons: x")
                          for i, f in enumerate(report["findings"])]
    report["adjustment"] = {"the paper's claims": {"not_run": 11}, "comparisons: x": {"not_run": 0}}
    lines = summary_lines(report)
    assert lines[1] == " the paper's claims: one Holm family of 14 tests, 11 not run here counted as p = 1"
    assert lines[5] == " comparisons: x: one Holm family of 1 tests"


def _result(distances):
    """A task result holding ``distances`` (repetitions x robots) for the rule controller in every world."""
    from colony.sim.worldgen import WORLD_NAMES

    cell = {"distance": distances, "stuck": [[False] * len(row) for row in distances]}
    return {"worlds": {str(w): {"steps": 10, "controllers": {"rule": cell}} for w in WORLD_NAMES}}


def test_the_pooled_standard_deviation_is_over_every_robot_of_every_seed_not_a_mean_of_per_seed_ones():
    import numpy as np

    from colony.study.report import distance_table

    a, b = [[1.0, 1.0], [1.0, 1.0]], [[3.0, 5.0], [3.0, 5.0]]  # per seed: std 0 and 1; pooled: 1.6583...
    pooled = distance_table([_result(a), _result(b)])["maze"]["rule"]
    assert pooled["std"] == pytest.approx(float(np.std([1, 1, 1, 1, 3, 5, 3, 5])))
    assert pooled["mean"] == pytest.approx(2.5)
    assert distance_table([_result(b)])["maze"]["rule"]["std"] == pytest.approx(1.0)


def test_a_derived_margin_is_half_the_rule_controllers_advantage_over_random_on_the_same_seeds():
    import numpy as np

    from colony.study.claims import claims_for
    from colony.study.config import StudyConfig
    from colony.study.report import equivalence_margins

    def seed(rule, random, neural):
        cell = lambda d: {"distance": np.full(3, d), "cells": np.full(3, d / 2), "stuck": np.zeros(3, bool)}  # noqa: E731
        return {"_steps": {"maze": 100}, "maze": {"rule": cell(rule), "random": cell(random), "neural": cell(neural)}}

    data = [seed(100.0, 20.0, 80.0), seed(140.0, 20.0, 90.0)]  # rule 120, random 20: (1 - 20 / 120) / 2
    claims = claims_for(("rule", "random", "neural"))
    derived = equivalence_margins(StudyConfig(margin_basis="half_rule_advantage"), claims, data)
    assert derived["maze_neural_as_rule"]["margin"] == pytest.approx((1 - 20 / 120) / 2)
    assert derived["maze_neural_cells_as_rule"]["margin"] == pytest.approx((1 - 10 / 60) / 2)  # cells: its measure
    assert "half the rule controller's advantage" in derived["maze_neural_as_rule"]["from"]
    fixed = equivalence_margins(StudyConfig(margin=0.3), claims, data)
    assert fixed["maze_neural_as_rule"] == {"margin": 0.3, "basis": "fixed", "from": "fixed in advance (margin)"}
    alone = equivalence_margins(StudyConfig(margin=0.3, margin_basis="half_rule_advantage", controllers=("rule", "neural")),
                                claims_for(("rule", "neural")), data)
    assert alone["maze_neural_as_rule"]["margin"] == 0.3 and "no random controller" in alone["maze_neural_as_rule"]["from"]
