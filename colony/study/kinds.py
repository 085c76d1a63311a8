"""What each claim kind means, as data: one :class:`KindRule` per :class:`~colony.study.claims.Kind`.

A claim kind fixes five things, and this table is the one place that says them: the two
numbers a seed contributes (``values``), the effect size (``scale``), the test and its null or
equivalence bounds (``rule``), the interval (the test inverted at the level the test applied:
:meth:`KindRule.interval`), and the verdict (:meth:`KindRule.decide`). :mod:`colony.study.stats`,
:mod:`colony.study.power`, :mod:`colony.study.comparison` and :mod:`colony.study.figures` read it.

The verdicts: ``holds`` when p < alpha (adjusted) and the interval lies wholly on the claim's
side of its null (within both bounds for equivalence); ``reversed`` when a directional
claim's p < alpha and the interval lies wholly on the other side, or an equivalence
interval lies wholly below ``1 - margin``; ``BELOW`` when an equivalence claim does not hold
and the two-sided test of no difference finds A significantly below B; ``refuted`` when a
universal claim met a counterexample; ``not significant`` otherwise. Because each interval is
its test inverted, "the interval excludes the null" and "p < alpha" never disagree.
"""

from __future__ import annotations

import enum
import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from colony.study.claims import Claim, Kind
from colony.study.inference import Inversion, PValue

__all__ = ["Verdict", "Scale", "Rule", "Unit", "KindRule", "KINDS", "SeedData"]

SeedData = Mapping[str, Any]
"""One seed's results: ``{world: {controller: {measure: (R*N,) array}}}`` with the measures of
:class:`~colony.study.claims.Measure` plus ``"stuck"`` (bool, at the end) and ``"first_stuck"``
(step, -1 never); robot k of every controller of a world started from the same pose; and
``"_steps"``: test steps per world."""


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
    BELOW = "significantly below"
    """An equivalence claim not shown, with A significantly below B (two-sided test of no difference)."""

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
         Verdict.REVERSED: ("REVERSED", "#c0392b", "X"), Verdict.REFUTED: ("REFUTED", "#7b241c", "P"),
         Verdict.BELOW: ("BELOW", "#d35400", "v")}


class Scale(enum.Enum):
    """How the effect over seeds and its interval are computed from the per-seed (a, b)."""

    RATIO = "ratio"
    """mean(a) / mean(b); null 1; interval: the sign-flip test of ``a - theta b`` inverted."""
    FRACTION = "fraction"
    """mean(a), a fraction of robots, no test: interval on the logit scale; null 0."""
    DIFFERENCE = "difference"
    """mean(a - b); null 0; interval: the sign-flip test of ``a - b - theta`` inverted."""


class Rule(enum.Enum):
    """The claim's test and which side of the null it asserts."""

    ABOVE = "above"
    """Directional, effect above the null; two-sided sign-flip test of a - b."""
    BELOW = "below"
    """Directional, effect below the null; two-sided sign-flip test of a - b."""
    EQUIVALENT = "equivalent"
    """a / b within ``[1 - margin, 1 / (1 - margin)]``: two one-sided tests (TOST), p the larger."""
    POSITIVE = "positive"
    """a above 0 (b is 0); one-sided test of a; never reversed."""
    UNIVERSAL = "universal"
    """No test: one counterexample refutes it, none confirms it."""


class Unit(enum.Enum):
    """The unit of an effect: the figure panel it is drawn in."""

    RATIO = "ratio (A / B); 1 = no difference (equivalence: within 1 - margin and 1 / (1 - margin))"
    STUCK = "fraction of robots stuck; 0 = none"
    CELLS = "cells"


def _time_to_stuck(cell: Mapping[str, np.ndarray], steps: int) -> float:
    """Mean steps before a robot first got stuck, a robot never stuck counting the whole run (restricted mean)."""
    first = np.asarray(cell["first_stuck"])
    return float(np.where(first >= 0, first, steps).mean())


def _means(claim: Claim, data: SeedData) -> tuple[float, float]:
    world = data[claim.world]
    return float(world[claim.a][claim.measure.value].mean()), float(world[claim.b][claim.measure.value].mean())


def _spreads(claim: Claim, data: SeedData) -> tuple[float, float]:
    world = data[claim.world]
    return float(world[claim.a][claim.measure.value].std()), float(world[claim.b][claim.measure.value].std())


def _stuck_alone(claim: Claim, data: SeedData) -> tuple[float, float]:
    return float(data[claim.world][claim.a]["stuck"].mean()), 0.0


def _stuck_pair(claim: Claim, data: SeedData) -> tuple[float, float]:
    world = data[claim.world]
    return float(world[claim.a]["stuck"].mean()), float(world[claim.b]["stuck"].mean())


def _times_to_stuck(claim: Claim, data: SeedData) -> tuple[float, float]:
    world, steps = data[claim.world], data["_steps"][claim.world]
    return _time_to_stuck(world[claim.a], steps), _time_to_stuck(world[claim.b], steps)


ALL_MOVE_CONTROLLERS = ("rule", "random", "neural")
"""The three controllers "all three controllers move" is about (Sec. VI); a study's further learners are not."""


def _least_distance(claim: Claim, data: SeedData) -> tuple[float, float]:
    world = data[claim.world]
    names = [c for c in ALL_MOVE_CONTROLLERS if c in world] or list(world)
    return min(float(world[c]["distance"].mean()) for c in names), 0.0


def _speeds(claim: Claim, data: SeedData) -> tuple[float, float]:
    steps = data["_steps"]
    return (float(data[claim.world][claim.a]["distance"].mean()) / steps[claim.world],
            float(data[claim.other_world][claim.a]["distance"].mean()) / steps[claim.other_world])


@dataclass(frozen=True, slots=True)
class KindRule:
    """What one claim kind means.

    Attributes:
        values: the two numbers (a, b) the claim compares on one seed.
        scale: how the effect and its interval are computed.
        rule: the test, and the side of the null the claim asserts.
        unit: the effect's unit (its figure panel).
        effect_name: the effect in words, ``{measure}`` for the claim's measure.
        test_name: the test in words, ``{low}``, ``{high}`` and ``{margin}`` for the equivalence bounds.
    """

    values: Callable[[Claim, SeedData], tuple[float, float]]
    scale: Scale
    rule: Rule
    unit: Unit
    effect_name: str
    test_name: str = "two-sided sign-flip test of the per-seed paired differences; interval: the test inverted"

    @property
    def alternative(self) -> str | None:
        """The sign-flip test's alternative at the (lower) null; None: no test."""
        return {Rule.UNIVERSAL: None, Rule.EQUIVALENT: "greater", Rule.POSITIVE: "greater"}.get(
            self.rule, "two-sided")

    @property
    def ratio(self) -> bool:
        """Whether the effect is a ratio of means (else a difference, or a fraction without a test)."""
        return self.scale is Scale.RATIO

    def null(self, margin: float) -> float:
        """The value the effect is tested against (the lower equivalence bound)."""
        if self.rule is Rule.EQUIVALENT:
            return 1.0 - margin
        return 1.0 if self.scale is Scale.RATIO else 0.0

    def upper(self, margin: float) -> float | None:
        """The upper equivalence bound ``1 / (1 - margin)`` (symmetric to the lower on the log scale); None otherwise."""
        return 1.0 / (1.0 - margin) if self.rule is Rule.EQUIVALENT else None

    def tested(self, a: np.ndarray, b: np.ndarray, null: float) -> np.ndarray:
        """The per-seed values whose mean the sign-flip test compares with 0 for the null ``null`` (any leading axes)."""
        if self.ratio:
            return a - null * b
        return a - b - null

    def test(self, inversion: Inversion, margin: float) -> PValue:
        """The claim's p-value: two-sided at the null, one-sided above 0, or TOST's larger one-sided p."""
        if self.rule is Rule.EQUIVALENT:
            low, high = inversion.p_greater(self.null(margin)), inversion.p_less(self.upper(margin) or 0.0)
            return low if low.value >= high.value else high
        if self.rule is Rule.POSITIVE:
            return inversion.p_greater(self.null(margin))
        return inversion.p_two_sided(self.null(margin))

    def one_sided(self) -> bool:
        """Whether the interval's ends are one-sided bounds at the level (a ``1 - 2 level`` interval)."""
        return self.rule in (Rule.EQUIVALENT, Rule.POSITIVE)

    def interval(self, inversion: Inversion, level: float) -> tuple[float, float]:
        """The test inverted at ``level``: excludes a null exactly when the test rejects it there."""
        return inversion.one_sided_pair(level) if self.one_sided() else inversion.two_sided(level)

    def confidence(self, level: float) -> float:
        """The interval's confidence at the test's ``level``."""
        return 1.0 - (2.0 * level if self.one_sided() else level)

    def passes(self, a: np.ndarray, b: np.ndarray, margin: float) -> np.ndarray:
        """Per seed, whether the claim holds by its own measure on that seed."""
        if self.rule is Rule.EQUIVALENT:
            return (a >= (1.0 - margin) * b) & (a * (1.0 - margin) <= b)
        if self.rule is Rule.UNIVERSAL:
            return a == 0
        if self.rule is Rule.POSITIVE:
            return a > 0
        return a < b if self.rule is Rule.BELOW else a > b

    def claimed(self, lo: Any, hi: Any, null: float, upper: float | None = None) -> Any:
        """Whether an interval ``[lo, hi]`` lies wholly on the claim's side of ``null`` (within both bounds: equivalence)."""
        if self.rule is Rule.EQUIVALENT:
            return (lo > null) & (hi < (math.inf if upper is None else upper))
        return hi < null if self.rule is Rule.BELOW else lo > null

    def decide(self, p: float | None, ci: tuple[float, float] | list[float], null: float, alpha: float, *,
               counterexamples: int = 0, upper: float | None = None, below: bool = False) -> Verdict:
        """The verdict from the (adjusted) p-value and the interval at the level that applied; see the module docstring.

        ``below``: an equivalence claim's two-sided test found A significantly below B.
        """
        if self.rule is Rule.UNIVERSAL:
            return Verdict.REFUTED if counterexamples > 0 else Verdict.HOLDS
        lo, hi = ci
        significant = p is not None and p < alpha
        if significant and self.claimed(lo, hi, null, upper):
            return Verdict.HOLDS
        if self.rule is Rule.EQUIVALENT:
            return Verdict.REVERSED if hi < null else Verdict.BELOW if below else Verdict.NOT_SIGNIFICANT
        if self.rule is Rule.POSITIVE:
            return Verdict.NOT_SIGNIFICANT
        against = lo > null if self.rule is Rule.BELOW else hi < null
        return Verdict.REVERSED if significant and against else Verdict.NOT_SIGNIFICANT


_RATIO_OF_MEANS = "ratio of mean {measure} A / B"

KINDS: Mapping[Kind, KindRule] = {
    Kind.FARTHER: KindRule(_means, Scale.RATIO, Rule.ABOVE, Unit.RATIO, _RATIO_OF_MEANS),
    Kind.AS_FAR: KindRule(_means, Scale.RATIO, Rule.EQUIVALENT, Unit.RATIO, _RATIO_OF_MEANS,
                          "two one-sided sign-flip tests that A / B lies within [{low:.3g}, {high:.3g}] "
                          "(equivalence, margin {margin:g}); BELOW by the two-sided test of 1"),
    Kind.MORE_SPREAD: KindRule(_spreads, Scale.RATIO, Rule.ABOVE, Unit.RATIO,
                               "ratio of {measure} standard deviation A / B"),
    Kind.NEVER_STUCK: KindRule(_stuck_alone, Scale.FRACTION, Rule.UNIVERSAL, Unit.STUCK,
                               "fraction of A's robots stuck", "universal: refuted by any stuck robot"),
    Kind.MORE_STUCK: KindRule(_stuck_pair, Scale.DIFFERENCE, Rule.ABOVE, Unit.STUCK, "stuck fraction A - B"),
    Kind.ALL_MOVE: KindRule(_least_distance, Scale.DIFFERENCE, Rule.POSITIVE, Unit.CELLS,
                            "smallest mean distance of the paper's three controllers, cells",
                            "one-sided sign-flip test of the smallest mean distance > 0"),
    Kind.FASTER_THAN_IN: KindRule(_speeds, Scale.RATIO, Rule.ABOVE, Unit.RATIO,
                                  "ratio of distance per step, this world / other world"),
    Kind.STUCK_SOONER: KindRule(_times_to_stuck, Scale.RATIO, Rule.BELOW, Unit.RATIO,
                                "ratio of mean steps before first stuck A / B"),
}
"""Every claim kind's rule; a test checks that each :class:`Kind` has one."""
