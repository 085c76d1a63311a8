"""Claim statistics against cases computed by hand; each test names the one-line bug it is there to catch."""

import math

import numpy as np
import pytest
from scipy import stats as scipy_stats

from colony.study.claims import CLAIMS, Claim, Kind, Measure, claims_for, families
from colony.study.finding import Counterexamples
from colony.study.stats import (EXACT_LIMIT, HOLDS, NOT_SIGNIFICANT, REFUTED, REVERSED, decide, evaluate,
                                evaluate_all, fraction_interval, holm, mean_interval, ratio_interval, sign_flip_p,
                                sign_flip_test)

FARTHER = Claim("x", "A farther than B", Kind.FARTHER, "maze", "a", "b")
AS_FAR = Claim("eq", "A as far as B", Kind.AS_FAR, "maze", "a", "b")


def seeds_of(a_dist, b_dist, *, stuck_a=None, world="maze", cells_a=None, first_a=None, first_b=None, steps=100):
    """SeedData for two controllers: one list of per-robot distances per seed each (other measures filled in)."""
    out = []
    for k, (da, db) in enumerate(zip(a_dist, b_dist)):
        da, db = np.asarray(da, float), np.asarray(db, float)

        def cell(d, stuck=None, cells=None, first=None):
            return {"distance": d, "stuck": np.zeros(len(d), bool) if stuck is None else np.asarray(stuck, bool),
                    "cells": d if cells is None else np.asarray(cells, float), "displacement": d / 2,
                    "first_stuck": np.full(len(d), -1.0) if first is None else np.asarray(first, float),
                    "stuck_fraction": np.zeros(len(d)), "turning": np.zeros(len(d))}

        out.append({"_steps": {world: steps}, world: {
            "a": cell(da, None if stuck_a is None else stuck_a[k], None if cells_a is None else cells_a[k],
                      None if first_a is None else first_a[k]),
            "b": cell(db, first=None if first_b is None else first_b[k])}})
    return out


# -- the sign-flip test


def test_sign_flip_p_by_hand():
    # 3 positive differences: of the 8 sign patterns only all-plus and all-minus reach |mean| >= 2.
    assert sign_flip_p(np.array([1.0, 2.0, 3.0]), "two-sided", 999, 0) == pytest.approx(2 / 8)
    assert sign_flip_p(np.array([1.0, 2.0, 3.0]), "greater", 999, 0) == pytest.approx(1 / 8)
    # [1, -2, 3] (sum 2): of the 8 re-signings only 1-2+3, 1+2+3 and -1+2+3 sum to 2 or more -> 3 of 8.
    assert sign_flip_p(np.array([1.0, -2.0, 3.0]), "greater", 999, 0) == pytest.approx(3 / 8)
    assert sign_flip_p(np.array([1.0, -2.0, 3.0]), "less", 999, 0) == pytest.approx(6 / 8)
    assert sign_flip_p(np.zeros(5), "two-sided", 999, 0) == 1.0


@pytest.mark.parametrize("alternative", ["greater", "less", "two-sided"])
def test_sign_flip_test_equals_scipys_exact_permutation_test(alternative):
    rng = np.random.default_rng(4)
    for _ in range(5):
        d = rng.normal(0.3, 1.0, 9)
        expected = scipy_stats.permutation_test((d,), np.mean, permutation_type="samples", n_resamples=np.inf,
                                                alternative=alternative).pvalue
        assert sign_flip_p(d, alternative, 999, 0) == pytest.approx(expected, rel=1e-9)


def test_p_is_exact_up_to_16_seeds_and_a_floor_beyond():
    exact = sign_flip_test(np.ones(EXACT_LIMIT), "greater", 9999, 0)
    assert EXACT_LIMIT == 16
    assert exact.exact and not exact.floor and exact.value == 1 / 2**16 and exact.patterns == 2**16
    beyond = sign_flip_test(np.ones(17), "greater", 9999, 0)
    assert not beyond.exact and beyond.floor and beyond.value == pytest.approx(1 / 10_000)
    mixed = sign_flip_test(np.r_[np.ones(10), -np.ones(10)], "two-sided", 999, 0)
    assert not mixed.floor and mixed.value > 0.5


# -- intervals


def test_ratio_interval_is_the_delta_method_on_the_log_scale():
    a = np.array([10.0, 12.0, 9.0, 11.0, 13.0])
    b = np.array([5.0, 7.0, 5.0, 5.0, 6.0])
    n = len(a)
    cov = np.cov(a, b, ddof=1)
    se = math.sqrt((cov[0, 0] / a.mean() ** 2 + cov[1, 1] / b.mean() ** 2
                    - 2 * cov[0, 1] / (a.mean() * b.mean())) / n)
    t = scipy_stats.t.ppf(0.975, n - 1)  # a 95% interval: 2.5% in each tail
    centre = math.log(a.mean() / b.mean())
    assert ratio_interval(a, b, 0.05).tolist() == pytest.approx([math.exp(centre - t * se), math.exp(centre + t * se)])


def test_ratio_interval_pairs_the_seeds():
    # A is exactly twice B on every seed: paired, the ratio is known exactly; unpaired it would not be.
    b = np.array([3.0, 9.0, 5.0, 12.0, 7.0, 4.0])
    assert ratio_interval(2 * b, b, 0.05).tolist() == pytest.approx([2.0, 2.0])


def test_mean_and_fraction_intervals_by_hand():
    x = np.array([0.1, 0.3, 0.2, 0.4])
    t = scipy_stats.t.ppf(0.975, 3)
    half = t * x.std(ddof=1) / 2
    assert mean_interval(x, 0.05).tolist() == pytest.approx([0.25 - half, 0.25 + half])
    logit = math.log(0.25 / 0.75)
    s = t * x.std(ddof=1) / 2 / (0.25 * 0.75)
    assert fraction_interval(x, 30, 0.05).tolist() == pytest.approx(
        [1 / (1 + math.exp(-(logit - s))), 1 / (1 + math.exp(-(logit + s)))])
    # No robot stuck on any seed: not a point, the exact binomial bound over all 4 x 30 robots.
    assert fraction_interval(np.zeros(4), 30, 0.05).tolist() == pytest.approx([0.0, 1 - 0.025 ** (1 / 120)])


def _coverage(draw, truth, interval, n=10, studies=4000, seed=0):
    """The fraction of ``studies`` simulated studies of ``n`` seeds whose interval covers ``truth``."""
    rng = np.random.default_rng(seed)
    ci = interval(*draw(rng, (studies, n)))
    return float(np.mean((ci[:, 0] <= truth) & (truth <= ci[:, 1])))


def _neural_over_rule(rng, shape):
    """The rule controller's per-seed mean distance ~ N(140, 8); the network's ratio to it a skewed Beta on
    [0.1, 1.5] with mean 0.78 and sd 0.25 (as the paper's network varies from seed to seed)."""
    rule = rng.normal(140.0, 8.0, shape)
    return rule * (0.1 + 1.4 * rng.beta(3.32, 3.51, shape)), rule


def _evolved_over_rule(rng, shape):
    rule = rng.normal(140.0, 8.0, shape)
    return rule * (0.1 + 1.4 * rng.beta(22.8, 4.96, shape)), rule  # mean 1.25, skewed left


def _spreads(rng, shape):
    return rng.gamma(2.5, 16.0, shape), rng.gamma(6.0, 5.0, shape)  # noisy per-seed standard deviations


def _stuck_fractions(rng, shape):
    """Zero-inflated: 40% of seeds' networks never get stuck, the others' robots with a Beta(1, 3.5) chance."""
    chance = np.where(rng.random(shape) < 0.4, 0.0, rng.beta(1.0, 3.5, shape))
    return rng.binomial(30, chance) / 30.0, np.zeros(shape)


def _stuck_differences(rng, shape):
    return rng.binomial(30, rng.beta(56, 44, shape)) / 30.0, rng.binomial(30, 0.01, shape) / 30.0


@pytest.mark.parametrize(("draw", "truth", "method"), [
    (_neural_over_rule, (0.1 + 1.4 * 3.32 / (3.32 + 3.51)), "ratio"),
    (_evolved_over_rule, (0.1 + 1.4 * 22.8 / (22.8 + 4.96)), "ratio"),
    (_spreads, 40.0 / 30.0, "ratio"),
    (_stuck_fractions, 0.6 / 4.5, "fraction"),
    (_stuck_differences, 0.56 - 0.01, "difference"),
], ids=["neural/rule distance", "evolved/rule distance", "spread ratio", "stuck fraction", "stuck difference"])
def test_intervals_cover_at_least_93_percent_at_10_seeds(draw, truth, method):
    interval = {"ratio": lambda a, b: ratio_interval(a, b, 0.05),
                "fraction": lambda a, b: fraction_interval(a, 30, 0.05),
                "difference": lambda a, b: mean_interval(a - b, 0.05)}[method]
    covered = _coverage(draw, truth, interval)
    assert 0.93 <= covered <= 0.975, f"coverage {covered:.3f} of a 95% interval at 10 seeds"


# -- Holm


def test_holm_by_hand():
    # Sorted: 0.005 x4 = 0.02, 0.01 x3 = 0.03, 0.03 x2 = 0.06, 0.04 x1 = 0.04 -> raised to 0.06 (step-down).
    assert holm([0.01, 0.04, 0.03, 0.005]) == pytest.approx([0.03, 0.06, 0.06, 0.02])
    assert holm([0.6, 0.7]) == pytest.approx([1.0, 1.0])  # capped at 1
    assert holm([None, 0.02, None, 0.01]) == [None, pytest.approx(0.02), None, pytest.approx(0.02)]
    assert holm([0.03]) == [0.03]


def test_holm_takes_significance_from_a_claim_that_has_it_alone():
    # The case: 0.0137 alone is significant, among twelve claims it is not.
    others = [0.001] * 11
    adjusted = holm(others + [0.0137])
    assert adjusted[-1] == pytest.approx(0.0137) and adjusted[-1] < 0.05  # the largest p keeps its value ...
    adjusted = holm([0.0137, 0.0156] + [0.2] * 10)
    assert adjusted[0] == pytest.approx(12 * 0.0137) and adjusted[1] == pytest.approx(11 * 0.0156)  # ... not so here


def test_evaluate_all_adjusts_each_family_apart_and_can_be_turned_off():
    claims = [Claim(f"c{k}", "A farther", Kind.FARTHER, "maze", "a", "b") for k in range(3)]
    data = seeds_of([[3.0]] * 8, [[1.0]] * 8)
    raw = 2 / 256
    adjusted = evaluate_all(claims, data, range(8), margin=0.25, alpha=0.05, resamples=999,
                            families={"one": ["c0", "c1"], "other": ["c2"]})
    assert [f.p_value for f in adjusted] == pytest.approx([2 * raw, 2 * raw, raw])
    assert all(f.p_raw == pytest.approx(raw) for f in adjusted)
    assert adjusted[0].adjustment == "holm over 2 claims (one)"
    plain = evaluate_all(claims, data, range(8), margin=0.25, alpha=0.05, resamples=999, adjust_p=False)
    assert [f.p_value for f in plain] == pytest.approx([raw] * 3) and plain[0].adjustment == "none"


def test_an_adjusted_p_above_alpha_makes_the_claim_not_significant():
    claims = [Claim(f"c{k}", "A farther", Kind.FARTHER, "maze", "a", "b") for k in range(4)]
    data = seeds_of([[3.0]] * 6, [[1.0]] * 6)  # raw 2/64 = 0.031: significant alone, not x4
    alone = evaluate_all(claims[:1], data, range(6), margin=0.25, alpha=0.05, resamples=999)
    together = evaluate_all(claims, data, range(6), margin=0.25, alpha=0.05, resamples=999)
    assert alone[0].verdict == HOLDS and together[0].verdict == NOT_SIGNIFICANT


# -- verdicts


def test_a_directional_verdict_needs_the_whole_interval_on_one_side():
    assert decide(Kind.FARTHER, 0.01, (1.1, 1.3), 1.0, 0.05) == HOLDS
    assert decide(Kind.FARTHER, 0.01, (0.8, 0.9), 1.0, 0.05) == REVERSED
    assert decide(Kind.FARTHER, 0.01, (0.9, 1.1), 1.0, 0.05) == NOT_SIGNIFICANT  # only the low end below 1
    assert decide(Kind.FARTHER, 0.2, (0.8, 0.9), 1.0, 0.05) == NOT_SIGNIFICANT
    assert decide(Kind.MORE_STUCK, 0.01, (-0.3, -0.1), 0.0, 0.05) == REVERSED
    # "Sooner" claims A / B below 1.
    assert decide(Kind.STUCK_SOONER, 0.01, (0.2, 0.4), 1.0, 0.05) == HOLDS
    assert decide(Kind.STUCK_SOONER, 0.01, (1.2, 1.4), 1.0, 0.05) == REVERSED


def test_non_inferiority_needs_the_interval_above_the_margin():
    assert decide(Kind.AS_FAR, 0.01, (0.8, 1.3), 0.75, 0.05) == HOLDS
    assert decide(Kind.AS_FAR, 0.01, (1.2, 1.4), 0.75, 0.05) == HOLDS  # doing better is not a failure
    assert decide(Kind.AS_FAR, 0.01, (0.7, 0.9), 0.75, 0.05) == NOT_SIGNIFICANT  # merely overlapping the margin
    assert decide(Kind.AS_FAR, 0.2, (0.8, 0.9), 0.75, 0.05) == NOT_SIGNIFICANT
    assert decide(Kind.AS_FAR, 0.9, (0.5, 0.7), 0.75, 0.05) == REVERSED  # wholly below 1 - margin


def test_as_far_as_is_a_one_sided_non_inferiority_test():
    near = evaluate(AS_FAR, seeds_of([[96.0], [104.0]] * 4, [[100.0]] * 8), range(8), margin=0.25, resamples=999)
    assert near.verdict == HOLDS and near.p_value == pytest.approx(1 / 256)  # one-sided: 1 of 256 patterns
    assert near.effect.null == 0.75
    better = evaluate(AS_FAR, seeds_of([[125.0]] * 8, [[100.0]] * 8), range(8), resamples=999)
    assert better.verdict == HOLDS  # 1.25x the rule controller is at least as good
    far = evaluate(AS_FAR, seeds_of([[50.0]] * 8, [[100.0]] * 8), range(8), margin=0.25, resamples=999)
    assert far.verdict == REVERSED and far.effect.value == pytest.approx(0.5) and far.passes == 0
    # Short of B by 20% on every seed: within the margin, so non-inferior, but significantly below B.
    short = evaluate(AS_FAR, seeds_of([[80.0], [81.0]] * 4, [[100.0]] * 8), range(8), margin=0.25, resamples=999)
    assert short.verdict == HOLDS and short.below_b
    assert evaluate(AS_FAR, seeds_of([[80.0], [81.0]] * 4, [[100.0]] * 8), range(8), margin=0.1,
                    resamples=999).verdict == REVERSED


def test_a_consistent_difference_over_six_seeds_holds():
    a = [[12, 10, 11]] * 6
    b = [[6, 5, 4]] * 6
    f = evaluate(FARTHER, seeds_of(a, b), range(6), resamples=999)
    assert f.effect.value == pytest.approx(11 / 5)
    assert f.effect.ci == pytest.approx([11 / 5, 11 / 5])  # identical seeds: no uncertainty
    assert f.p_value == pytest.approx(2 / 64) and f.p_exact and not f.p_floor
    assert f.verdict == HOLDS and f.passes == 6 and f.pass_rate == 1.0
    assert (f.mean_a, f.mean_b) == (11.0, 5.0)
    assert f.seeds_significant == (0, 0)  # 3 robots: no per-seed Wilcoxon can reach 0.05
    reverse = evaluate(FARTHER, seeds_of(b, a), range(6), resamples=999)
    assert reverse.verdict == REVERSED and reverse.passes == 0


def test_five_seeds_cannot_reach_significance_with_a_sign_flip_test():
    f = evaluate(FARTHER, seeds_of([[3.0]] * 5, [[1.0]] * 5), range(5), resamples=999)
    assert f.p_value == pytest.approx(2 / 32) and f.verdict == NOT_SIGNIFICANT


def test_mixed_directions_are_not_significant_and_pass_rate_counts_seeds():
    a = [[10.0], [10.0], [10.0], [4.0], [4.0], [4.0]]
    b = [[5.0]] * 6
    f = evaluate(FARTHER, seeds_of(a, b), range(6), resamples=999)
    assert f.verdict == NOT_SIGNIFICANT and f.passes == 3 and f.pass_rate == 0.5
    lo, hi = f.effect.ci
    assert lo < 1.0 < hi


def test_never_stuck_is_refuted_by_a_single_stuck_robot():
    claim = Claim("ns", "A never stuck", Kind.NEVER_STUCK, "maze", "a")
    d = [[1.0, 1.0]] * 6
    clean = evaluate(claim, seeds_of(d, d), range(6), resamples=999)
    assert clean.verdict == HOLDS and clean.effect.value == 0.0 and clean.p_value is None
    assert clean.counterexamples == Counterexamples(robots=0, seeds=0)
    one = evaluate(claim, seeds_of(d, d, stuck_a=[[1, 0]] + [[0, 0]] * 5), range(6), resamples=999)
    assert one.verdict == REFUTED and one.counterexamples == Counterexamples(robots=1, seeds=1)
    assert one.effect.value == pytest.approx(0.5 / 6)
    many = evaluate(claim, seeds_of(d, d, stuck_a=[[1, 1], [1, 0]] + [[0, 0]] * 4), range(6), resamples=999)
    assert many.counterexamples == Counterexamples(robots=3, seeds=2)
    # Holm leaves a claim without a test alone.
    both = evaluate_all([claim, FARTHER], seeds_of(d, d, stuck_a=[[1, 0]] * 6), range(6), margin=0.25,
                        alpha=0.05, resamples=999)
    assert both[0].verdict == REFUTED and both[0].p_value is None


def test_all_move_is_one_sided():
    claim = Claim("am", "all move", Kind.ALL_MOVE, "maze")
    f = evaluate(claim, seeds_of([[2.0, 3.0]] * 7, [[1.0, 1.5]] * 7), range(7), resamples=999)
    assert f.p_value == pytest.approx(1 / 128) and f.verdict == HOLDS
    assert f.mean_a == pytest.approx(1.25)  # the smaller controller's mean
    # "All three" are the paper's: a further learner that does not move leaves the claim alone.
    three = [{"_steps": {"maze": 10}, "maze": {c: {"distance": np.full(2, d), "stuck": np.zeros(2, bool)}
                                              for c, d in (("rule", 5.0), ("random", 2.0), ("neural", 3.0),
                                                           ("evolved", 0.0))}}] * 7
    assert evaluate(claim, three, range(7), resamples=999).mean_a == pytest.approx(2.0)


def test_stuck_sooner_compares_the_mean_steps_before_first_stuck():
    claim = Claim("so", "A stuck sooner", Kind.STUCK_SOONER, "maze", "a", "b")
    d = [[1.0, 1.0]] * 8
    first_a = [[150, -1]] * 8  # one robot stuck at step 150, one never (counts as 1000 steps)
    f = evaluate(claim, seeds_of(d, d, first_a=first_a, steps=1000), range(8), resamples=999)
    assert (f.mean_a, f.mean_b) == (575.0, 1000.0)
    assert f.effect.value == pytest.approx(0.575) and f.verdict == HOLDS and f.passes == 8


def test_spread_compares_standard_deviations_per_seed():
    claim = Claim("sp", "A varies more", Kind.MORE_SPREAD, "maze", "a", "b")
    f = evaluate(claim, seeds_of([[0.0, 4.0]] * 6, [[1.0, 3.0]] * 6), range(6), resamples=999)
    assert f.effect.value == pytest.approx(2.0) and f.verdict == HOLDS


def test_a_claim_on_cells_compares_cells_not_distance():
    claim = Claim("cv", "A covers more", Kind.FARTHER, "maze", "a", "b", measure=Measure.CELLS)
    # A travels less than B but covers three times the cells.
    f = evaluate(claim, seeds_of([[50.0]] * 6, [[100.0]] * 6, cells_a=[[300.0]] * 6), range(6), resamples=999)
    assert f.effect.value == pytest.approx(3.0) and f.verdict == HOLDS
    assert f.effect.name == "ratio of mean cells visited A / B"


# -- the claims


def test_the_papers_claims_are_its_section_vi():
    table = {c.key: (c.kind, c.world, c.a, c.b, c.other_world) for c in CLAIMS}
    assert table == {
        "maze_rule_vs_random": (Kind.FARTHER, "maze", "rule", "random", ""),
        "maze_neural_vs_random": (Kind.FARTHER, "maze", "neural", "random", ""),
        "maze_neural_as_rule": (Kind.AS_FAR, "maze", "neural", "rule", ""),
        "maze_neural_spread": (Kind.MORE_SPREAD, "maze", "neural", "rule", ""),
        "maze_neural_never_stuck": (Kind.NEVER_STUCK, "maze", "neural", "", ""),
        "maze_random_stuck": (Kind.MORE_STUCK, "maze", "random", "rule", ""),
        "aggregate_rule_vs_random": (Kind.FARTHER, "aggregate", "rule", "random", ""),
        "aggregate_neural_vs_random": (Kind.FARTHER, "aggregate", "neural", "random", ""),
        "aggregate_rule_vs_neural": (Kind.FARTHER, "aggregate", "rule", "neural", ""),
        "aggregate_random_stuck": (Kind.MORE_STUCK, "aggregate", "random", "rule", ""),
        "empty_all_move": (Kind.ALL_MOVE, "empty", "", "", ""),
        "empty_rule_faster": (Kind.FASTER_THAN_IN, "empty", "rule", "", "maze"),
        "empty_rule_faster_aggregate": (Kind.FASTER_THAN_IN, "empty", "rule", "", "aggregate"),
        "maze_random_stuck_sooner": (Kind.STUCK_SOONER, "maze", "random", "rule", ""),
        "aggregate_random_stuck_sooner": (Kind.STUCK_SOONER, "aggregate", "random", "rule", ""),
    }
    assert all(c.measure is Measure.DISTANCE for c in CLAIMS)
    assert {c.key for c in claims_for(("rule", "random"))} == {
        "maze_rule_vs_random", "maze_random_stuck", "aggregate_rule_vs_random", "aggregate_random_stuck",
        "empty_rule_faster", "empty_rule_faster_aggregate", "maze_random_stuck_sooner",
        "aggregate_random_stuck_sooner"}


def test_aggregate_rule_outperforms_neural_reads_rule_over_neural():
    claim = next(c for c in CLAIMS if c.key == "aggregate_rule_vs_neural")
    data = [{"_steps": {"aggregate": 100}, "aggregate": {
        "rule": {"distance": np.array([12.0, 13.0]), "stuck": np.zeros(2, bool)},
        "neural": {"distance": np.array([6.0, 7.0]), "stuck": np.zeros(2, bool)}}}] * 6
    f = evaluate(claim, data, range(6), resamples=999)
    assert f.effect.value == pytest.approx(12.5 / 6.5) and f.verdict == HOLDS


def test_further_learners_get_the_papers_network_tests_as_comparisons():
    controllers = ("rule", "random", "neural", "gradient", "evolved")
    chosen = claims_for(controllers)
    keys = [c.key for c in chosen]
    assert keys[: len(CLAIMS)] == [c.key for c in CLAIMS]
    for learner in ("gradient", "evolved"):
        assert {f"maze_{learner}_as_rule", f"maze_{learner}_never_stuck", f"maze_{learner}_vs_neural",
                f"aggregate_{learner}_as_rule", f"aggregate_{learner}_vs_neural",
                f"maze_{learner}_cells_as_rule"} <= set(keys)
    cells = next(c for c in chosen if c.key == "maze_evolved_cells_as_rule")
    assert (cells.kind, cells.a, cells.b, cells.measure) == (Kind.AS_FAR, "evolved", "rule", Measure.CELLS)
    assert {"maze_neural_cells_as_rule", "maze_neural_cells_vs_rule"} <= set(keys)  # the paper's network explores?
    groups = families(chosen)
    assert groups["the paper's claims"] == [c.key for c in CLAIMS]
    assert set(groups) == {"the paper's claims", "comparisons: neural", "comparisons: gradient", "comparisons: evolved"}
    for learner in ("neural", "gradient", "evolved"):  # each learner's comparisons are its own family
        assert groups[f"comparisons: {learner}"] == [c.key for c in chosen if c.key not in groups["the paper's claims"]
                                                      and c.a == learner]
