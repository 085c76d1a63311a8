"""Power from resampled seeds: a large effect needs few seeds, none needs no number of them, the level is alpha / m."""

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
    kwargs = dict(margin=0.25, alpha=0.05, robots=1, rng=np.random.default_rng(1))
    # Six seeds: the smallest two-sided p is 2/64 = 0.031, below 0.05 but not below 0.05 / 2.
    assert power.power_at(Kind.FARTHER, a, b, 6, level=0.05, **kwargs) == 1.0
    assert power.power_at(Kind.FARTHER, a, b, 6, level=0.025, **kwargs) == 0.0
    assert power.power_at(Kind.FARTHER, a, b, 5, level=0.05, **kwargs) == 0.0  # 2/32 > 0.05


def test_the_estimate_uses_bonferronis_level_and_finds_the_seeds_needed():
    rng = np.random.default_rng(2)
    f = _finding(rng.normal(2.0, 0.05, 10), rng.normal(1.0, 0.05, 10))
    one = power.estimate(f, margin=0.25, alpha=0.05, family_size=1, robots=1)
    assert one.level == 0.05 and one.power == 1.0 and one.seeds_needed == 10
    many = power.estimate(f, margin=0.25, alpha=0.05, family_size=15, robots=1)
    assert many.level == pytest.approx(0.05 / 15)
    assert many.seeds_needed == 10  # 2/1024 < 0.0033: still enough at 10 seeds


def test_no_effect_reaches_no_power_and_a_small_one_needs_many_seeds():
    rng = np.random.default_rng(3)
    b = rng.normal(100.0, 5.0, 10)
    none = power.estimate(_finding(b + rng.normal(0.0, 5.0, 10) - 0.0, b), margin=0.25, alpha=0.05, family_size=1,
                          robots=1, simulations=200)
    assert none.power < 0.3 and none.seeds_needed is None and none.largest_tried == max(power.GRID)
    ratios = np.array([1.2, 0.9, 1.15, 0.95, 1.1, 0.92, 1.18, 0.96, 1.05, 0.99])  # mean 1.04, sd 0.11
    small = power.estimate(_finding(b * ratios, b), margin=0.25, alpha=0.05, family_size=1, robots=1,
                           simulations=200)
    assert small.power < 0.8 and small.seeds_needed is not None and small.seeds_needed > 10
    assert small.curve[str(small.seeds_needed)] >= power.TARGET


def test_a_universal_claim_has_no_power_estimate():
    claim = Claim("ns", "never stuck", Kind.NEVER_STUCK, "maze", "a")
    data = [{"_steps": {"maze": 100}, "maze": {"a": {"distance": np.ones(2), "stuck": np.array([True, False])}}}] * 5
    f = evaluate(claim, data, range(5), resamples=999)
    assert power.estimate(f, margin=0.25, alpha=0.05, family_size=1, robots=2) is None


def test_non_inferiority_power_counts_the_margin():
    rng = np.random.default_rng(5)
    b = rng.normal(100.0, 3.0, 10)
    a = b * rng.normal(0.95, 0.03, 10)  # 5% short: inside a 25% margin, outside a 2% one
    kwargs = dict(alpha=0.05, robots=1, rng=np.random.default_rng(6), level=0.05)
    assert power.power_at(Kind.AS_FAR, a, b, 10, margin=0.25, **kwargs) == 1.0
    assert power.power_at(Kind.AS_FAR, a, b, 10, margin=0.02, **kwargs) == 0.0
    # Every seed above the margin, so the test always passes, but one seed far above it widens the
    # interval below 0.75: only the resampled studies without that seed (0.9**10 = 35%) hold.
    lone = np.array([76.0] * 9 + [300.0])
    held = power.power_at(Kind.AS_FAR, lone, np.full(10, 100.0), 10, margin=0.25, **kwargs)
    assert 0.25 < held < 0.5
