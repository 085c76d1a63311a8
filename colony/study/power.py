"""How many seeds a claim needs: its power estimated by resampling the seeds run so far.

A claim that is "not significant" over 10 seeds may be false, or true but too small to show
at 10 seeds. This module tells the two apart as far as the seeds allow: it draws ``n`` seeds
with replacement from the observed ones (their (a, b) pairs together), runs the claim's own
test and interval on them (:mod:`colony.study.stats`), and counts how often the claim would
hold. That is its power at ``n`` seeds *if the observed seeds are the population*, i.e. if the
effect is the one observed: an estimate for planning a replication, not evidence for the claim
(a non-significant effect's power at the seeds run is below 50% by construction).

The level is the one the claim's test applied: Holm's step for it in its family
(:func:`colony.study.inference.holm_levels`; alpha unadjusted), as the finding records it, so a
resampled study "holds" exactly as its verdict would at that level (the interval being the test
inverted, the test alone decides). Beside the power at the observed effect, the power at a
stated difference (``power_difference``): the seeds rescaled so that the ratio is ``1 + d`` in
the claim's direction (``1 - d`` for equivalence: a shortfall of that size), or shifted so that
the difference is ``d``; "seeds needed" is given for both. Up to 12 seeds every sign pattern is
counted; beyond, the test's normal approximation (``z = sum d / sqrt(sum d**2)``) stands in for
it. 400 resampled studies per size give the power to about +- 0.025. A universal claim ("never
stuck") has no power: one stuck robot refutes it.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
from scipy import stats

from colony.study.claims import Kind
from colony.study.finding import Finding, Power
from colony.study.kinds import KINDS, Rule
from colony.study.stats import count_extreme, flipped_means, sign_patterns

__all__ = ["TARGET", "GRID", "SIMULATIONS", "power_at", "at_difference", "estimate"]

TARGET = 0.8
"""The power a claim should have: 80%."""
GRID = (5, 10, 15, 20, 30, 40, 60, 80, 120, 160, 240, 320)
"""Seed counts at which the power is estimated."""
SIMULATIONS = 400
"""Resampled studies per seed count."""
_EXACT = 12


def _p_values(d: np.ndarray, alternative: str) -> np.ndarray:
    """(S,) sign-flip p-values of each row of ``d`` (S, n): exact up to 12 seeds, else the normal approximation."""
    n = d.shape[1]
    scale = np.abs(d).max(axis=1, keepdims=True)
    scaled = np.divide(d, scale, out=np.zeros_like(d), where=scale > 0)
    if n <= _EXACT:
        observed = scaled.mean(axis=1, keepdims=True)
        signs = sign_patterns(n)
        p = count_extreme(observed, flipped_means(scaled, signs), alternative) / len(signs)
    else:
        # Under sign flips sum(d) has mean 0 and variance sum(d**2): z = sum d / sqrt(sum d**2).
        with np.errstate(divide="ignore", invalid="ignore"):
            z = scaled.sum(axis=1) / np.sqrt((scaled**2).sum(axis=1))
        tail = {"greater": stats.norm.sf(z), "less": stats.norm.cdf(z), "two-sided": 2 * stats.norm.sf(np.abs(z))}
        p = tail[alternative]
    return np.where(scale[:, 0] > 0, np.minimum(p, 1.0), 1.0)


def _holds(kind: Kind, sa: np.ndarray, sb: np.ndarray, margin: float, level: float) -> np.ndarray:
    """(S,) whether each resampled study's test rejects at ``level`` on the claim's side (its verdict "holds")."""
    rule = KINDS[kind]
    if rule.rule is Rule.EQUIVALENT:
        upper = rule.upper(margin) or 0.0
        return ((_p_values(rule.tested(sa, sb, rule.null(margin)), "greater") < level)
                & (_p_values(rule.tested(sa, sb, upper), "less") < level))
    d = rule.tested(sa, sb, rule.null(margin))
    if rule.rule is Rule.POSITIVE:
        return _p_values(d, "greater") < level
    return _p_values(d, "less" if rule.rule is Rule.BELOW else "greater") < level / 2.0  # two-sided, one side


def power_at(kind: Kind, a: np.ndarray, b: np.ndarray, n: int, *, margin: float, level: float,
             simulations: int = SIMULATIONS, rng: np.random.Generator) -> float:
    """The fraction of ``simulations`` studies of ``n`` seeds, drawn from the observed (a, b) pairs, in which the claim holds.

    Holds as its verdict would: its test rejects at ``level`` (the level that applied to it) on
    the claim's side. A universal claim has no power.
    """
    rule = KINDS[kind]
    if rule.alternative is None:
        raise ValueError(f"a {kind} claim has no test, so no power")
    a, b = np.asarray(a, np.float64), np.asarray(b, np.float64)
    pick = rng.integers(0, len(a), size=(simulations, n))
    return float(np.mean(_holds(kind, a[pick], b[pick], margin, level)))


def at_difference(kind: Kind, a: np.ndarray, b: np.ndarray, difference: float) -> np.ndarray | None:
    """``a`` rescaled (a ratio) or shifted (a difference) so the effect is the stated ``difference`` in the claim's direction.

    Ratio: ``1 + d`` (above), ``1 / (1 + d)`` (below), ``1 - d`` (equivalence). None for "all
    move" (no difference to state) or an observed ratio that is not positive.
    """
    rule = KINDS[kind]
    a, b = np.asarray(a, np.float64), np.asarray(b, np.float64)
    if rule.rule in (Rule.POSITIVE, Rule.UNIVERSAL):
        return None
    if rule.ratio:
        observed = a.mean() / b.mean() if b.mean() > 0 else math.nan
        if not observed > 0:
            return None
        target = {Rule.ABOVE: 1.0 + difference, Rule.BELOW: 1.0 / (1.0 + difference)}.get(rule.rule, 1.0 - difference)
        return a * (target / observed)
    sign = -1.0 if rule.rule is Rule.BELOW else 1.0
    return a - (a - b).mean() + sign * difference


def estimate(finding: Finding, *, margin: float, alpha: float, difference: float | None = None,
             grid: Sequence[int] = GRID, simulations: int = SIMULATIONS, seed: int = 0) -> Power | None:
    """A finding's power at its own seed count and over ``grid`` at the level its test applied, and the fewest seeds reaching :data:`TARGET`.

    The same at the stated ``difference`` when given. None for a universal claim.
    ``seeds_needed`` is None when no seed count of the grid reaches the target (the effect is
    too small, or points against the claim).
    """
    kind = finding.kind
    if KINDS[kind].alternative is None or finding.seeds < 2:
        return None
    a = np.array([s.a for s in finding.per_seed])
    b = np.array([s.b for s in finding.per_seed])
    level = alpha if finding.level is None else finding.level
    rng = np.random.default_rng(seed)

    def curve_of(values: np.ndarray) -> tuple[float, dict[str, float], int | None]:
        current = power_at(kind, values, b, finding.seeds, margin=margin, level=level, simulations=simulations,
                           rng=rng)
        curve: dict[str, float] = {}
        needed = None
        for n in grid:
            curve[str(n)] = power_at(kind, values, b, n, margin=margin, level=level, simulations=simulations, rng=rng)
            if curve[str(n)] >= TARGET:
                needed = n
                break
        return current, curve, needed

    current, curve, needed = curve_of(a)
    shifted = None if difference is None else at_difference(kind, a, b, difference)
    at_d = None if shifted is None else curve_of(shifted)
    where = (f"Holm's step in {finding.family!r}" if finding.family else "unadjusted")
    return Power(target=TARGET, level=level, seeds=finding.seeds, power=current, curve=curve, seeds_needed=needed,
                 largest_tried=max(grid),
                 method=(f"resampled seeds, the claim's test at the level it applied ({level:.3g}, {where}); at the "
                         "observed effect" + ("" if at_d is None else f" and at a stated difference of {difference:g}")),
                 difference=None if at_d is None else difference,
                 power_at_difference=None if at_d is None else at_d[0],
                 curve_at_difference=None if at_d is None else at_d[1],
                 seeds_needed_at_difference=None if at_d is None else at_d[2])
