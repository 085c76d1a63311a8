"""The sign-flip test inverted: its interval excludes a null exactly when the test rejects it, and covers as a 95% one should.

Also Holm's applied levels (rejected exactly when p < level) and the claims' families, which
do not change with the other controllers a study runs.
"""

import math

import numpy as np
import pytest

from colony.errors import ConfigError
from colony.study.claims import CLAIMS, Claim, Kind, absent_from_paper_family, claims_for, families
from colony.study.inference import holm, holm_levels, invert, sign_flip_test
from colony.study.kinds import KINDS, Verdict
from colony.study.stats import evaluate, evaluate_all


def _data(rng, n, ratio):
    """One simulated study: (a, b) per seed, an effect near its null so that the tests go both ways."""
    b = rng.normal(140.0, 8.0, n)
    if ratio:
        return b * rng.normal(rng.uniform(0.8, 1.2), 0.15, n), b
    return rng.normal(rng.uniform(-0.1, 0.1), 0.15, n), np.zeros(n)


@pytest.mark.parametrize("n", [6, 10, 20])  # 20: Monte Carlo sign patterns
@pytest.mark.parametrize("ratio", [True, False], ids=["ratio", "difference"])
def test_the_interval_excludes_a_null_exactly_when_the_test_rejects_it(n, ratio):
    rng = np.random.default_rng(n + 100 * ratio)
    rejected = kept = 0
    for study in range(60):
        a, b = _data(rng, n, ratio)
        inv = invert(a, b, ratio=ratio, resamples=999, seed=study)
        for level in (0.05, 0.05 / 3, 0.2):
            lo, hi = inv.two_sided(level)
            low, high = inv.one_sided_pair(level)
            ends = [lo, hi, low, high]
            for null in [1.0 if ratio else 0.0, *ends, *(e + d for e in ends for d in (-1e-9, 1e-9))]:
                if not math.isfinite(null):
                    continue
                two = inv.p_two_sided(null).value < level
                assert two == (null < lo or null > hi), (study, level, null)
                assert (inv.p_greater(null).value < level) == (null < low)
                assert (inv.p_less(null).value < level) == (null > high)
                rejected += two
                kept += not two
    assert rejected > 100 and kept > 100  # both answers met


@pytest.mark.parametrize("n", [8, 20])
def test_the_inverted_test_is_the_sign_flip_test_of_a_minus_theta_b(n):
    rng = np.random.default_rng(n)
    a, b = _data(rng, n, True)
    inv = invert(a, b, ratio=True, resamples=999, seed=4)
    for theta in (0.8, 1.0, float(a.mean() / b.mean()) + 0.01, 1.2):
        assert inv.p_greater(theta).value == pytest.approx(sign_flip_test(a - theta * b, "greater", 999, 4).value)
        assert inv.p_less(theta).value == pytest.approx(sign_flip_test(a - theta * b, "less", 999, 4).value)
    x = a - b
    diff = invert(x, None, ratio=False, resamples=999, seed=4)
    if n <= 16:  # exact: twice the one-sided p is the two-sided p of |mean|
        assert diff.p_two_sided(0.0).value == pytest.approx(sign_flip_test(x, "two-sided", 999, 4).value)


def test_a_ratio_whose_denominator_is_not_positive_cannot_be_inverted_and_few_seeds_give_no_bound():
    assert invert([1.0, 2.0], [1.0, 0.0], ratio=True, resamples=99, seed=0) is None
    assert invert([1.0], [1.0], ratio=True, resamples=99, seed=0) is None
    few = invert([2.0, 2.1, 1.9], [1.0, 1.0, 1.0], ratio=True, resamples=99, seed=0)
    assert few.two_sided(0.05) == (-math.inf, math.inf)  # 2/8 patterns: no null is rejected at 5%
    assert few.p_two_sided(1.0).value == pytest.approx(0.25)


def test_exact_ties_stay_exact():
    # Seeds with no difference flip to the same mean: the null 0 is as extreme as them, so not rejected by them.
    x = np.array([0.0, 0.0, 0.0, 0.1, 0.2, 0.1, 0.3, 0.2])
    inv = invert(x, None, ratio=False, resamples=99, seed=0)
    assert inv.p_greater(0.0).value == pytest.approx(sign_flip_test(x, "greater", 99, 0).value)
    equal = invert(np.full(6, 5.0), np.full(6, 5.0), ratio=True, resamples=99, seed=0)
    assert equal.p_two_sided(1.0).value == 1.0 and equal.two_sided(0.05) == (1.0, 1.0)
    none = invert(np.zeros(6), None, ratio=False, resamples=99, seed=0)  # no difference on any seed
    assert none.p_two_sided(0.0).value == 1.0 and none.two_sided(0.05) == (0.0, 0.0)


def _draw_ratio(rng, shape):
    rule = rng.normal(140.0, 8.0, shape)
    return rule * (0.1 + 1.4 * rng.beta(3.32, 3.51, shape)), rule


@pytest.mark.parametrize(("ratio", "truth"), [(True, 0.1 + 1.4 * 3.32 / (3.32 + 3.51)), (False, 0.55)],
                         ids=["neural/rule distance", "stuck difference"])
def test_the_inverted_intervals_cover_about_95_percent_at_10_seeds(ratio, truth):
    rng = np.random.default_rng(11)
    covered = []
    for study in range(600):
        if ratio:
            a, b = _draw_ratio(rng, 10)
        else:
            a, b = rng.binomial(30, rng.beta(56, 44, 10)) / 30.0, rng.binomial(30, 0.01, 10) / 30.0  # 0.56 - 0.01
        lo, hi = invert(a, b, ratio=ratio, resamples=99, seed=study).two_sided(0.05)
        covered.append(lo <= truth <= hi)
    assert 0.92 <= np.mean(covered) <= 0.985, f"coverage {np.mean(covered):.3f} of a 95% interval at 10 seeds"


def test_holms_applied_levels_reject_exactly_what_holm_rejects():
    rng = np.random.default_rng(3)
    for _ in range(300):
        p = list(rng.uniform(0, 0.06, rng.integers(1, 15)) ** rng.uniform(0.5, 2.0))
        levels = holm_levels(p, 0.05)
        for q, adjusted, level in zip(p, holm(p), levels):
            assert (adjusted < 0.05) == (q < level)
    assert holm_levels([0.001, 0.04, None, 0.02], 0.05) == [0.05 / 3, 0.05, None, 0.05 / 2]
    assert holm_levels([0.001, 0.04, None, 0.03], 0.05) == [0.05 / 3, 0.05 / 2, None, 0.05 / 2]  # stopped at 0.03


def _seeds(rng, controllers, n=10):
    worlds = {}
    for world, steps in (("maze", 1000), ("aggregate", 1000), ("empty", 100)):
        worlds[world] = {c: {"distance": rng.normal(100 + 10 * k, 10, 6), "cells": rng.normal(50 + 5 * k, 5, 6),
                             "stuck": rng.random(6) < 0.2, "first_stuck": np.where(rng.random(6) < 0.3, 50, -1)}
                         for k, c in enumerate(controllers)}
    return [{"_steps": {"maze": 1000, "aggregate": 1000, "empty": 100}, **worlds} for _ in range(n)]


def _spread(seeds):
    rng = np.random.default_rng(9)
    for data in seeds:
        for world in ("maze", "aggregate", "empty"):
            for cell in data[world].values():
                cell["distance"] = cell["distance"] * rng.uniform(0.7, 1.3)
    return seeds


def test_a_claims_p_is_the_same_whichever_other_learners_the_study_runs():
    rng = np.random.default_rng(5)
    every = ("rule", "random", "neural", "gradient", "evolved")
    data = _spread(_seeds(rng, every))

    def found(controllers):
        claims = claims_for(controllers)
        kept = [{w: ({c: cell for c, cell in d[w].items() if c in controllers} if w != "_steps" else d[w])
                 for w in d} for d in data]
        out = evaluate_all(claims, kept, range(10), margin=0.25, alpha=0.05, resamples=999,
                           families=families(claims), absent={"the paper's claims": absent_from_paper_family(claims)})
        return {f.key: f for f in out}

    small, large = found(("rule", "random", "neural")), found(every)
    middle = found(("rule", "random", "neural", "evolved"))
    for key, f in small.items():
        assert large[key].p_value == f.p_value and large[key].effect.ci == f.effect.ci and large[key].family == f.family
    for key, f in middle.items():  # evolved's comparisons are its own family, whether or not gradient runs
        if "evolved" in key:
            assert large[key].p_value == f.p_value and f.family == "comparisons: evolved"
    # A study without the random controller still adjusts the paper's claims over all 14 of its tests.
    no_random = found(("rule", "neural"))
    assert no_random["aggregate_rule_vs_neural"].adjustment.startswith("holm over 14 claims")
    assert no_random["aggregate_rule_vs_neural"].p_value >= small["aggregate_rule_vs_neural"].p_value


def test_declared_families_take_their_comparisons_and_refuse_the_papers_claims():
    claims = claims_for(("rule", "random", "neural", "evolved"))
    groups = families(claims, (("explores", ("maze_neural_cells_as_rule", "maze_evolved_cells_as_rule")),))
    assert groups["explores"] == ["maze_neural_cells_as_rule", "maze_evolved_cells_as_rule"]
    assert "maze_evolved_cells_as_rule" not in groups["comparisons: evolved"]
    assert groups["the paper's claims"] == [c.key for c in CLAIMS]
    with pytest.raises(ConfigError, match="a claim of the paper"):
        families(claims, (("mine", ("maze_neural_as_rule",)),))
    with pytest.raises(ConfigError, match="does not test"):
        families(claims, (("mine", ("maze_ppo_vs_rule",)),))


@pytest.mark.parametrize("kind", [k for k in Kind if KINDS[k].alternative is not None])
def test_every_claims_verdict_agrees_with_its_printed_interval_and_p(kind):
    rng = np.random.default_rng(list(Kind).index(kind))
    claim = Claim("k", "claim", kind, "maze", "a", "b", other_world="aggregate")
    seen = set()
    for study in range(20):
        data = []
        for _ in range(10):
            shift = rng.uniform(0.7, 1.3)
            data.append({"_steps": {"maze": 1000, "aggregate": 1000}, **{w: {
                "a": {"distance": rng.normal(100 * shift, 10, 4), "stuck": rng.random(4) < 0.5 * shift,
                      "first_stuck": np.where(rng.random(4) < 0.5, 400 * shift, -1)},
                "b": {"distance": rng.normal(100, 10, 4), "stuck": rng.random(4) < 0.4,
                      "first_stuck": np.where(rng.random(4) < 0.5, 400, -1)}} for w in ("maze", "aggregate")}})
        f = evaluate(claim, data, range(10), margin=0.15, resamples=999, rng_seed=study)
        lo, hi = f.effect.ci
        null, upper = f.effect.null, f.effect.upper
        significant = f.p_value < 0.05
        if KINDS[kind].one_sided():
            excludes = lo > null and (upper is None or hi < upper)
        else:
            excludes = lo > null or hi < null
        assert significant == excludes, (study, f.p_value, f.effect)
        assert (f.verdict is Verdict.HOLDS) == (significant and KINDS[kind].claimed(lo, hi, null, upper))
        seen.add(f.verdict)
    assert len(seen) > 1 or kind is Kind.ALL_MOVE


def test_as_well_as_below_the_rule_says_so():
    # Network 0.8 +- 0.02 of the rule: within a 40% margin (holds) and significantly below 1; straddling a 20% one
    # (BELOW); wholly below a 10% one (reversed).
    rng = np.random.default_rng(2)
    data = [{"_steps": {"maze": 1000}, "maze": {"a": {"distance": np.array([80.0 * r]), "stuck": np.zeros(1, bool)},
                                                "b": {"distance": np.array([100.0]), "stuck": np.zeros(1, bool)}}}
            for r in rng.normal(1.0, 0.02, 10)]
    claim = Claim("k", "A as far as B", Kind.AS_FAR, "maze", "a", "b")
    wide = evaluate(claim, data, range(10), margin=0.40, resamples=999)
    narrow = evaluate(claim, data, range(10), margin=0.20, resamples=999)
    assert wide.verdict is Verdict.HOLDS and wide.below_b and wide.p_below_raw == pytest.approx(2 / 1024)
    assert narrow.verdict is Verdict.BELOW and narrow.below_b and narrow.effect.upper == pytest.approx(1 / 0.8)
    assert evaluate(claim, data, range(10), margin=0.10, resamples=999).verdict is Verdict.REVERSED
    assert narrow.effect.confidence == pytest.approx(0.9)  # TOST: the one-sided bounds at 5%
    over = evaluate(claim, [{**d, "maze": {"a": d["maze"]["b"], "b": d["maze"]["a"]}} for d in data], range(10),
                    margin=0.10, resamples=999)  # 1.25x: above the upper bound, not below
    assert over.verdict is Verdict.NOT_SIGNIFICANT and not over.below_b


def test_an_inversions_p_values_say_whether_exact_or_at_the_monte_carlo_floor():
    x = np.linspace(1.0, 2.0, 16)  # every seed positive: the smallest p of each test
    exact = invert(x, None, ratio=False, resamples=999, seed=0)
    assert exact.exact and exact.total == 2**16  # 16 seeds: still every pattern
    p = exact.p_greater(0.0)
    assert (p.value, p.exact, p.floor, p.patterns) == (1 / 2**16, True, False, 2**16)
    drawn = invert(np.linspace(1.0, 2.0, 17), None, ratio=False, resamples=999, seed=0)
    assert not drawn.exact and drawn.total == 1000
    p = drawn.p_greater(0.0)
    assert (p.value, p.exact, p.floor, p.patterns) == (1 / 1000, False, True, 999)
    two = drawn.p_two_sided(0.0)
    assert (two.value, two.floor, two.patterns) == (2 / 1000, True, 999)
    assert not drawn.p_greater(1.9).floor  # patterns as extreme: not at the floor
    assert invert([2.0, 3.0], [1.0, 1.0], ratio=True, resamples=99, seed=0) is not None  # two seeds suffice


def test_holms_applied_level_stops_at_a_p_equal_to_its_step():
    # 0.025 at the first step's 0.05 / 2 is not below it: Holm stops there, and 0.03 is not rejected at 0.05.
    assert holm_levels([0.025, 0.03], 0.05) == [0.025, 0.025]


def test_per_seed_passes_follow_each_rule():
    a, b = np.array([0.5, 0.8, 1.0, 1.3, 2.0]), np.ones(5)
    assert KINDS[Kind.AS_FAR].passes(a, b, 0.25).tolist() == [False, True, True, True, False]  # [0.75, 1.33]
    assert KINDS[Kind.NEVER_STUCK].passes(np.array([0.0, 0.1]), np.zeros(2), 0.25).tolist() == [True, False]
    assert KINDS[Kind.ALL_MOVE].passes(np.array([0.0, 0.5]), np.zeros(2), 0.25).tolist() == [False, True]
    assert KINDS[Kind.STUCK_SOONER].passes(np.array([0.5, 1.0]), np.ones(2), 0.25).tolist() == [True, False]
    assert KINDS[Kind.FARTHER].passes(np.array([1.0, 1.5]), np.ones(2), 0.25).tolist() == [False, True]


def test_equivalence_takes_the_larger_one_sided_p_and_both_bounds():
    rule = KINDS[Kind.AS_FAR]
    b = np.full(10, 100.0)
    above = invert(b * np.linspace(1.5, 1.6, 10), b, ratio=True, resamples=99, seed=0)  # above 1 / 0.75
    p = rule.test(above, 0.25)
    assert p.value == above.p_less(1 / 0.75).value and p.value == 1.0  # the upper test fails
    below = invert(b * np.linspace(0.6, 0.7, 10), b, ratio=True, resamples=99, seed=0)
    assert rule.test(below, 0.25).value == below.p_greater(0.75).value == 1.0
    assert rule.decide(0.01, (1.2, 1.5), 0.75, 0.05, upper=1 / 0.75) is Verdict.NOT_SIGNIFICANT
    assert rule.decide(0.01, (0.8, 1.2), 0.75, 0.05, upper=1 / 0.75) is Verdict.HOLDS
