"""Inference over seeds, whatever a claim means: the sign-flip test and its inversion, closed-form intervals, Holm's adjustment.

The seed is the unit of replication (:mod:`colony.study.stats`); every function here takes
per-seed values along the last axis and knows nothing of claims.

:class:`Inversion` is the sign-flip test of an effect against every null value at once. A
pattern of signs flips a set F of seeds; for the null that the effect is theta, the flipped
mean is at least the observed one exactly when theta is at least the pattern's threshold
``t_F``: the mean of ``a - b`` over F for a difference, ``sum_F a / sum_F b`` for a ratio of
means (b > 0; the test of ``a - theta b``). So one sorted list of thresholds gives the p-value
at any null and the interval bound at any level, and "the interval excludes theta" and
"p < level" are the same comparison: they cannot disagree.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from scipy import stats

__all__ = ["EXACT_LIMIT", "PValue", "Inversion", "invert", "holm_levels", "sign_patterns", "flipped_means", "count_extreme", "sign_flip_test", "sign_flip_p",
           "ratio_interval", "mean_interval", "fraction_interval", "holm"]

EXACT_LIMIT = 16
"""Up to this many seeds the sign-flip test enumerates every sign pattern (2**16 = 65,536)."""


@dataclass(frozen=True, slots=True)
class PValue:
    """A sign-flip test's p-value and how it was reached.

    Attributes:
        value: the p-value; at the Monte Carlo floor, ``1 / (resamples + 1)``.
        exact: every sign pattern was counted.
        floor: Monte Carlo, and no random pattern was as extreme as the data: the p-value is
            below ``value``, not equal to it.
        patterns: sign patterns counted (2**n when exact).
    """

    value: float
    exact: bool
    floor: bool
    patterns: int


@functools.lru_cache(maxsize=4)
def sign_patterns(n: int) -> np.ndarray:
    """(2**n, n) every pattern of signs +-1 (read-only, cached)."""
    bits = (np.arange(2**n, dtype=np.int64)[:, None] >> np.arange(n, dtype=np.int64)) & 1
    out = 1.0 - 2.0 * bits
    out.flags.writeable = False
    return out


def flipped_means(d: np.ndarray, signs: np.ndarray) -> np.ndarray:
    """(..., S) means of ``d`` (..., n) under each of the (S, n) sign patterns."""
    return d @ signs.T / d.shape[-1]


def count_extreme(observed: np.ndarray, means: np.ndarray, alternative: str) -> np.ndarray:
    """How many flipped means are at least as extreme as ``observed`` (..., 1), with a tolerance for ties."""
    tol = 1e-9 * np.maximum(np.abs(observed), 1e-300)
    if alternative == "greater":
        return (means >= observed - tol).sum(axis=-1)
    if alternative == "less":
        return (means <= observed + tol).sum(axis=-1)
    if alternative == "two-sided":
        return (np.abs(means) >= np.abs(observed) - tol).sum(axis=-1)
    raise ValueError(f"alternative {alternative!r}: allowed are 'greater', 'less', 'two-sided'")


def sign_flip_test(d: Sequence[float] | np.ndarray, alternative: str, resamples: int, seed: int) -> PValue:
    """p-value of the mean of per-seed differences ``d`` against 0 by flipping the signs of whole seeds.

    Exact (every one of the 2**n patterns) for n <= :data:`EXACT_LIMIT`; otherwise ``resamples``
    random patterns from ``seed``, p = (as extreme + 1) / (resamples + 1).
    """
    d = np.asarray(d, dtype=np.float64)
    if len(d) < 2 or not np.any(d):
        return PValue(1.0, True, False, 2 ** len(d))
    scale = float(np.abs(d).max())
    d = d / scale  # the test is scale-free; this keeps the tie tolerance meaningful
    observed = np.array([d.mean()])
    if len(d) <= EXACT_LIMIT:
        signs = sign_patterns(len(d))
        count = int(count_extreme(observed, flipped_means(d, signs), alternative))
        return PValue(min(1.0, count / len(signs)), True, False, len(signs))
    rng = np.random.default_rng(seed)
    signs = rng.choice((-1.0, 1.0), size=(resamples, len(d)))
    count = int(count_extreme(observed, flipped_means(d, signs), alternative))
    return PValue(min(1.0, (count + 1) / (resamples + 1)), False, count == 0, resamples)


def sign_flip_p(d: Sequence[float] | np.ndarray, alternative: str, resamples: int, seed: int) -> float:
    """:func:`sign_flip_test`'s p-value alone."""
    return sign_flip_test(d, alternative, resamples, seed).value


def _t(alpha: float, n: int) -> float:
    return float(stats.t.ppf(1.0 - alpha / 2.0, n - 1))


def ratio_interval(a: np.ndarray, b: np.ndarray, alpha: float) -> np.ndarray:
    """(..., 2) ``1 - alpha`` interval of mean(a) / mean(b) over the last axis (seeds, paired).

    On the log scale: ``log(mean a / mean b) +- t * se`` with the delta method's
    ``se**2 = (var a / mean a**2 + var b / mean b**2 - 2 cov / (mean a mean b)) / n``, then
    exponentiated, so the interval is as asymmetric as a ratio is. NaN for fewer than 2 seeds
    or a mean that is not positive.
    """
    a, b = np.asarray(a, np.float64), np.asarray(b, np.float64)
    n = a.shape[-1]
    out = np.full(a.shape[:-1] + (2,), np.nan)
    if n < 2:
        return out
    ma, mb = a.mean(axis=-1), b.mean(axis=-1)
    va, vb = a.var(axis=-1, ddof=1), b.var(axis=-1, ddof=1)
    cab = ((a - ma[..., None]) * (b - mb[..., None])).sum(axis=-1) / (n - 1)
    with np.errstate(divide="ignore", invalid="ignore"):
        variance = np.maximum(va / ma**2 + vb / mb**2 - 2.0 * cab / (ma * mb), 0.0) / n
        centre = np.log(ma / mb)
    half = _t(alpha, n) * np.sqrt(variance)
    good = (ma > 0) & (mb > 0)
    out[..., 0] = np.where(good, np.exp(centre - half), np.nan)
    out[..., 1] = np.where(good, np.exp(centre + half), np.nan)
    return out


def mean_interval(x: np.ndarray, alpha: float) -> np.ndarray:
    """(..., 2) ``1 - alpha`` Student t interval of the mean over the last axis (a paired difference, say)."""
    x = np.asarray(x, np.float64)
    n = x.shape[-1]
    out = np.full(x.shape[:-1] + (2,), np.nan)
    if n < 2:
        return out
    half = _t(alpha, n) * x.std(axis=-1, ddof=1) / math.sqrt(n)
    out[..., 0] = x.mean(axis=-1) - half
    out[..., 1] = x.mean(axis=-1) + half
    return out


def fraction_interval(x: np.ndarray, robots: int, alpha: float) -> np.ndarray:
    """(..., 2) ``1 - alpha`` interval of a mean fraction over seeds (last axis), each of ``robots`` robots.

    On the logit scale (delta method, Student t), so it stays in [0, 1] and reaches further on
    the side away from 0 or 1, as a skewed fraction does. When every seed's fraction is 0 (or
    1) the seeds tell nothing of their spread; the interval is then Clopper-Pearson's exact
    binomial one over all ``n * robots`` robots, ``[0, 1 - (alpha / 2) ** (1 / (n robots))]``.
    """
    x = np.asarray(x, np.float64)
    n = x.shape[-1]
    out = np.full(x.shape[:-1] + (2,), np.nan)
    if n < 2:
        return out
    m = x.mean(axis=-1)
    se = x.std(axis=-1, ddof=1) / math.sqrt(n)
    with np.errstate(divide="ignore", invalid="ignore"):
        centre = np.log(m / (1.0 - m))
        half = _t(alpha, n) * se / (m * (1.0 - m))
        low = 1.0 / (1.0 + np.exp(-(centre - half)))
        high = 1.0 / (1.0 + np.exp(-(centre + half)))
    bound = 1.0 - (alpha / 2.0) ** (1.0 / (n * robots))
    none, every = m <= 0.0, m >= 1.0
    out[..., 0] = np.select([none, every], [0.0, 1.0 - bound], low)
    out[..., 1] = np.select([none, every], [bound, 1.0], high)
    return out


def holm(p_values: Sequence[float | None]) -> list[float | None]:
    """Holm's step-down adjustment of a family of p-values (``None``: a claim without a test, left out).

    The k-th smallest of m p-values becomes ``max over j <= k of min(1, (m - j + 1) p_(j))``;
    rejecting where the adjusted p < alpha keeps the chance of any false rejection in the
    family at most alpha.
    """
    tested = [(p, i) for i, p in enumerate(p_values) if p is not None]
    m = len(tested)
    out: list[float | None] = [None] * len(p_values)
    running = 0.0
    for rank, (p, i) in enumerate(sorted(tested)):
        running = max(running, min(1.0, (m - rank) * p))
        out[i] = running
    return out


def _patterns(n: int, resamples: int, seed: int) -> tuple[np.ndarray, bool]:
    """The sign patterns the test counts: every one up to :data:`EXACT_LIMIT` seeds, else ``resamples`` drawn from ``seed``.

    The random ones are :func:`sign_flip_test`'s, drawn the same way.
    """
    if n <= EXACT_LIMIT:
        return sign_patterns(n), True
    return np.random.default_rng(seed).choice((-1.0, 1.0), size=(resamples, n)), False


@dataclass(frozen=True, slots=True)
class Inversion:
    """The sign-flip test of one effect against any null: sorted thresholds and the counts around them.

    Attributes:
        thresholds: (K,) sorted finite thresholds ``t_F`` of the patterns that flip some seed, in
            the effect's unit, rounded to 12 significant digits of the data's scale so that exact
            ties (a seed's difference of 0, a ratio of 1) stay exact. The p-value at a null and the
            interval's ends are read from this one array, so they agree to the bit.
        always: patterns as extreme as the data at every null (those that flip no seed, and, in a
            Monte Carlo test, the data itself).
        total: the p-value's denominator (2**n exact; resamples + 1 Monte Carlo).
        exact: every pattern counted.
    """

    thresholds: np.ndarray
    always: int
    total: int
    exact: bool

    def p_greater(self, null: float) -> PValue:
        """One-sided p that the effect exceeds ``null``: patterns with ``t_F <= null``."""
        count = self.always + int(np.searchsorted(self.thresholds, null, side="right"))
        return self._p(count)

    def p_less(self, null: float) -> PValue:
        """One-sided p that the effect is below ``null``: patterns with ``t_F >= null``."""
        count = self.always + len(self.thresholds) - int(np.searchsorted(self.thresholds, null,
                                                                          side="left"))
        return self._p(count)

    def p_two_sided(self, null: float) -> PValue:
        """Two-sided p: twice the smaller one-sided p (the sign-flip distribution is symmetric), at most 1."""
        g, s = self.p_greater(null), self.p_less(null)
        low = g if g.value <= s.value else s
        return PValue(min(1.0, 2.0 * low.value), low.exact, low.floor, low.patterns)

    def _p(self, count: int) -> PValue:
        extra = 0 if self.exact else 1
        return PValue(min(1.0, count / self.total), self.exact, not self.exact and count == extra,
                      self.total - extra)

    def lower(self, level: float) -> float:
        """The smallest null :meth:`p_greater` does not reject at ``level``: the interval's lower end (-inf: none)."""
        j = math.ceil(level * self.total - self.always) - 1
        if j < 0:
            return -math.inf
        return float(self.thresholds[j]) if j < len(self.thresholds) else math.inf

    def upper(self, level: float) -> float:
        """The largest null :meth:`p_less` does not reject at ``level``: the interval's upper end (inf: none)."""
        j = math.ceil(level * self.total - self.always) - 1
        if j < 0:
            return math.inf
        return float(self.thresholds[-1 - j]) if j < len(self.thresholds) else -math.inf

    def two_sided(self, level: float) -> tuple[float, float]:
        """The ``1 - level`` interval: the nulls :meth:`p_two_sided` does not reject at ``level``."""
        return self.lower(level / 2.0), self.upper(level / 2.0)

    def one_sided_pair(self, level: float) -> tuple[float, float]:
        """The ``1 - 2 level`` interval whose ends are the one-sided bounds at ``level`` (TOST's)."""
        return self.lower(level), self.upper(level)


def invert(a: Sequence[float] | np.ndarray, b: Sequence[float] | np.ndarray | None, *, ratio: bool, resamples: int,
           seed: int) -> Inversion | None:
    """The :class:`Inversion` of the sign-flip test of mean(a) / mean(b) (``ratio``) or of mean(a - b) (b None: 0).

    None when it has no meaning: fewer than 2 seeds, or a ratio with some ``b <= 0``.
    """
    a = np.asarray(a, np.float64)
    b = np.zeros_like(a) if b is None else np.asarray(b, np.float64)
    n = len(a)
    if n < 2 or (ratio and np.any(b <= 0)):
        return None
    signs, exact = _patterns(n, resamples, seed)
    flipped = (signs < 0).astype(np.float64)
    size = flipped.sum(axis=1)
    some = size > 0
    if ratio:
        t = (flipped[some] @ a) / (flipped[some] @ b)
        scale = 1.0
    else:
        x = a - b
        scale = float(np.abs(x).max()) or 1.0
        t = (flipped[some] @ (x / scale)) / size[some]
    top = float(np.abs(t).max()) if len(t) else 0.0
    if top > 0:  # 12 significant digits of the largest (every threshold 0 when every difference is)
        t = np.round(t, 12 - int(math.floor(math.log10(top))))
    t = np.sort(t) * scale
    always = int((~some).sum()) + (0 if exact else 1)
    return Inversion(t, always, len(signs) + (0 if exact else 1), exact)


def holm_levels(p_values: Sequence[float | None], alpha: float) -> list[float | None]:
    """The level Holm's procedure applied to each p-value: rejected exactly when ``p < level``.

    A p-value Holm rejects at rank k of m (smallest first) was tested at ``alpha / (m - k + 1)``;
    one it does not reject, at the level of the step where the procedure stopped. So a test
    inverted at its level gives an interval that excludes the null exactly when the adjusted
    p-value is below ``alpha`` (``None``: no test).
    """
    tested = sorted((p, i) for i, p in enumerate(p_values) if p is not None)
    m = len(tested)
    out: list[float | None] = [None] * len(p_values)
    stopped: float | None = None
    for rank, (p, i) in enumerate(tested):
        level = alpha / (m - rank)
        if stopped is None and p >= level:
            stopped = level
        out[i] = level if stopped is None else stopped
    return out
