"""Statistics of a claim over replicates: statistic, effect size with a bootstrap interval, test, verdict.

The unit of replication is the seed: each seed has its own worlds, recording and trained
network, so seeds are independent while robots within a seed are not (they share a network
and a layout). Within a seed the controllers' robots pair up by their shared starting poses,
so a seed's comparison is the mean of its robots' paired differences.

* Effect size: a ratio (A / B of mean distance, of spread, of speed) or a difference (of stuck
  fractions), computed over the seeds, with a ``1 - alpha`` percentile interval from
  :func:`scipy.stats.bootstrap` resampling whole seeds (paired: a seed's A and B stay together).
* Test: :func:`scipy.stats.permutation_test` of the per-seed differences, flipping the sign of
  whole seeds (exact when there are at most 2**16 sign patterns; otherwise ``resamples``
  random ones from a fixed seed). "As well as" is two one-sided tests against the margin.
* Pass rate: the fraction of seeds on which the claim holds by its own measure.
* Verdict: ``holds`` when the test is significant and the interval lies wholly on the claim's
  side; ``reversed`` when both say the opposite; ``not significant`` otherwise.
"""

from __future__ import annotations

import enum
import math
import warnings
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
from scipy import stats

from colony.study.claims import Claim, Kind

__all__ = ["Verdict", "HOLDS", "NOT_SIGNIFICANT", "REVERSED", "SeedData", "evaluate", "evaluate_all", "sign_flip_p"]


class Verdict(enum.StrEnum):
    """What the statistics say of a claim."""

    HOLDS = "holds"
    """Significant in the claimed direction."""
    NOT_SIGNIFICANT = "not significant"
    """Neither way at the study's alpha."""
    REVERSED = "reversed"
    """Significant against the claim."""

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
         Verdict.REVERSED: ("REVERSED", "#c0392b", "X")}


HOLDS, NOT_SIGNIFICANT, REVERSED = Verdict.HOLDS, Verdict.NOT_SIGNIFICANT, Verdict.REVERSED

SeedData = Mapping[str, Mapping[str, Mapping[str, np.ndarray]]]
"""One seed's results: ``{world: {controller: {"distance": (R*N,) cells, "stuck": (R*N,) bool}}}``,
robot k of every controller of a world started from the same pose; plus ``"steps"`` per world
under the key ``"_steps"``."""

_EXACT_LIMIT = 16


def sign_flip_p(d: np.ndarray, alternative: str, resamples: int, seed: int) -> float:
    """p-value of a mean of per-seed differences ``d`` against 0 by flipping the signs of whole seeds."""
    d = np.asarray(d, dtype=np.float64)
    if len(d) < 2 or not np.any(d):
        return 1.0
    n_resamples = np.inf if len(d) <= _EXACT_LIMIT else resamples
    result = stats.permutation_test(
        (d,), lambda x, axis: np.mean(x, axis=axis), permutation_type="samples", vectorized=True,
        alternative=alternative, n_resamples=n_resamples, rng=np.random.default_rng(seed),
    )
    return float(min(1.0, result.pvalue))


def _ratio(a: np.ndarray, b: np.ndarray, axis: int = -1) -> np.ndarray:
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.mean(a, axis=axis) / np.mean(b, axis=axis)


def _difference(a: np.ndarray, b: np.ndarray, axis: int = -1) -> np.ndarray:
    return np.mean(a, axis=axis) - np.mean(b, axis=axis)


def _interval(a: np.ndarray, b: np.ndarray, statistic, alpha: float, resamples: int, seed: int) -> list[float]:
    if len(a) < 2:
        return [math.nan, math.nan]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # degenerate (all-equal) resamples are expected, e.g. no robot stuck
        ci = stats.bootstrap(
            (a, b), statistic, paired=True, vectorized=True, method="percentile", confidence_level=1 - alpha,
            n_resamples=resamples, rng=np.random.default_rng(seed),
        ).confidence_interval
    return [float(ci.low), float(ci.high)]


def _per_seed(claim: Claim, seeds: Sequence[SeedData]) -> tuple[np.ndarray, np.ndarray]:
    """(a, b) per seed: the two numbers the claim compares on each seed."""
    a, b = [], []
    for data in seeds:
        world = data[claim.world]
        if claim.kind in (Kind.FARTHER, Kind.AS_FAR):
            a.append(world[claim.a]["distance"].mean())
            b.append(world[claim.b]["distance"].mean())
        elif claim.kind is Kind.MORE_SPREAD:
            a.append(world[claim.a]["distance"].std())
            b.append(world[claim.b]["distance"].std())
        elif claim.kind is Kind.NEVER_STUCK:
            a.append(world[claim.a]["stuck"].mean())
            b.append(0.0)
        elif claim.kind is Kind.MORE_STUCK:
            a.append(world[claim.a]["stuck"].mean())
            b.append(world[claim.b]["stuck"].mean())
        elif claim.kind is Kind.ALL_MOVE:
            a.append(min(cell["distance"].mean() for cell in world.values()))
            b.append(0.0)
        elif claim.kind is Kind.FASTER_THAN_IN:
            steps = data["_steps"]
            a.append(world[claim.a]["distance"].mean() / steps[claim.world])
            b.append(data[claim.other_world][claim.a]["distance"].mean() / steps[claim.other_world])
    return np.array(a, dtype=np.float64), np.array(b, dtype=np.float64)


_RATIO_KINDS = (Kind.FARTHER, Kind.AS_FAR, Kind.MORE_SPREAD, Kind.FASTER_THAN_IN)
_EFFECT_NAMES = {
    Kind.FARTHER: "ratio of mean distance A / B",
    Kind.AS_FAR: "ratio of mean distance A / B",
    Kind.MORE_SPREAD: "ratio of distance standard deviation A / B",
    Kind.NEVER_STUCK: "fraction of A's robots stuck",
    Kind.MORE_STUCK: "stuck fraction A - B",
    Kind.ALL_MOVE: "smallest mean distance of the controllers, cells",
    Kind.FASTER_THAN_IN: "ratio of distance per step, this world / other world",
}


def evaluate(claim: Claim, seeds: Sequence[SeedData], seed_ids: Sequence[int], *, margin: float = 0.25,
             alpha: float = 0.05, resamples: int = 9999, rng_seed: int = 0) -> dict[str, Any]:
    """The statistics and verdict of one claim over replicates (see the module docstring)."""
    a, b = _per_seed(claim, seeds)
    kind = claim.kind
    statistic = _ratio if kind in _RATIO_KINDS else _difference
    null = 1.0 if kind in _RATIO_KINDS else 0.0
    effect = float(statistic(a, b))
    ci = _interval(a, b, statistic, alpha, resamples, rng_seed)
    lo, hi = ci
    if kind is Kind.AS_FAR:
        low, high = 1.0 - margin, 1.0 + margin
        p = max(sign_flip_p(a - low * b, "greater", resamples, rng_seed),
                sign_flip_p(a - high * b, "less", resamples, rng_seed))
        p_out = min(sign_flip_p(a - low * b, "less", resamples, rng_seed),
                    sign_flip_p(a - high * b, "greater", resamples, rng_seed))
        holds = p < alpha and low <= lo and hi <= high
        against = p_out < alpha and (hi < low or lo > high)
        passes = np.abs(a / np.where(b == 0, np.nan, b) - 1.0) <= margin
        test = f"two one-sided sign-flip tests against {low:g} and {high:g} (equivalence)"
    elif kind is Kind.NEVER_STUCK:
        p = sign_flip_p(a, "greater", resamples, rng_seed)
        holds = not np.any(a)
        against = p < alpha and lo > 0
        passes = a == 0
        test = "sign-flip test that the stuck fraction exceeds 0 (p small: robots get stuck)"
    elif kind is Kind.ALL_MOVE:
        p = sign_flip_p(a, "greater", resamples, rng_seed)
        holds = p < alpha and lo > 0
        against = False
        passes = a > 0
        test = "one-sided sign-flip test of the smallest mean distance > 0"
    else:
        p = sign_flip_p(a - b, "two-sided", resamples, rng_seed)
        holds = p < alpha and lo > null
        against = p < alpha and hi < null
        passes = a > b
        test = "two-sided sign-flip test of the per-seed paired differences"
    verdict = HOLDS if holds else REVERSED if against else NOT_SIGNIFICANT
    out: dict[str, Any] = {
        "key": claim.key,
        "claim": claim.text,
        "kind": str(kind),
        "world": claim.world,
        "a": claim.a,
        "b": claim.b,
        "statistic": {"a": float(a.mean()), "b": float(b.mean())},
        "effect": {"name": _EFFECT_NAMES[kind], "value": effect, "ci": ci, "null": null,
                   "confidence": 1 - alpha},
        "p_value": p,
        "test": test,
        "pass_rate": float(np.mean(passes)),
        "passes": int(np.sum(passes)),
        "seeds": len(a),
        "verdict": verdict,
        "per_seed": [{"seed": int(s), "a": float(x), "b": float(y), "passes": bool(ok)}
                     for s, x, y, ok in zip(seed_ids, a, b, passes)],
    }
    if kind is Kind.FARTHER:
        out["seeds_significant"] = _seeds_significant(claim, seeds, alpha)
    return out


def _seeds_significant(claim: Claim, seeds: Sequence[SeedData], alpha: float) -> dict[str, int]:
    """On how many seeds a robot-paired Wilcoxon test is significant for, and against, the claim."""
    forward = backward = 0
    for data in seeds:
        d = data[claim.world][claim.a]["distance"] - data[claim.world][claim.b]["distance"]
        if len(d) < 2 or not np.any(d):
            continue
        forward += stats.wilcoxon(d, alternative="greater").pvalue < alpha
        backward += stats.wilcoxon(d, alternative="less").pvalue < alpha
    return {"for": int(forward), "against": int(backward)}


def evaluate_all(claims: Sequence[Claim], seeds: Sequence[SeedData], seed_ids: Sequence[int], *,
                 margin: float, alpha: float, resamples: int) -> list[dict[str, Any]]:
    """Every claim's statistics; the k-th claim's bootstrap and permutations use seed k, so results repeat."""
    return [evaluate(c, seeds, seed_ids, margin=margin, alpha=alpha, resamples=resamples, rng_seed=k)
            for k, c in enumerate(claims)]
