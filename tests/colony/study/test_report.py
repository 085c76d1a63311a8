"""The printed report (colony.study.report): each finding's line and notes, and the summary's verdict lines."""

import pytest

from colony.study.claims import CLAIMS, Kind, Measure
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
    assert note == " " * 18 + text


def test_a_findings_line_gives_effect_interval_p_and_pass_rate():
    line = finding_line(_finding())
    assert line == (f"{'holds':<15} {'Maze: A travels farther than B':<62} effect 1.23 [1.1, 1.4]  p=0.004  "
                    "holds on 9/10 seeds")
    assert format_p(0.00012) == "p=0.00012"
    assert format_p(0.0001, floor=True) == "p<0.0001"
    assert format_p(0.0137, floor=False) == "p=0.0137" and format_p(None) == "p=-"


def test_a_p_value_the_holm_adjustment_lifted_over_alpha_is_noted_with_its_raw_value():
    lines = finding_line(_finding(verdict="not significant", p_value=0.08, p_raw=0.02)).split("\n")
    assert lines[1].strip() == "raw p=0.02 before the Holm adjustment"
    assert "\n" not in finding_line(_finding(p_value=0.01, p_raw=0.002))  # significant either way: no note


def _report(verdicts, departures=()):
    universal = {"p_value": None, "p_raw": None, "adjustment": "none", "counterexamples": Counterexamples(3, 2)}
    findings = [_finding(key=claim.key, verdict=verdict, **(universal if verdict == "refuted" else {"p_value": 0.01}))
                for claim, verdict in zip(CLAIMS, verdicts)]
    return {"findings": findings, "settings": {"seeds": list(range(10)), "alpha": 0.05, "adjust": True},
            "departures": list(departures), "choices": [], "notes": []}


def test_the_summary_says_whether_every_claim_of_the_paper_holds():
    lines = summary_lines(_report(["holds"] * 3))
    assert lines[0].startswith("Findings over 10 seeds (effect [95% interval over seeds], sign-flip test p Holm")
    assert any(line.startswith("All 3 claims of the paper checked here hold significantly") for line in lines)
    assert lines[-1] == "No setting departs from one the paper states."


def test_the_summary_counts_the_claims_that_fail_and_names_a_counterexample():
    lines = summary_lines(_report(["holds", "refuted", "not significant"], departures=["robots = 5 (paper: 10)"]))
    assert "1 of 3 claims of the paper hold significantly" in "\n".join(lines)
    assert "1 refuted, 1 not significant." in "\n".join(lines)
    assert any(line.startswith("Refuted by counterexample: Maze: A travels farther than B: 3 robots on 2 of 10")
               for line in lines)
    assert lines[-1] == "Settings that depart from the paper's stated ones: robots = 5 (paper: 10)"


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
