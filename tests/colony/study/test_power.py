"""Power from resampled seeds: a large effect needs few seeds, none needs no number of them, the level is the one applied."""

import dataclasses

import numpy as np
import pytest

from colony.study import power
from colony.study.claims import Claim, Kind
from colony.study.stats import evaluate


def _finding(a, b, kind=Kind.FARTHER):
    claim = Claim("k", "A vs B", kind, "maze", "a", "b")
    data = [{"_steps": {"maze": 100}, "maze": {
        "a": {"distance": np.array([x]), "stuck": np.zeros(1, bool)},
        "b": {"distance": np.array([y]), "stuck": np.zeros(1, bool)}}} for x, y in zip(a, b)]
    return evaluate(claim, data, range(len(a)), resamples=999)


def test_a_consistent_effect_has_full_power_once_the_test_can_reach_alpha():
    rng = np.random.default_rng(0)
    a, b = rng.normal(2.0, 0.05, 10), rng.normal(1.0, 0.05, 10)
    kwargs = dict(margin=0.25, rng=np.random.default_rng(1))
    # Six seeds: the smallest two-sided p is 2/64 = 0.031, below 0.05 but not below 0.05 / 2.
    assert power.power_at(Kind.FARTHER, a, b, 6, level=0.05, **kwargs) == 1.0
    assert power.power_at(Kind.FARTHER, a, b, 6, level=0.025, **kwargs) == 0.0
    assert power.power_at(Kind.FARTHER, a, b, 5, level=0.05, **kwargs) == 0.0  # 2/32 > 0.05


def test_the_estimate_uses_the_level_its_holm_step_applied_and_finds_the_seeds_needed():
    rng = np.random.default_rng(2)
    f = _finding(rng.normal(2.0, 0.05, 10), rng.normal(1.0, 0.05, 10))
    one = power.estimate(f, margin=0.25, alpha=0.05)
    assert one.level == 0.05 and one.power == 1.0 and one.seeds_needed == 10 and one.seeds == 10
    assert one.target == power.TARGET and one.difference is None and one.curve_at_difference is None
    assert "unadjusted" in one.method and "0.05" in one.method
    stepped = power.estimate(dataclasses.replace(f, level=0.05 / 15, family="fam"), margin=0.25, alpha=0.05)
    assert stepped.level == pytest.approx(0.05 / 15) and "Holm's step in 'fam'" in stepped.method
    assert stepped.seeds_needed == 10  # 2/1024 < 0.0033: still enough at 10 seeds
    # Five seeds: the smallest two-sided p is 2/32 = 0.0625, so no level reaches it there.
    assert power.estimate(dataclasses.replace(f, level=0.2), margin=0.25, alpha=0.05, grid=(5,)).curve["5"] == 1.0
    assert power.estimate(f, margin=0.25, alpha=0.05, grid=(5,)).curve["5"] == 0.0


def test_the_power_at_a_stated_difference_rescales_the_seeds_to_it():
    rng = np.random.default_rng(8)
    b = rng.normal(100.0, 5.0, 10)
    a = b * rng.normal(1.5, 0.02, 10)  # observed 1.5x, tight
    f = _finding(a, b)
    shifted = power.at_difference(Kind.FARTHER, a, b, 0.10)
    assert shifted.mean() / b.mean() == pytest.approx(1.10)
    assert power.at_difference(Kind.STUCK_SOONER, a, b, 0.10).mean() / b.mean() == pytest.approx(1 / 1.10)
    assert power.at_difference(Kind.AS_FAR, a, b, 0.10).mean() / b.mean() == pytest.approx(0.90)
    assert power.at_difference(Kind.MORE_STUCK, a, b, 0.10).mean() - b.mean() == pytest.approx(0.10)
    assert power.at_difference(Kind.ALL_MOVE, a, b, 0.10) is None
    wide = power.estimate(f, margin=0.25, alpha=0.05, difference=0.10, simulations=200)
    small = power.estimate(f, margin=0.25, alpha=0.05, difference=0.001, simulations=200)
    assert wide.power == 1.0 and wide.difference == 0.10 and wide.power_at_difference > small.power_at_difference
    assert small.seeds_needed_at_difference is None or small.seeds_needed_at_difference > wide.seeds_needed_at_difference
    assert "stated difference of 0.1" in wide.method
    assert wide.seeds_needed_at_difference in power.GRID
    assert wide.curve_at_difference[str(wide.seeds_needed_at_difference)] >= power.TARGET


def test_no_effect_reaches_no_power_and_a_small_one_needs_many_seeds():
    rng = np.random.default_rng(3)
    b = rng.normal(100.0, 5.0, 10)
    none = power.estimate(_finding(b + rng.normal(0.0, 5.0, 10) - 0.0, b), margin=0.25, alpha=0.05,
                          simulations=200)
    assert none.power < 0.3 and none.seeds_needed is None and none.largest_tried == max(power.GRID)
    ratios = np.array([1.2, 0.9, 1.15, 0.95, 1.1, 0.92, 1.18, 0.96, 1.05, 0.99])  # mean 1.04, sd 0.11
    small = power.estimate(_finding(b * ratios, b), margin=0.25, alpha=0.05, simulations=200)
    assert small.power < 0.8 and small.seeds_needed is not None and small.seeds_needed > 10
    assert small.curve[str(small.seeds_needed)] >= power.TARGET


def test_a_universal_claim_has_no_power_estimate():
    claim = Claim("ns", "never stuck", Kind.NEVER_STUCK, "maze", "a")
    data = [{"_steps": {"maze": 100}, "maze": {"a": {"distance": np.ones(2), "stuck": np.array([True, False])}}}] * 5
    f = evaluate(claim, data, range(5), resamples=999)
    assert power.estimate(f, margin=0.25, alpha=0.05) is None


def test_equivalence_power_counts_both_bounds_of_the_margin():
    rng = np.random.default_rng(5)
    b = rng.normal(100.0, 3.0, 10)
    a = b * rng.normal(0.95, 0.03, 10)  # 5% short: inside a 25% margin, outside a 2% one
    kwargs = dict(rng=np.random.default_rng(6), level=0.05)
    assert power.power_at(Kind.AS_FAR, a, b, 10, margin=0.25, **kwargs) == 1.0
    assert power.power_at(Kind.AS_FAR, a, b, 10, margin=0.02, **kwargs) == 0.0
    # 1.2x: above the lower bound 0.75 but not below the upper 1 / 0.75 = 1.33 at a 25% margin
    # only where the seeds allow; at 40% (upper 1.67) always; at 10% (upper 1.11) never.
    above = b * rng.normal(1.2, 0.03, 10)
    assert power.power_at(Kind.AS_FAR, above, b, 10, margin=0.40, **kwargs) == 1.0
    assert power.power_at(Kind.AS_FAR, above, b, 10, margin=0.10, **kwargs) == 0.0
    claim = Claim("k", "A as far as B", Kind.AS_FAR, "maze", "a", "b")
    data = [{"_steps": {"maze": 100}, "maze": {"a": {"distance": np.array([x]), "stuck": np.zeros(1, bool)},
                                               "b": {"distance": np.array([y]), "stuck": np.zeros(1, bool)}}}
            for x, y in zip(above, b)]
    f = evaluate(claim, data, range(10), resamples=999)
    assert power.estimate(f, margin=0.40, alpha=0.05, grid=(10,)).power == 1.0  # the estimate uses its margin
    assert power.estimate(f, margin=0.10, alpha=0.05, grid=(10,)).power == 0.0
