"""The summary's notes under each finding (colony.study.report)."""

import pytest


@pytest.mark.parametrize(("robots", "seeds", "text"), [(1, 1, "1 robot stuck on 1 of 10 seeds"),
                                                       (4, 2, "4 robots stuck on 2 of 10 seeds"),
                                                       (0, 0, "no robot stuck on any of 10 seeds")])
def test_a_universal_claims_counterexamples_are_counted_in_words(robots, seeds, text):
    from colony.study.report import _notes

    finding = {"counterexamples": {"robots": robots, "seeds": seeds}, "seeds": 10, "verdict": "not significant",
               "effect": {"confidence": 0.95}, "p_raw": None, "p_value": 1.0}
    assert _notes(finding)[0] == text
