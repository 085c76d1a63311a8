"""Statistics of a claim over replicates: per-seed values, effect size with an interval, test, Holm adjustment, verdict.

The unit of replication is the seed: each seed has its own worlds, recording and trained
network, so seeds are independent while robots within a seed are not (they share a network
and a layout). Within a seed the controllers' robots pair up by their shared starting poses,
so a seed's comparison is one pair of numbers (A's and B's mean, say), paired across seeds.

* Effect size: a ratio A / B of means over the seeds (distance, cells, spread, speed, time to
  stuck) or a mean (a difference of stuck fractions, the smallest distance).
* Test: flipping the sign of whole seeds' differences (:mod:`colony.study.inference`), exact
  over all 2**n patterns up to 16 seeds, else ``resamples`` random patterns (a p-value at that
  method's floor 1 / (resamples + 1) is reported as below it). A directional claim ("A travels
  farther") is tested two-sided against no difference; "performs as well as" is equivalence by
  two one-sided tests (TOST) that A / B lies within ``[1 - margin, 1 / (1 - margin)]``, with the
  two-sided test of no difference beside it (BELOW); "all move" is one-sided (distances cannot
  be negative). A universal claim ("never stuck") has no test: one stuck robot refutes it.
* Interval: the claim's own test inverted (:class:`~colony.study.inference.Inversion`) at the
  level that test applied (Holm's step, :func:`holm_levels`), so it excludes the null exactly
  when the adjusted p is below alpha: ``1 - level`` for a two-sided test, ``1 - 2 level`` (the
  one-sided bounds) for TOST and "all move". A claim without a test gets a closed-form interval
  (a stuck fraction's, on the logit scale), unadjusted. Coverage is checked on simulated data
  in ``tests/colony/study/test_stats.py``.
* Holm: the p-values of one family (the paper's claims, always all of them; each further
  learner's comparisons, or a family the config declares) are adjusted by Holm's step-down
  method (:func:`holm`); the ``p_value`` of a finding is the adjusted one when ``adjust`` is on
  (the default), its ``p_raw`` the unadjusted one, ``family`` and ``level`` say where and at what.
* Verdict (:func:`decide`): as each kind's rule says (:mod:`colony.study.kinds`, the one table of
  what a claim kind means).
* Pass rate: the fraction of seeds on which the claim holds by its own measure.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping, Sequence

import numpy as np
from scipy import stats

from colony.study.claims import Claim, Kind
from colony.study.finding import Counterexamples, Effect, Finding, SeedPair
from colony.study.inference import (EXACT_LIMIT, Inversion, PValue, count_extreme, flipped_means, fraction_interval,
                                    holm, holm_levels, invert, mean_interval, ratio_interval, sign_flip_p,
                                    sign_flip_test, sign_patterns)
from colony.study.kinds import KINDS, Scale, SeedData, Verdict

__all__ = ["Verdict", "HOLDS", "NOT_SIGNIFICANT", "REVERSED", "REFUTED", "SeedData", "PValue", "EXACT_LIMIT",
           "sign_flip_test", "sign_flip_p", "ratio_interval", "mean_interval", "fraction_interval", "holm",
           "decide", "per_seed", "effect_of", "evaluate", "evaluate_all", "paired_values", "interval",
           "sign_patterns", "flipped_means", "count_extreme", "holm_levels", "invert", "BELOW"]

HOLDS, NOT_SIGNIFICANT, REVERSED, REFUTED, BELOW = (Verdict.HOLDS, Verdict.NOT_SIGNIFICANT, Verdict.REVERSED,
                                                    Verdict.REFUTED, Verdict.BELOW)


def decide(kind: Kind, p: float | None, ci: Sequence[float], null: float, alpha: float, *,
           counterexamples: int = 0, upper: float | None = None, below: bool = False) -> Verdict:
    """A claim's verdict from its (adjusted) p-value and interval, as its kind's rule says.

    ``null`` is the value the claim is tested against: 1 for a ratio, 0 for a difference,
    ``1 - margin`` for equivalence (whose ``upper`` bound is ``1 / (1 - margin)``).
    """
    return KINDS[kind].decide(p, (ci[0], ci[1]), null, alpha, counterexamples=counterexamples, upper=upper,
                              below=below)


def paired_values(claim: Claim, data: SeedData) -> tuple[float, float]:
    """(a, b): the two numbers the claim compares on one seed."""
    return KINDS[claim.kind].values(claim, data)


def per_seed(claim: Claim, seeds: Sequence[SeedData]) -> tuple[np.ndarray, np.ndarray]:
    """(a, b) per seed: (n,) arrays of the two numbers the claim compares on each seed."""
    pairs = [paired_values(claim, data) for data in seeds]
    return np.array([p[0] for p in pairs], np.float64), np.array([p[1] for p in pairs], np.float64)


def interval(scale: Scale, a: np.ndarray, b: np.ndarray, *, alpha: float, robots: int) -> np.ndarray:
    """A closed-form ``1 - alpha`` interval of an effect on ``scale`` over the last axis of ``a``, ``b``: (..., 2).

    The interval of a claim without a test (a stuck fraction), and of one whose test cannot be
    inverted (a ratio with a mean that is not positive); a tested claim's interval is its test
    inverted (:meth:`colony.study.kinds.KindRule.interval`).
    """
    if scale is Scale.RATIO:
        return ratio_interval(a, b, alpha)
    if scale is Scale.FRACTION:
        return fraction_interval(a, robots, alpha)
    return mean_interval(a - b, alpha)


def _effect_value(kind: Kind, a: np.ndarray, b: np.ndarray) -> float:
    scale = KINDS[kind].scale
    if scale is Scale.RATIO:
        with np.errstate(divide="ignore", invalid="ignore"):
            return float(np.mean(a) / np.mean(b)) if np.mean(b) != 0 else math.nan
    if scale is Scale.FRACTION:
        return float(np.mean(a))
    return float(np.mean(a - b))


def effect_of(kind: Kind, a: np.ndarray, b: np.ndarray, *, alpha: float, robots: int, margin: float = 0.25,
              resamples: int = 9999, seed: int = 0) -> tuple[float, list[float]]:
    """The effect size over seeds and its interval at ``alpha``: the claim's test inverted, or the closed form."""
    rule = KINDS[kind]
    inversion = _inversion(kind, a, b, resamples, seed)
    if inversion is None:
        return _effect_value(kind, a, b), interval(rule.scale, a, b, alpha=alpha, robots=robots).tolist()
    return _effect_value(kind, a, b), list(rule.interval(inversion, alpha))


def _inversion(kind: Kind, a: np.ndarray, b: np.ndarray, resamples: int, seed: int) -> Inversion | None:
    rule = KINDS[kind]
    if rule.alternative is None:
        return None
    return invert(a, b, ratio=rule.ratio, resamples=resamples, seed=seed)


@dataclasses.dataclass(frozen=True, slots=True)
class _Raw:
    """One claim's per-seed values and unadjusted tests, before its family fixes the level."""

    claim: Claim
    a: np.ndarray
    b: np.ndarray
    seed_ids: tuple[int, ...]
    robots: int
    margin: float
    inversion: Inversion | None
    p: PValue | None
    p_below: PValue | None
    counter: Counterexamples | None
    significant_seeds: tuple[int, int] | None


def _raw(claim: Claim, seeds: Sequence[SeedData], seed_ids: Sequence[int], *, margin: float, alpha: float,
         resamples: int, rng_seed: int) -> _Raw:
    a, b = per_seed(claim, seeds)
    rule = KINDS[claim.kind]
    robots = len(seeds[0][claim.world][claim.a]["stuck"]) if seeds and claim.a else 1
    inversion = _inversion(claim.kind, a, b, resamples, rng_seed)
    p = p_below = None
    if inversion is not None:
        p = rule.test(inversion, margin)
        p_below = inversion.p_two_sided(1.0) if claim.kind is Kind.AS_FAR else None
    elif rule.alternative is not None:  # a test that cannot be inverted: its p alone, the interval closed-form
        p = sign_flip_test(rule.tested(a, b, rule.null(margin)), rule.alternative, resamples, rng_seed)
    counter = None
    if claim.kind is Kind.NEVER_STUCK:
        stuck = [int(np.sum(data[claim.world][claim.a]["stuck"])) for data in seeds]
        counter = Counterexamples(robots=int(sum(stuck)), seeds=int(sum(s > 0 for s in stuck)))
    return _Raw(claim, a, b, tuple(int(s) for s in seed_ids), robots, margin, inversion, p, p_below, counter,
                _seeds_significant(claim, seeds, alpha) if claim.kind is Kind.FARTHER else None)


def _finish(raw: _Raw, *, alpha: float, level: float, p: float | None, family: str, adjustment: str,
            below_level: float | None = None, p_below: float | None = None) -> Finding:
    """The finding at the ``level`` its family applied: the interval is the test inverted there."""
    claim, a, b = raw.claim, raw.a, raw.b
    kind = claim.kind
    rule = KINDS[kind]
    null, upper = rule.null(raw.margin), rule.upper(raw.margin)
    if raw.inversion is not None:
        lo, hi = rule.interval(raw.inversion, level)
        confidence = rule.confidence(level)
        how = ("the test inverted at the level it applied" + (" (Holm's step)" if family else "")
               + (": one-sided bounds" if rule.one_sided() else ""))
    else:
        closed = level if raw.p is not None else alpha
        lo, hi = interval(rule.scale, a, b, alpha=closed, robots=raw.robots).tolist()
        confidence = 1.0 - closed
        how = ("closed form, unadjusted (a claim without a test)" if raw.p is None
               else "closed form (the test cannot be inverted)")
    below = None
    if kind is Kind.AS_FAR:
        below = bool(raw.inversion is not None and below_level is not None
                     and raw.inversion.two_sided(below_level)[1] < 1.0)
    passes = rule.passes(a, b, raw.margin)
    return Finding(
        key=claim.key, claim=claim.text, kind=kind, measure=claim.measure, world=claim.world, a=claim.a, b=claim.b,
        mean_a=float(a.mean()), mean_b=float(b.mean()),
        effect=Effect(rule.effect_name.format(measure=claim.measure.label), _effect_value(kind, a, b),
                      (float(lo), float(hi)), null, confidence, upper, how),
        p_value=p, p_raw=None if raw.p is None else raw.p.value, p_exact=None if raw.p is None else raw.p.exact,
        p_floor=None if raw.p is None else raw.p.floor, adjustment=adjustment,
        test=rule.test_name.format(low=null, high=upper or 0.0, margin=raw.margin),
        pass_rate=float(np.mean(passes)) if len(passes) else math.nan, passes=int(np.sum(passes)), seeds=len(a),
        verdict=rule.decide(p, (lo, hi), null, alpha, counterexamples=0 if raw.counter is None else raw.counter.robots,
                            upper=upper, below=bool(below)),
        per_seed=tuple(SeedPair(s, float(x), float(y), bool(ok)) for s, x, y, ok in zip(raw.seed_ids, a, b, passes)),
        counterexamples=raw.counter, below_b=below, seeds_significant=raw.significant_seeds,
        family=family, level=level if raw.p is not None else None,
        margin=raw.margin if kind is Kind.AS_FAR else None,
        p_below=p_below if kind is Kind.AS_FAR else None,
        p_below_raw=None if raw.p_below is None else raw.p_below.value,
    )


def evaluate(claim: Claim, seeds: Sequence[SeedData], seed_ids: Sequence[int], *, margin: float = 0.25,
             alpha: float = 0.05, resamples: int = 9999, rng_seed: int = 0) -> Finding:
    """The statistics of one claim over replicates, unadjusted: its test at ``alpha`` (:func:`evaluate_all` adjusts a family)."""
    raw = _raw(claim, seeds, seed_ids, margin=margin, alpha=alpha, resamples=resamples, rng_seed=rng_seed)
    return _finish(raw, alpha=alpha, level=alpha, p=None if raw.p is None else raw.p.value, family="",
                   adjustment="none", below_level=alpha,
                   p_below=None if raw.p_below is None else raw.p_below.value)


def _seeds_significant(claim: Claim, seeds: Sequence[SeedData], alpha: float) -> tuple[int, int]:
    """On how many seeds a robot-paired Wilcoxon test is significant for, and against, the claim."""
    forward = backward = 0
    measure = claim.measure.value
    for data in seeds:
        d = data[claim.world][claim.a][measure] - data[claim.world][claim.b][measure]
        if len(d) < 2 or not np.any(d):
            continue
        forward += stats.wilcoxon(d, alternative="greater").pvalue < alpha
        backward += stats.wilcoxon(d, alternative="less").pvalue < alpha
    return int(forward), int(backward)


def _value(p: PValue | None) -> float | None:
    return None if p is None else p.value


def _family(raws: Sequence[_Raw], members: Sequence[int], *, alpha: float, name: str, absent: int) -> dict[int, Finding]:
    """Holm over one family: ``absent`` more members not tested here count as p = 1 (the family stays the study's)."""
    ps: list[float | None] = [_value(raws[i].p) for i in members] + [1.0] * absent
    adjusted, levels = holm(ps), holm_levels(ps, alpha)
    tested = sum(p is not None for p in ps)
    text = f"holm over {tested} claims ({name})" + (f", {absent} of them not run here counted as p = 1" if absent
                                                    else "")
    out = {}
    for j, i in enumerate(members):
        raw = raws[i]
        below_p = below_level = None
        if raw.p_below is not None:  # the two-sided test of no difference, in the claim's place in its family
            swapped = list(ps)
            swapped[j] = raw.p_below.value
            below_p, below_level = holm(swapped)[j], holm_levels(swapped, alpha)[j]
        level = levels[j]
        out[i] = _finish(raw, alpha=alpha, level=alpha if level is None else level, p=adjusted[j],
                         family=name, adjustment=text if raw.p is not None else "none",
                         below_level=below_level, p_below=below_p)
    return out


def evaluate_all(claims: Sequence[Claim], seeds: Sequence[SeedData], seed_ids: Sequence[int], *,
                 margin: float, alpha: float, resamples: int, adjust_p: bool = True,
                 families: Mapping[str, Sequence[str]] | None = None, absent: Mapping[str, int] | None = None,
                 margins: Mapping[str, float] | None = None) -> list[Finding]:
    """Every claim's statistics, Holm-adjusted per family (keys of claims) unless ``adjust_p`` is off.

    The k-th claim's random sign patterns (beyond :data:`EXACT_LIMIT` seeds) use seed k, so
    results repeat. ``families`` maps a family's name to its claims' keys (by default all
    claims are one family); a claim in none is unadjusted. ``absent`` counts a family's
    members this study cannot test (counted as p = 1). ``margins`` gives an equivalence claim
    its own margin (default ``margin``). Each interval is its test inverted at the level that
    applied: Holm's step (:func:`holm_levels`), or alpha unadjusted.
    """
    margins = margins or {}
    raws = [_raw(c, seeds, seed_ids, margin=margins.get(c.key, margin), alpha=alpha, resamples=resamples,
                 rng_seed=k) for k, c in enumerate(claims)]
    findings: dict[int, Finding] = {}
    keys = [c.key for c in claims]
    if adjust_p:
        for name, members in (families or {"all": keys}).items():
            index = [keys.index(k) for k in members if k in keys]
            if index:
                findings.update(_family(raws, index, alpha=alpha, name=name, absent=(absent or {}).get(name, 0)))
    for i, raw in enumerate(raws):
        if i not in findings:
            findings[i] = _finish(raw, alpha=alpha, level=alpha, p=None if raw.p is None else raw.p.value, family="",
                                  adjustment="none", below_level=alpha,
                                  p_below=None if raw.p_below is None else raw.p_below.value)
    return [findings[i] for i in range(len(raws))]
