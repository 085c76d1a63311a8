"""Claim kinds as data: every kind has one rule, and the power estimate counts "holds" as the verdict does."""

import numpy as np
import pytest

from colony.study import power
from colony.study.claims import Kind
from colony.study.kinds import KINDS, Verdict
from colony.study.inference import invert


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
            power.power_at(kind, a, b, 10, margin=0.25, level=0.05, rng=rng)
        return
    a = np.clip(a, 0.01, None)
    verdicts = set()
    for draw in range(12):
        for level in (0.05, 0.2):
            got = power.power_at(kind, a, b, 10, margin=0.25, level=level, simulations=1,
                                 rng=np.random.default_rng(draw))
            pick = np.random.default_rng(draw).integers(0, 10, size=(1, 10))[0]
            inversion = invert(a[pick], b[pick], ratio=rule.ratio, resamples=9999, seed=0)
            p = rule.test(inversion, 0.25).value
            ci = rule.interval(inversion, level)
            verdict = rule.decide(p, ci, rule.null(0.25), level, upper=rule.upper(0.25))
            verdicts.add(verdict)
            assert (got == 1.0) == (verdict is Verdict.HOLDS)
    if kind in (Kind.FARTHER, Kind.AS_FAR) and shift == 0.0:  # the check met both answers, not one alone
        assert Verdict.HOLDS in verdicts and len(verdicts) > 1
