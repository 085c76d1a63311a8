"""How many seeds a claim needs: its power estimated by resampling the seeds run so far.

A claim that is "not significant" over 10 seeds may be false, or true but too small to show
at 10 seeds. This module tells the two apart as far as the seeds allow: it draws ``n`` seeds
with replacement from the observed ones (their (a, b) pairs together), runs the claim's own
test and interval on them (:mod:`colony.study.stats`), and counts how often the claim would
hold. That is its power at ``n`` seeds *if the observed seeds are the population*, i.e. if the
effect is the one observed: an estimate for planning a replication, not evidence for the claim
(a non-significant effect's power at the seeds run is below 50% by construction).

The level is ``alpha / m`` for a claim in a Holm family of ``m`` tests (Bonferroni's, which
Holm's never falls below), so the estimate errs low. Up to 12 seeds every sign pattern is
counted; beyond, the test's normal approximation (``z = sum d / sqrt(sum d**2)``) stands in for
it. 400 resampled studies per size give the power to about +- 0.025. A universal claim ("never stuck") has no power: one stuck robot refutes it.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from scipy import stats

from colony.study.claims import Kind
from colony.study.finding import Finding, Power
from colony.study.kinds import KINDS
from colony.study.stats import count_extreme, flipped_means, interval, sign_patterns

__all__ = ["TARGET", "GRID", "SIMULATIONS", "power_at", "estimate"]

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


def power_at(kind: Kind, a: np.ndarray, b: np.ndarray, n: int, *, margin: float, level: float, alpha: float,
             robots: int, simulations: int = SIMULATIONS, rng: np.random.Generator) -> float:
    """The fraction of ``simulations`` studies of ``n`` seeds, drawn from the observed (a, b) pairs, in which the claim holds.

    Holds as the kind's rule says (:meth:`colony.study.kinds.KindRule.claimed`), with p below
    ``level`` and the ``1 - alpha`` interval on the claim's side. A universal claim has no power.
    """
    rule = KINDS[kind]
    if rule.alternative is None:
        raise ValueError(f"a {kind} claim has no test, so no power")
    a, b = np.asarray(a, np.float64), np.asarray(b, np.float64)
    pick = rng.integers(0, len(a), size=(simulations, n))
    sa, sb = a[pick], b[pick]
    p = _p_values(rule.tested(sa, sb, margin), rule.alternative)
    ci = interval(rule.scale, sa, sb, alpha=alpha, robots=robots)
    return float(np.mean((p < level) & rule.claimed(ci[:, 0], ci[:, 1], rule.null(margin))))


def estimate(finding: Finding, *, margin: float, alpha: float, family_size: int, robots: int,
             grid: Sequence[int] = GRID, simulations: int = SIMULATIONS, seed: int = 0) -> Power | None:
    """A finding's power at its own seed count and over ``grid``, and the fewest seeds on the grid reaching :data:`TARGET`.

    None for a universal claim. ``seeds_needed`` is None when no seed count of the grid reaches
    the target (the observed effect is too small, or points against the claim).
    """
    kind = finding.kind
    if KINDS[kind].alternative is None or finding.seeds < 2:
        return None
    a = np.array([s.a for s in finding.per_seed])
    b = np.array([s.b for s in finding.per_seed])
    level = alpha / max(family_size, 1)
    rng = np.random.default_rng(seed)

    def at(n: int) -> float:
        return power_at(kind, a, b, n, margin=margin, level=level, alpha=alpha, robots=robots,
                        simulations=simulations, rng=rng)

    current = at(finding.seeds)
    curve: dict[int, float] = {}
    needed = None
    for n in grid:
        curve[n] = at(n)
        if curve[n] >= TARGET:
            needed = n
            break
    return Power(target=TARGET, level=level, seeds=finding.seeds, power=current,
                 curve={str(n): p for n, p in curve.items()}, seeds_needed=needed, largest_tried=max(grid),
                 method="resampled seeds (the observed effect taken as true)")
