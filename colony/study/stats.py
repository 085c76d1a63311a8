"""Statistics of a claim over replicates: per-seed values, effect size with an interval, test, Holm adjustment, verdict.

The unit of replication is the seed: each seed has its own worlds, recording and trained
network, so seeds are independent while robots within a seed are not (they share a network
and a layout). Within a seed the controllers' robots pair up by their shared starting poses,
so a seed's comparison is one pair of numbers (A's and B's mean, say), paired across seeds.

* Effect size: a ratio A / B of means over the seeds (distance, cells, spread, speed, time to
  stuck) or a mean (a stuck fraction, a difference of stuck fractions, the smallest distance),
  with a ``1 - alpha`` interval computed from the seeds in closed form: a ratio's on the log
  scale (delta method, Student t with seeds - 1 degrees of freedom), a stuck fraction's on the
  logit scale (exact binomial bound when no robot or every robot is stuck), a difference's a
  paired t interval (their coverage is checked on simulated data in ``tests/colony/study/test_stats.py``).
* Test: flipping the sign of whole seeds' differences (:func:`sign_flip_test`), exact over all
  2**n patterns up to 16 seeds, else ``resamples`` random patterns (a p-value at that method's
  floor 1 / (resamples + 1) is reported as below it). A directional claim ("A travels farther")
  is tested two-sided against no difference; "performs as well as" is a one-sided
  non-inferiority test that A / B exceeds ``1 - margin``; "all move" is one-sided (distances
  cannot be negative). A universal claim ("never stuck") has no test: one stuck robot refutes it.
* Holm: the p-values of one family (the paper's claims; the comparisons of further learners)
  are adjusted by Holm's step-down method (:func:`holm`); the ``p_value`` of a finding is the
  adjusted one when ``adjust`` is on (the default), its ``p_raw`` the unadjusted one.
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
from colony.study.inference import (EXACT_LIMIT, PValue, count_extreme, flipped_means, fraction_interval, holm,
                                    mean_interval, ratio_interval, sign_flip_p, sign_flip_test, sign_patterns)
from colony.study.kinds import KINDS, Scale, SeedData, Verdict

__all__ = ["Verdict", "HOLDS", "NOT_SIGNIFICANT", "REVERSED", "REFUTED", "SeedData", "PValue", "EXACT_LIMIT",
           "sign_flip_test", "sign_flip_p", "ratio_interval", "mean_interval", "fraction_interval", "holm",
           "decide", "per_seed", "effect_of", "evaluate", "evaluate_all", "paired_values", "interval",
           "sign_patterns", "flipped_means", "count_extreme", "adjust"]

HOLDS, NOT_SIGNIFICANT, REVERSED, REFUTED = Verdict.HOLDS, Verdict.NOT_SIGNIFICANT, Verdict.REVERSED, Verdict.REFUTED


def decide(kind: Kind, p: float | None, ci: Sequence[float], null: float, alpha: float, *,
           counterexamples: int = 0) -> Verdict:
    """A claim's verdict from its (adjusted) p-value and interval, as its kind's rule says.

    ``null`` is the value the claim is tested against: 1 for a ratio, 0 for a difference,
    ``1 - margin`` for non-inferiority.
    """
    return KINDS[kind].decide(p, (ci[0], ci[1]), null, alpha, counterexamples=counterexamples)


def paired_values(claim: Claim, data: SeedData) -> tuple[float, float]:
    """(a, b): the two numbers the claim compares on one seed."""
    return KINDS[claim.kind].values(claim, data)


def per_seed(claim: Claim, seeds: Sequence[SeedData]) -> tuple[np.ndarray, np.ndarray]:
    """(a, b) per seed: (n,) arrays of the two numbers the claim compares on each seed."""
    pairs = [paired_values(claim, data) for data in seeds]
    return np.array([p[0] for p in pairs], np.float64), np.array([p[1] for p in pairs], np.float64)


def interval(scale: Scale, a: np.ndarray, b: np.ndarray, *, alpha: float, robots: int) -> np.ndarray:
    """The ``1 - alpha`` interval of an effect on ``scale`` over the last axis of ``a``, ``b``: (..., 2)."""
    if scale is Scale.RATIO:
        return ratio_interval(a, b, alpha)
    if scale is Scale.FRACTION:
        return fraction_interval(a, robots, alpha)
    return mean_interval(a - b, alpha)


def effect_of(kind: Kind, a: np.ndarray, b: np.ndarray, *, alpha: float, robots: int) -> tuple[float, list[float]]:
    """The effect size over seeds and its ``1 - alpha`` interval (see the module docstring)."""
    scale = KINDS[kind].scale
    if scale is Scale.RATIO:
        with np.errstate(divide="ignore", invalid="ignore"):
            value = float(np.mean(a) / np.mean(b)) if np.mean(b) != 0 else math.nan
    elif scale is Scale.FRACTION:
        value = float(np.mean(a))
    else:
        value = float(np.mean(a - b))
    return value, interval(scale, a, b, alpha=alpha, robots=robots).tolist()


def evaluate(claim: Claim, seeds: Sequence[SeedData], seed_ids: Sequence[int], *, margin: float = 0.25,
             alpha: float = 0.05, resamples: int = 9999, rng_seed: int = 0) -> Finding:
    """The statistics of one claim over replicates, unadjusted (:func:`evaluate_all` adjusts a family)."""
    a, b = per_seed(claim, seeds)
    kind = claim.kind
    rule = KINDS[kind]
    robots = len(seeds[0][claim.world][claim.a]["stuck"]) if seeds and claim.a else 1
    effect, ci = effect_of(kind, a, b, alpha=alpha, robots=robots)
    null = rule.null(margin)
    alternative = rule.alternative
    tested = None if alternative is None else sign_flip_test(rule.tested(a, b, margin), alternative, resamples,
                                                              rng_seed)
    passes = rule.passes(a, b, margin)
    counter = None
    if kind is Kind.NEVER_STUCK:
        stuck = [int(np.sum(data[claim.world][claim.a]["stuck"])) for data in seeds]
        counter = Counterexamples(robots=int(sum(stuck)), seeds=int(sum(s > 0 for s in stuck)))
    p = None if tested is None else tested.value
    return Finding(
        key=claim.key, claim=claim.text, kind=kind, measure=claim.measure, world=claim.world, a=claim.a, b=claim.b,
        mean_a=float(a.mean()), mean_b=float(b.mean()),
        effect=Effect(rule.effect_name.format(measure=claim.measure.label), effect, (ci[0], ci[1]), null, 1 - alpha),
        p_value=p, p_raw=p, p_exact=None if tested is None else tested.exact,
        p_floor=None if tested is None else tested.floor, adjustment="none",
        test=rule.test_name.format(low=1.0 - margin, margin=margin),
        pass_rate=float(np.mean(passes)) if len(passes) else math.nan, passes=int(np.sum(passes)), seeds=len(a),
        verdict=rule.decide(p, (ci[0], ci[1]), null, alpha, counterexamples=0 if counter is None else counter.robots),
        per_seed=tuple(SeedPair(int(s), float(x), float(y), bool(ok)) for s, x, y, ok in zip(seed_ids, a, b, passes)),
        counterexamples=counter,
        below_b=bool(ci[1] < 1.0) if kind is Kind.AS_FAR else None,  # significantly short of B, margin or not
        seeds_significant=_seeds_significant(claim, seeds, alpha) if kind is Kind.FARTHER else None,
    )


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


def adjust(findings: list[Finding], family: Sequence[int], *, alpha: float, name: str) -> None:
    """Holm-adjust the p-values of ``findings[i]`` for i in ``family`` (replaced in the list), deciding their verdicts again."""
    adjusted = holm([findings[i].p_raw for i in family])
    tested = sum(p is not None for p in adjusted)
    for i, p in zip(family, adjusted):
        f = findings[i]
        if p is None:
            continue
        findings[i] = dataclasses.replace(f, p_value=p, adjustment=f"holm over {tested} claims ({name})",
                                          verdict=decide(f.kind, p, f.effect.ci, f.effect.null, alpha))


def evaluate_all(claims: Sequence[Claim], seeds: Sequence[SeedData], seed_ids: Sequence[int], *,
                 margin: float, alpha: float, resamples: int, adjust_p: bool = True,
                 families: Mapping[str, Sequence[str]] | None = None) -> list[Finding]:
    """Every claim's statistics, Holm-adjusted per family (keys of claims) unless ``adjust_p`` is off.

    The k-th claim's random sign patterns (beyond :data:`EXACT_LIMIT` seeds) use seed k, so
    results repeat. ``families`` maps a family's name to its claims' keys; by default all
    claims are one family.
    """
    findings = [evaluate(c, seeds, seed_ids, margin=margin, alpha=alpha, resamples=resamples, rng_seed=k)
                for k, c in enumerate(claims)]
    if adjust_p:
        keys = [c.key for c in claims]
        for name, members in (families or {"all": keys}).items():
            family = [keys.index(k) for k in members if k in keys]
            adjust(findings, family, alpha=alpha, name=name)
    return findings
