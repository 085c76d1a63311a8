"""Variants side by side and against each other: a claim's effect compared between variants, paired by seed."""

import numpy as np
import pytest

from colony.study.claims import Claim, Kind
from colony.study.comparison import contrast_table, contrasts, side_by_side
from colony.study.stats import evaluate, holm

RATIO = Claim("r", "A farther than B", Kind.FARTHER, "maze", "a", "b")
STUCK = Claim("s", "A never stuck", Kind.NEVER_STUCK, "maze", "a")


def _report(a, b, stuck=None, seeds=None):
    """A variant's report of the two claims from per-seed distances (one robot each) and stuck flags."""
    seeds = list(range(len(a))) if seeds is None else seeds
    stuck = [[0, 0]] * len(a) if stuck is None else stuck
    data = [{"_steps": {"maze": 100}, "maze": {
        "a": {"distance": np.array([x, x]), "stuck": np.array(s, bool)},
        "b": {"distance": np.array([y, y]), "stuck": np.zeros(2, bool)}}} for x, y, s in zip(a, b, stuck)]
    return {"findings": [evaluate(c, data, seeds, resamples=999) for c in (RATIO, STUCK)]}


def test_a_variant_that_halves_the_ratio_on_every_seed_is_lower():
    rng = np.random.default_rng(0)
    b = rng.uniform(80, 120, 10)
    ratios = rng.uniform(1.2, 1.6, 10)
    base = _report(ratios * b, b)
    half = _report(0.5 * ratios * b, b)
    same = _report(ratios * b * rng.choice([0.95, 1.05], 10), b)
    found = contrasts({"base": base, "half": half, "same": same}, resamples=999)
    by = {(c["variant"], c["key"]): c for c in found}
    c = by[("half", "r")]
    assert c["effect"]["value"] == pytest.approx(0.5) and c["effect"]["ci"] == pytest.approx([0.5, 0.5])
    assert c["direction"] == "lower" and c["seeds"] == 10 and c["baseline"] == "base"
    assert c["p_raw"] == pytest.approx(2 / 1024)
    assert by[("same", "r")]["direction"] == "n.s."
    # Holm over one claim's contrasts (2 variants); the stuck claim's are identical runs, no test.
    assert c["p_value"] == pytest.approx(2 * 2 / 1024) and c["adjustment"] == "holm over 2 contrasts of this claim"
    assert by[("half", "s")]["identical"] and by[("half", "s")]["direction"] == "same"
    assert by[("half", "s")]["adjustment"] == "none"


def test_contrasts_pair_by_seed_not_by_position():
    b = np.array([100.0, 50.0, 80.0, 120.0, 60.0, 90.0])
    a = b * np.array([1.1, 1.5, 1.2, 1.3, 1.4, 1.25])
    base = _report(a, b, seeds=[0, 1, 2, 3, 4, 5])
    order = [5, 3, 1, 0, 2, 4]
    shuffled = _report(a[order] * 2, b[order], seeds=order)  # the same seeds listed in another order
    c = next(x for x in contrasts({"base": base, "twice": shuffled}, resamples=999) if x["key"] == "r")
    assert c["effect"]["value"] == pytest.approx(2.0) and c["effect"]["ci"] == pytest.approx([2.0, 2.0])


def test_only_shared_seeds_are_compared_and_fractions_by_difference():
    d = [100.0] * 8
    base = _report(d, d, stuck=[[1, 1]] * 8)
    fewer = _report(d[:6], d[:6], stuck=[[0, 0]] * 6, seeds=[2, 3, 4, 5, 6, 7])
    c = next(x for x in contrasts({"base": base, "fewer": fewer}, resamples=999, adjust=False) if x["key"] == "s")
    assert c["seeds"] == 6 and c["effect"]["value"] == pytest.approx(-1.0) and c["direction"] == "lower"
    assert c["effect"]["null"] == 0.0 and c["p_value"] == pytest.approx(2 / 64) and c["adjustment"] == "none"
    with pytest.raises(Exception, match="--baseline 'nope' is not a variant"):
        contrasts({"base": base}, baseline="nope")


def test_the_tables_show_verdict_effect_interval_p_and_seeds():
    rng = np.random.default_rng(1)
    b = rng.uniform(80, 120, 10)
    reports = {"one": _report(1.4 * b, b), "two": _report(0.7 * b, b)}
    table = side_by_side(reports)
    assert table.splitlines()[0] == "| claim | one | two |"
    assert "| A farther than B | holds 1.4 [1.4, 1.4] p=0.00195 10/10 | REVERSED 0.7 [0.7, 0.7] p=0.00195 0/10 |" in table
    versus = contrast_table(contrasts(reports, resamples=999))
    assert versus.splitlines()[0] == "| claim: variant against one | two |"
    assert "| A farther than B | lower x0.5 [0.5, 0.5] p=0.00195 |" in versus
    assert "A never stuck" not in versus  # no variant changes it: left out


def test_each_claims_contrasts_are_a_holm_family_of_their_own():
    rng = np.random.default_rng(1)
    b = rng.uniform(80, 120, 10)
    ratios = rng.uniform(1.2, 1.6, 10)
    base = _report(ratios * b, b)
    half = _report(0.5 * ratios * b, b, stuck=[[1, 1]] * 10)
    near = _report(ratios * b * rng.choice([0.9, 1.05], 10), b, stuck=[[1, 0], [0, 0]] * 5)
    found = contrasts({"base": base, "half": half, "near": near}, resamples=999)
    assert not any(c["identical"] for c in found) and len(found) == 4
    for key in ("r", "s"):
        family = [c for c in found if c["key"] == key]
        assert [c["p_value"] for c in family] == pytest.approx(holm([c["p_raw"] for c in family]))
        assert all(c["adjustment"] == "holm over 2 contrasts of this claim" for c in family)
    raw = {(c["variant"], c["key"]): c["p_raw"] for c in contrasts({"base": base, "half": half, "near": near},
                                                                     resamples=999, adjust=False)}
    assert raw == {(c["variant"], c["key"]): c["p_raw"] for c in found}
