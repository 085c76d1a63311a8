"""What each claim kind means, as data: one :class:`KindRule` per :class:`~colony.study.claims.Kind`.

A claim kind fixes five things, and this table is the one place that says them: the two
numbers a seed contributes (``values``), the effect size and its interval (``scale``), the
test and its null (``rule``, which also says whether the null is shifted by the
non-inferiority margin), the verdict (:meth:`KindRule.decide`), and what holding means when
the power of a claim is estimated on resampled seeds (:meth:`KindRule.claimed`, the same
condition as the verdict's, on arrays). :mod:`colony.study.stats`, :mod:`colony.study.power`,
:mod:`colony.study.comparison` and :mod:`colony.study.figures` read it.

The verdicts: ``holds`` when p < alpha and the interval lies wholly on the claim's side of its
null; ``reversed`` when a directional claim's p < alpha and the interval lies wholly on the
other side, or a non-inferiority claim's interval lies wholly below ``1 - margin``;
``refuted`` when a universal claim met a counterexample; ``not significant`` otherwise.
"""

from __future__ import annotations

import enum
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from colony.study.claims import Claim, Kind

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


class Scale(enum.Enum):
    """How the effect over seeds and its interval are computed from the per-seed (a, b)."""

    RATIO = "ratio"
    """mean(a) / mean(b), interval on the log scale; null 1."""
    FRACTION = "fraction"
    """mean(a), a fraction of robots, interval on the logit scale; null 0."""
    DIFFERENCE = "difference"
    """mean(a - b), paired t interval; null 0."""


class Rule(enum.Enum):
    """The claim's test and which side of the null it asserts."""

    ABOVE = "above"
    """Directional, effect above the null; two-sided sign-flip test of a - b."""
    BELOW = "below"
    """Directional, effect below the null; two-sided sign-flip test of a - b."""
    NON_INFERIOR = "non-inferior"
    """a / b above ``1 - margin``; one-sided test of a - (1 - margin) b; reversed when wholly below."""
    POSITIVE = "positive"
    """a above 0 (b is 0); one-sided test of a; never reversed."""
    UNIVERSAL = "universal"
    """No test: one counterexample refutes it, none confirms it."""


class Unit(enum.Enum):
    """The unit of an effect: the figure panel it is drawn in."""

    RATIO = "ratio (A / B); 1 = no difference (non-inferiority: 1 - margin)"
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
    return min(float(data[claim.world][name]["distance"].mean()) for name in ALL_MOVE_CONTROLLERS), 0.0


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
        test_name: the test in words, ``{low}`` and ``{margin}`` for the non-inferiority bound.
    """

    values: Callable[[Claim, SeedData], tuple[float, float]]
    scale: Scale
    rule: Rule
    unit: Unit
    effect_name: str
    test_name: str = "two-sided sign-flip test of the per-seed paired differences"

    @property
    def alternative(self) -> str | None:
        """The sign-flip test's alternative; None: no test."""
        return {Rule.UNIVERSAL: None, Rule.NON_INFERIOR: "greater", Rule.POSITIVE: "greater"}.get(
            self.rule, "two-sided")

    def null(self, margin: float) -> float:
        """The value the effect is tested against."""
        if self.rule is Rule.NON_INFERIOR:
            return 1.0 - margin
        return 1.0 if self.scale is Scale.RATIO else 0.0

    def tested(self, a: np.ndarray, b: np.ndarray, margin: float) -> np.ndarray:
        """The per-seed values the sign-flip test flips (any leading axes: resampled studies)."""
        if self.rule is Rule.NON_INFERIOR:
            return a - (1.0 - margin) * b
        if self.rule is Rule.POSITIVE:
            return a
        return a - b

    def passes(self, a: np.ndarray, b: np.ndarray, margin: float) -> np.ndarray:
        """Per seed, whether the claim holds by its own measure on that seed."""
        if self.rule is Rule.NON_INFERIOR:
            return a >= (1.0 - margin) * b
        if self.rule is Rule.UNIVERSAL:
            return a == 0
        if self.rule is Rule.POSITIVE:
            return a > 0
        return a < b if self.rule is Rule.BELOW else a > b

    def claimed(self, lo: Any, hi: Any, null: float) -> Any:
        """Whether an interval ``[lo, hi]`` lies wholly on the claim's side of ``null`` (floats or arrays)."""
        return hi < null if self.rule is Rule.BELOW else lo > null

    def decide(self, p: float | None, ci: tuple[float, float] | list[float], null: float, alpha: float, *,
               counterexamples: int = 0) -> Verdict:
        """The verdict from the (adjusted) p-value and interval; see the module docstring."""
        if self.rule is Rule.UNIVERSAL:
            return Verdict.REFUTED if counterexamples > 0 else Verdict.HOLDS
        lo, hi = ci
        significant = p is not None and p < alpha
        if significant and self.claimed(lo, hi, null):
            return Verdict.HOLDS
        if self.rule is Rule.NON_INFERIOR:
            return Verdict.REVERSED if hi < null else Verdict.NOT_SIGNIFICANT
        if self.rule is Rule.POSITIVE:
            return Verdict.NOT_SIGNIFICANT
        against = lo > null if self.rule is Rule.BELOW else hi < null
        return Verdict.REVERSED if significant and against else Verdict.NOT_SIGNIFICANT


_RATIO_OF_MEANS = "ratio of mean {measure} A / B"

KINDS: Mapping[Kind, KindRule] = {
    Kind.FARTHER: KindRule(_means, Scale.RATIO, Rule.ABOVE, Unit.RATIO, _RATIO_OF_MEANS),
    Kind.AS_FAR: KindRule(_means, Scale.RATIO, Rule.NON_INFERIOR, Unit.RATIO, _RATIO_OF_MEANS,
                          "one-sided sign-flip test that A / B exceeds {low:g} (non-inferiority, margin {margin:g})"),
    Kind.MORE_SPREAD: KindRule(_spreads, Scale.RATIO, Rule.ABOVE, Unit.RATIO,
                               "ratio of {measure} standard deviation A / B"),
    Kind.NEVER_STUCK: KindRule(_stuck_alone, Scale.FRACTION, Rule.UNIVERSAL, Unit.STUCK,
                               "fraction of A's robots stuck", "universal: refuted by any stuck robot"),
    Kind.MORE_STUCK: KindRule(_stuck_pair, Scale.DIFFERENCE, Rule.ABOVE, Unit.STUCK, "stuck fraction A - B"),
    Kind.ALL_MOVE: KindRule(_least_distance, Scale.DIFFERENCE, Rule.POSITIVE, Unit.CELLS,
                            "smallest mean distance of the controllers, cells",
                            "one-sided sign-flip test of the smallest mean distance > 0"),
    Kind.FASTER_THAN_IN: KindRule(_speeds, Scale.RATIO, Rule.ABOVE, Unit.RATIO,
                                  "ratio of distance per step, this world / other world"),
    Kind.STUCK_SOONER: KindRule(_times_to_stuck, Scale.RATIO, Rule.BELOW, Unit.RATIO,
                                "ratio of mean steps before first stuck A / B"),
}
"""Every claim kind's rule; a test checks that each :class:`Kind` has one."""
