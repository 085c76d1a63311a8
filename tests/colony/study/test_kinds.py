"""Claim kinds as data: every kind has one rule, and the power estimate counts "holds" as the verdict does."""

import numpy as np
import pytest

from colony.study import power
from colony.study.claims import Kind
from colony.study.kinds import KINDS, Verdict
from colony.study.stats import effect_of, sign_flip_test


def test_every_claim_kind_has_one_rule():
    assert set(KINDS) == set(Kind)


@pytest.mark.parametrize("kind", list(Kind))
@pytest.mark.parametrize("shift", [-0.5, 0.0, 0.5])
def test_a_resampled_study_holds_for_the_power_estimate_exactly_when_its_verdict_would_be_holds(kind, shift):
    rule = KINDS[kind]
    rng = np.random.default_rng(7)
    a, b = rng.uniform(0.5, 1.5, 10) + shift, rng.uniform(0.5, 1.5, 10)
    if rule.alternative is None:  # a universal claim has no test, so no power
        with pytest.raises(ValueError):
            power.power_at(kind, a, b, 10, margin=0.25, level=0.05, alpha=0.05, robots=10, rng=rng)
        return
    a = np.clip(a, 0.01, None)
    for draw in range(5):
        got = power.power_at(kind, a, b, 10, margin=0.25, level=0.05, alpha=0.05, robots=10, simulations=1,
                             rng=np.random.default_rng(draw))
        pick = np.random.default_rng(draw).integers(0, 10, size=(1, 10))[0]
        sa, sb = a[pick], b[pick]
        p = sign_flip_test(rule.tested(sa, sb, 0.25), rule.alternative, 9999, 0).value
        _, ci = effect_of(kind, sa, sb, alpha=0.05, robots=10)
        assert (got == 1.0) == (rule.decide(p, ci, rule.null(0.25), 0.05) is Verdict.HOLDS)
