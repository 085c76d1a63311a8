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
* Verdict (:func:`decide`): ``holds`` when p < alpha and the interval lies wholly on the claim's
  side of its null (1 - margin for non-inferiority); ``reversed`` when a directional claim's
  p < alpha and the interval lies wholly on the other side, or a non-inferiority claim's
  interval lies wholly below 1 - margin; ``refuted`` when a universal claim met a
  counterexample; ``not significant`` otherwise.
* Pass rate: the fraction of seeds on which the claim holds by its own measure.
"""

from __future__ import annotations

import enum
import math
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
from scipy import stats

from colony.study.claims import Claim, Kind
from colony.study.inference import (EXACT_LIMIT, PValue, count_extreme, flipped_means, fraction_interval, holm,
                                    mean_interval, ratio_interval, sign_flip_p, sign_flip_test, sign_patterns)

__all__ = ["Verdict", "HOLDS", "NOT_SIGNIFICANT", "REVERSED", "REFUTED", "SeedData", "PValue", "EXACT_LIMIT",
           "sign_flip_test", "sign_flip_p", "ratio_interval", "mean_interval", "fraction_interval", "holm",
           "decide", "per_seed", "effect_of", "evaluate", "evaluate_all", "paired_values", "RATIO_KINDS",
           "sign_patterns", "flipped_means", "count_extreme", "adjust"]


class Verdict(enum.StrEnum):
    """What the statistics say of a claim."""

    HOLDS = "holds"
    """Significant in the claimed direction."""
    NOT_SIGNIFICANT = "not significant"
    """Neither way at the study's alpha."""
    REVERSED = "reversed"
    """Significant against the claim."""
    REFUTED = "refuted"
    """A universal claim ("never") met a counterexample."""

    @property
    def short(self) -> str:
        """The verdict in a table cell."""
        return _LOOK[self][0]

    @property
    def colour(self) -> str:
        """The verdict's colour in figures."""
        return _LOOK[self][1]

    @property
    def marker(self) -> str:
        """The verdict's marker in figures."""
        return _LOOK[self][2]


_LOOK = {Verdict.HOLDS: ("holds", "#2a9d4b", "o"), Verdict.NOT_SIGNIFICANT: ("n.s.", "#888888", "s"),
         Verdict.REVERSED: ("REVERSED", "#c0392b", "X"), Verdict.REFUTED: ("REFUTED", "#7b241c", "P")}


HOLDS, NOT_SIGNIFICANT, REVERSED, REFUTED = Verdict.HOLDS, Verdict.NOT_SIGNIFICANT, Verdict.REVERSED, Verdict.REFUTED

SeedData = Mapping[str, Any]
"""One seed's results: ``{world: {controller: {measure: (R*N,) array}}}`` with the measures of
:class:`~colony.study.claims.Measure` plus ``"stuck"`` (bool, at the end) and ``"first_stuck"``
(step, -1 never); robot k of every controller of a world started from the same pose; and
``"_steps"``: test steps per world."""

RATIO_KINDS = (Kind.FARTHER, Kind.AS_FAR, Kind.MORE_SPREAD, Kind.FASTER_THAN_IN, Kind.STUCK_SOONER)


def decide(kind: Kind, p: float | None, ci: Sequence[float], null: float, alpha: float, *,
           counterexamples: int = 0) -> Verdict:
    """A claim's verdict from its (adjusted) p-value and interval; see the module docstring.

    ``null`` is the value the claim is tested against: 1 for a ratio, 0 for a difference,
    ``1 - margin`` for non-inferiority. A :attr:`Kind.STUCK_SOONER` claim asserts A / B < 1.
    """
    lo, hi = ci
    if kind is Kind.NEVER_STUCK:
        return REFUTED if counterexamples > 0 else HOLDS
    significant = p is not None and p < alpha
    if kind is Kind.AS_FAR:
        if significant and lo > null:
            return HOLDS
        return REVERSED if hi < null else NOT_SIGNIFICANT
    if kind is Kind.ALL_MOVE:
        return HOLDS if significant and lo > null else NOT_SIGNIFICANT
    above, below = lo > null, hi < null
    claimed, against = (below, above) if kind is Kind.STUCK_SOONER else (above, below)
    if significant and claimed:
        return HOLDS
    if significant and against:
        return REVERSED
    return NOT_SIGNIFICANT


def _time_to_stuck(cell: Mapping[str, np.ndarray], steps: int) -> float:
    """Mean steps before a robot first got stuck, a robot never stuck counting the whole run (restricted mean)."""
    first = np.asarray(cell["first_stuck"])
    return float(np.where(first >= 0, first, steps).mean())


def paired_values(claim: Claim, data: SeedData) -> tuple[float, float]:
    """(a, b): the two numbers the claim compares on one seed."""
    world = data[claim.world]
    measure = claim.measure.value
    kind = claim.kind
    if kind in (Kind.FARTHER, Kind.AS_FAR):
        return float(world[claim.a][measure].mean()), float(world[claim.b][measure].mean())
    if kind is Kind.MORE_SPREAD:
        return float(world[claim.a][measure].std()), float(world[claim.b][measure].std())
    if kind is Kind.NEVER_STUCK:
        return float(world[claim.a]["stuck"].mean()), 0.0
    if kind is Kind.MORE_STUCK:
        return float(world[claim.a]["stuck"].mean()), float(world[claim.b]["stuck"].mean())
    if kind is Kind.STUCK_SOONER:
        steps = data["_steps"][claim.world]
        return _time_to_stuck(world[claim.a], steps), _time_to_stuck(world[claim.b], steps)
    if kind is Kind.ALL_MOVE:
        return min(float(cell["distance"].mean()) for cell in world.values()), 0.0
    if kind is Kind.FASTER_THAN_IN:
        steps = data["_steps"]
        return (float(world[claim.a]["distance"].mean()) / steps[claim.world],
                float(data[claim.other_world][claim.a]["distance"].mean()) / steps[claim.other_world])
    raise ValueError(f"claim kind {kind!r} has no per-seed values")  # pragma: no cover


def per_seed(claim: Claim, seeds: Sequence[SeedData]) -> tuple[np.ndarray, np.ndarray]:
    """(a, b) per seed: (n,) arrays of the two numbers the claim compares on each seed."""
    pairs = [paired_values(claim, data) for data in seeds]
    return np.array([p[0] for p in pairs], np.float64), np.array([p[1] for p in pairs], np.float64)


_EFFECT_NAMES = {
    Kind.FARTHER: "ratio of mean {measure} A / B",
    Kind.AS_FAR: "ratio of mean {measure} A / B",
    Kind.MORE_SPREAD: "ratio of {measure} standard deviation A / B",
    Kind.NEVER_STUCK: "fraction of A's robots stuck",
    Kind.MORE_STUCK: "stuck fraction A - B",
    Kind.STUCK_SOONER: "ratio of mean steps before first stuck A / B",
    Kind.ALL_MOVE: "smallest mean distance of the controllers, cells",
    Kind.FASTER_THAN_IN: "ratio of distance per step, this world / other world",
}


def effect_of(kind: Kind, a: np.ndarray, b: np.ndarray, *, alpha: float, robots: int) -> tuple[float, list[float]]:
    """The effect size over seeds and its ``1 - alpha`` interval (see the module docstring)."""
    if kind in RATIO_KINDS:
        with np.errstate(divide="ignore", invalid="ignore"):
            value = float(np.mean(a) / np.mean(b)) if np.mean(b) != 0 else math.nan
        return value, ratio_interval(a, b, alpha).tolist()
    if kind is Kind.NEVER_STUCK:
        return float(np.mean(a)), fraction_interval(a, robots, alpha).tolist()
    return float(np.mean(a - b)), mean_interval(a - b, alpha).tolist()


def _test(kind: Kind, a: np.ndarray, b: np.ndarray, margin: float, resamples: int, seed: int) -> PValue | None:
    """The claim's sign-flip test (None for a universal claim); see the module docstring."""
    if kind is Kind.NEVER_STUCK:
        return None
    if kind is Kind.AS_FAR:
        return sign_flip_test(a - (1.0 - margin) * b, "greater", resamples, seed)
    if kind is Kind.ALL_MOVE:
        return sign_flip_test(a, "greater", resamples, seed)
    return sign_flip_test(a - b, "two-sided", resamples, seed)


def _null(kind: Kind, margin: float) -> float:
    if kind is Kind.AS_FAR:
        return 1.0 - margin
    return 1.0 if kind in RATIO_KINDS else 0.0


def _passes(kind: Kind, a: np.ndarray, b: np.ndarray, margin: float) -> np.ndarray:
    if kind is Kind.AS_FAR:
        return a >= (1.0 - margin) * b
    if kind is Kind.NEVER_STUCK:
        return a == 0
    if kind is Kind.ALL_MOVE:
        return a > 0
    if kind is Kind.STUCK_SOONER:
        return a < b
    return a > b


_TESTS = {
    Kind.AS_FAR: "one-sided sign-flip test that A / B exceeds {low:g} (non-inferiority, margin {margin:g})",
    Kind.NEVER_STUCK: "universal: refuted by any stuck robot",
    Kind.ALL_MOVE: "one-sided sign-flip test of the smallest mean distance > 0",
}


def evaluate(claim: Claim, seeds: Sequence[SeedData], seed_ids: Sequence[int], *, margin: float = 0.25,
             alpha: float = 0.05, resamples: int = 9999, rng_seed: int = 0) -> dict[str, Any]:
    """The statistics of one claim over replicates, unadjusted (:func:`evaluate_all` adjusts a family)."""
    a, b = per_seed(claim, seeds)
    kind = claim.kind
    robots = len(seeds[0][claim.world][claim.a]["stuck"]) if seeds and claim.a else 1
    effect, ci = effect_of(kind, a, b, alpha=alpha, robots=robots)
    null = _null(kind, margin)
    tested = _test(kind, a, b, margin, resamples, rng_seed)
    passes = _passes(kind, a, b, margin)
    counter = {"robots": 0, "seeds": 0}
    if kind is Kind.NEVER_STUCK:
        stuck = [int(np.sum(data[claim.world][claim.a]["stuck"])) for data in seeds]
        counter = {"robots": int(sum(stuck)), "seeds": int(sum(s > 0 for s in stuck))}
    p = None if tested is None else tested.value
    out: dict[str, Any] = {
        "key": claim.key,
        "claim": claim.text,
        "kind": str(kind),
        "measure": str(claim.measure),
        "world": claim.world,
        "a": claim.a,
        "b": claim.b,
        "statistic": {"a": float(a.mean()), "b": float(b.mean())},
        "effect": {"name": _EFFECT_NAMES[kind].format(measure=claim.measure.label), "value": effect, "ci": ci,
                   "null": null, "confidence": 1 - alpha},
        "p_value": p,
        "p_raw": p,
        "p_exact": None if tested is None else tested.exact,
        "p_floor": None if tested is None else tested.floor,
        "adjustment": "none",
        "test": _TESTS.get(kind, "two-sided sign-flip test of the per-seed paired differences").format(
            low=1.0 - margin, margin=margin),
        "pass_rate": float(np.mean(passes)) if len(passes) else math.nan,
        "passes": int(np.sum(passes)),
        "seeds": len(a),
        "verdict": decide(kind, p, ci, null, alpha, counterexamples=counter["robots"]),
        "per_seed": [{"seed": int(s), "a": float(x), "b": float(y), "passes": bool(ok)}
                     for s, x, y, ok in zip(seed_ids, a, b, passes)],
    }
    if kind is Kind.NEVER_STUCK:
        out["counterexamples"] = counter
    if kind is Kind.AS_FAR:
        out["below_b"] = bool(ci[1] < 1.0)  # significantly short of B, whether or not within the margin
    if kind is Kind.FARTHER:
        out["seeds_significant"] = _seeds_significant(claim, seeds, alpha)
    return out


def _seeds_significant(claim: Claim, seeds: Sequence[SeedData], alpha: float) -> dict[str, int]:
    """On how many seeds a robot-paired Wilcoxon test is significant for, and against, the claim."""
    forward = backward = 0
    measure = claim.measure.value
    for data in seeds:
        d = data[claim.world][claim.a][measure] - data[claim.world][claim.b][measure]
        if len(d) < 2 or not np.any(d):
            continue
        forward += stats.wilcoxon(d, alternative="greater").pvalue < alpha
        backward += stats.wilcoxon(d, alternative="less").pvalue < alpha
    return {"for": int(forward), "against": int(backward)}


def adjust(findings: list[dict[str, Any]], family: Sequence[int], *, alpha: float, name: str) -> None:
    """Holm-adjust the p-values of ``findings[i]`` for i in ``family`` in place, and decide their verdicts again."""
    adjusted = holm([findings[i]["p_raw"] for i in family])
    tested = sum(p is not None for p in adjusted)
    for i, p in zip(family, adjusted):
        f = findings[i]
        if p is None:
            continue
        f["p_value"] = p
        f["adjustment"] = f"holm over {tested} claims ({name})"
        f["verdict"] = decide(Kind(f["kind"]), p, f["effect"]["ci"], f["effect"]["null"], alpha)


def evaluate_all(claims: Sequence[Claim], seeds: Sequence[SeedData], seed_ids: Sequence[int], *,
                 margin: float, alpha: float, resamples: int, adjust_p: bool = True,
                 families: Mapping[str, Sequence[str]] | None = None) -> list[dict[str, Any]]:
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
