"""Claim statistics against cases computed by hand."""

import numpy as np
import pytest

from colony.study.claims import CLAIMS, Claim, Kind, claims_for
from colony.study.stats import HOLDS, NOT_SIGNIFICANT, REVERSED, evaluate, sign_flip_p

FARTHER = Claim("x", "A farther than B", Kind.FARTHER, "maze", "a", "b")


def seeds_of(a_dist, b_dist, *, stuck_a=None, world="maze"):
    """SeedData for two controllers: one list of per-robot distances per seed each."""
    out = []
    for k, (da, db) in enumerate(zip(a_dist, b_dist)):
        da, db = np.asarray(da, float), np.asarray(db, float)
        sa = np.zeros(len(da), bool) if stuck_a is None else np.asarray(stuck_a[k], bool)
        out.append({"_steps": {world: 100}, world: {"a": {"distance": da, "stuck": sa},
                                                      "b": {"distance": db, "stuck": np.zeros(len(db), bool)}}})
    return out


def test_sign_flip_p_by_hand():
    # 3 positive differences: of the 8 sign patterns only all-plus and all-minus reach |mean| >= 2.
    assert sign_flip_p(np.array([1.0, 2.0, 3.0]), "two-sided", 999, 0) == pytest.approx(2 / 8)
    assert sign_flip_p(np.array([1.0, 2.0, 3.0]), "greater", 999, 0) == pytest.approx(1 / 8)
    # [1, -2, 3] (sum 2): of the 8 re-signings only 1-2+3, 1+2+3 and -1+2+3 sum to 2 or more -> 3 of 8.
    assert sign_flip_p(np.array([1.0, -2.0, 3.0]), "greater", 999, 0) == pytest.approx(3 / 8)
    assert sign_flip_p(np.zeros(5), "two-sided", 999, 0) == 1.0


def test_a_consistent_difference_over_six_seeds_holds():
    a = [[12, 10, 11]] * 6
    b = [[6, 5, 4]] * 6
    f = evaluate(FARTHER, seeds_of(a, b), range(6), resamples=999)
    assert f["effect"]["value"] == pytest.approx(11 / 5)
    assert f["effect"]["ci"] == pytest.approx([11 / 5, 11 / 5])  # every resample of identical seeds
    assert f["p_value"] == pytest.approx(2 / 64)
    assert f["verdict"] == HOLDS and f["passes"] == 6 and f["pass_rate"] == 1.0
    assert f["statistic"] == {"a": 11.0, "b": 5.0}
    assert f["seeds_significant"] == {"for": 0, "against": 0}  # 3 robots: no per-seed Wilcoxon can reach 0.05
    reverse = evaluate(FARTHER, seeds_of(b, a), range(6), resamples=999)
    assert reverse["verdict"] == REVERSED and reverse["passes"] == 0


def test_five_seeds_cannot_reach_significance_with_a_sign_flip_test():
    f = evaluate(FARTHER, seeds_of([[3.0]] * 5, [[1.0]] * 5), range(5), resamples=999)
    assert f["p_value"] == pytest.approx(2 / 32) and f["verdict"] == NOT_SIGNIFICANT


def test_mixed_directions_are_not_significant_and_pass_rate_counts_seeds():
    a = [[10.0], [10.0], [10.0], [4.0], [4.0], [4.0]]
    b = [[5.0]] * 6
    f = evaluate(FARTHER, seeds_of(a, b), range(6), resamples=999)
    assert f["verdict"] == NOT_SIGNIFICANT and f["passes"] == 3 and f["pass_rate"] == 0.5
    lo, hi = f["effect"]["ci"]
    assert 0.8 <= lo <= 1.0 < hi <= 2.0


def test_equivalence_needs_the_interval_inside_the_margin():
    claim = Claim("eq", "A as far as B", Kind.AS_FAR, "maze", "a", "b")
    near = evaluate(claim, seeds_of([[96.0], [104.0]] * 4, [[100.0]] * 8), range(8), margin=0.25, resamples=999)
    assert near["verdict"] == HOLDS and near["p_value"] == pytest.approx(1 / 256)
    far = evaluate(claim, seeds_of([[50.0]] * 8, [[100.0]] * 8), range(8), margin=0.25, resamples=999)
    assert far["verdict"] == REVERSED and far["effect"]["value"] == pytest.approx(0.5) and far["passes"] == 0


def test_never_stuck_holds_only_without_a_stuck_robot():
    claim = Claim("ns", "A never stuck", Kind.NEVER_STUCK, "maze", "a")
    d = [[1.0, 1.0]] * 6
    clean = evaluate(claim, seeds_of(d, d), range(6), resamples=999)
    assert clean["verdict"] == HOLDS and clean["effect"]["value"] == 0.0
    one = evaluate(claim, seeds_of(d, d, stuck_a=[[1, 0]] + [[0, 0]] * 5), range(6), resamples=999)
    assert one["verdict"] == NOT_SIGNIFICANT and one["effect"]["value"] == pytest.approx(0.5 / 6)
    always = evaluate(claim, seeds_of(d, d, stuck_a=[[1, 0]] * 6), range(6), resamples=999)
    assert always["verdict"] == REVERSED and always["p_value"] == pytest.approx(1 / 64)


def test_spread_compares_standard_deviations_per_seed():
    claim = Claim("sp", "A varies more", Kind.MORE_SPREAD, "maze", "a", "b")
    f = evaluate(claim, seeds_of([[0.0, 4.0]] * 6, [[1.0, 3.0]] * 6), range(6), resamples=999)
    assert f["effect"]["value"] == pytest.approx(2.0) and f["verdict"] == HOLDS


def test_the_papers_claims_cover_section_vi():
    keys = {c.key for c in CLAIMS}
    assert {"maze_neural_spread", "maze_neural_never_stuck", "aggregate_rule_vs_neural",
            "empty_rule_faster", "maze_neural_as_rule"} <= keys
    assert all(c.world in ("maze", "aggregate", "empty") for c in CLAIMS)
    assert {c.key for c in claims_for(("rule", "random"))} == {
        "maze_rule_vs_random", "maze_random_stuck", "aggregate_rule_vs_random", "aggregate_random_stuck",
        "empty_rule_faster"}


def test_further_learners_get_the_papers_network_tests_as_comparisons():
    controllers = ("rule", "random", "neural", "gradient", "evolved")
    keys = [c.key for c in claims_for(controllers)]
    assert keys[: len(CLAIMS)] == [c.key for c in CLAIMS]
    for learner in ("gradient", "evolved"):
        assert {f"maze_{learner}_as_rule", f"maze_{learner}_never_stuck", f"maze_{learner}_vs_neural",
                f"aggregate_{learner}_as_rule", f"aggregate_{learner}_vs_neural"} <= set(keys)
    as_rule = next(c for c in claims_for(controllers) if c.key == "maze_evolved_as_rule")
    assert (as_rule.kind, as_rule.a, as_rule.b, as_rule.world) == (Kind.AS_FAR, "evolved", "rule", "maze")
    # Without the paper's network, a learner is compared with rule only.
    assert {c.key for c in claims_for(("rule", "gradient"))} == {
        "empty_rule_faster", "maze_gradient_as_rule", "aggregate_gradient_as_rule", "maze_gradient_never_stuck",
        "maze_gradient_vs_rule", "aggregate_gradient_vs_rule"}
