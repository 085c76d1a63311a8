"""What the statistics found for one claim: a frozen :class:`Finding`, written to results.json by :meth:`Finding.to_json`.

:func:`colony.study.stats.evaluate` makes one; the Holm adjustment and the power estimate
replace it with an amended copy (:func:`dataclasses.replace`). results.json holds
:meth:`Finding.to_json`'s dict, whose keys and their order are the file's; :meth:`Finding.from_json`
reads it back.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

from colony.study.claims import Kind, Measure
from colony.study.kinds import Verdict

__all__ = ["Effect", "SeedPair", "Counterexamples", "Power", "Finding"]


@dataclass(frozen=True, slots=True)
class Effect:
    """An effect size over seeds with its ``confidence`` interval ``ci`` and the ``null`` it is tested against."""

    name: str
    value: float
    ci: tuple[float, float]
    null: float
    confidence: float
    upper: float | None = None
    """The upper equivalence bound (the interval must lie between ``null`` and it); None otherwise."""
    interval: str = ""
    """How the interval was made: the test inverted at the level that applied, or a closed form (no test).
    An end the test cannot bound at that level (too few seeds) is infinite; results.json holds it as null."""

    def to_json(self) -> dict[str, Any]:
        out = {"name": self.name, "value": self.value, "ci": [x if math.isfinite(x) else None for x in self.ci],
               "null": self.null,
               "confidence": self.confidence, "interval": self.interval}
        if self.upper is not None:
            out["upper"] = self.upper
        return out


@dataclass(frozen=True, slots=True)
class SeedPair:
    """One seed's two numbers (a, b) and whether the claim holds on it by its own measure."""

    seed: int
    a: float
    b: float
    passes: bool


@dataclass(frozen=True, slots=True)
class Counterexamples:
    """Stuck robots against a universal claim, and on how many seeds."""

    robots: int
    seeds: int


@dataclass(frozen=True, slots=True)
class Power:
    """A claim's power at its seeds and on a grid of seed counts (:func:`colony.study.power.estimate`)."""

    target: float
    level: float
    seeds: int
    power: float
    curve: Mapping[str, float]
    seeds_needed: int | None
    largest_tried: int
    method: str
    difference: float | None = None
    """The stated difference (``power_difference``) whose power is estimated beside the observed effect's."""
    power_at_difference: float | None = None
    curve_at_difference: Mapping[str, float] | None = None
    seeds_needed_at_difference: int | None = None

    def to_json(self) -> dict[str, Any]:
        out = {f.name: getattr(self, f.name) for f in dataclasses.fields(self)}
        out["curve"] = dict(self.curve)
        if self.curve_at_difference is not None:
            out["curve_at_difference"] = dict(self.curve_at_difference)
        return out


@dataclass(frozen=True, slots=True)
class Finding:
    """One claim's statistics over seeds (:mod:`colony.study.stats` says how each is computed).

    Attributes:
        key, claim, kind, measure, world, a, b: the claim (:class:`colony.study.claims.Claim`).
        mean_a, mean_b: the per-seed values' means.
        effect: the effect size and its interval.
        p_value: the p-value, Holm-adjusted when ``adjustment`` says so; None without a test.
        p_raw: the unadjusted p-value. p_exact: over every sign pattern. p_floor: at the Monte Carlo floor.
        test: the test in words. verdict: what the statistics say.
        pass_rate, passes, seeds: on how many seeds the claim holds by its own measure, of how many.
        per_seed: each seed's pair.
        counterexamples: a universal claim's stuck robots. below_b: an as-far claim significantly short
        of B. seeds_significant: a farther claim's seeds significant for and against it (robot-paired
        Wilcoxon). power: its power estimate, where made. Each None where the kind has none.
        family: the Holm family the p-value belongs to ("" unadjusted). level: the level its test
        applied (Holm's step; alpha unadjusted), at which the interval is the test inverted.
        margin: an equivalence claim's margin. p_below, p_below_raw: an equivalence claim's
        two-sided test of no difference (adjusted in its family in the claim's place, and raw).
    """

    key: str
    claim: str
    kind: Kind
    measure: Measure
    world: str
    a: str
    b: str
    mean_a: float
    mean_b: float
    effect: Effect
    p_value: float | None
    p_raw: float | None
    p_exact: bool | None
    p_floor: bool | None
    adjustment: str
    test: str
    pass_rate: float
    passes: int
    seeds: int
    verdict: Verdict
    per_seed: tuple[SeedPair, ...]
    counterexamples: Counterexamples | None = None
    below_b: bool | None = None
    seeds_significant: tuple[int, int] | None = None
    power: Power | None = None
    family: str = ""
    level: float | None = None
    margin: float | None = None
    p_below: float | None = None
    p_below_raw: float | None = None

    def to_json(self) -> dict[str, Any]:
        """The finding as results.json holds it."""
        out: dict[str, Any] = {
            "key": self.key, "claim": self.claim, "kind": str(self.kind), "measure": str(self.measure),
            "world": self.world, "a": self.a, "b": self.b, "statistic": {"a": self.mean_a, "b": self.mean_b},
            "effect": self.effect.to_json(), "p_value": self.p_value, "p_raw": self.p_raw, "p_exact": self.p_exact,
            "p_floor": self.p_floor, "adjustment": self.adjustment, "family": self.family, "level": self.level,
            "test": self.test, "pass_rate": self.pass_rate,
            "passes": self.passes, "seeds": self.seeds, "verdict": str(self.verdict),
            "per_seed": [dataclasses.asdict(s) for s in self.per_seed],
        }
        if self.counterexamples is not None:
            out["counterexamples"] = dataclasses.asdict(self.counterexamples)
        if self.below_b is not None:
            out["below_b"] = self.below_b
        if self.margin is not None:
            out.update(margin=self.margin, p_below=self.p_below, p_below_raw=self.p_below_raw)
        if self.seeds_significant is not None:
            out["seeds_significant"] = {"for": self.seeds_significant[0], "against": self.seeds_significant[1]}
        if self.power is not None:
            out["power"] = self.power.to_json()
        return out

    @classmethod
    def from_json(cls, data: Mapping[str, Any]) -> Finding:
        """A finding from :meth:`to_json`'s dict (as read from results.json)."""
        e, c, s, p = data["effect"], data.get("counterexamples"), data.get("seeds_significant"), data.get("power")
        return cls(
            key=data["key"], claim=data["claim"], kind=Kind(data["kind"]), measure=Measure(data["measure"]),
            world=data["world"], a=data["a"], b=data["b"], mean_a=data["statistic"]["a"],
            mean_b=data["statistic"]["b"],
            effect=Effect(e["name"], e["value"], (-math.inf if e["ci"][0] is None else e["ci"][0],
                                                  math.inf if e["ci"][1] is None else e["ci"][1]),
                          e["null"], e["confidence"], e.get("upper"),
                          e.get("interval", "")),
            p_value=data["p_value"], p_raw=data["p_raw"], p_exact=data["p_exact"], p_floor=data["p_floor"],
            adjustment=data["adjustment"], test=data["test"], pass_rate=data["pass_rate"], passes=data["passes"],
            seeds=data["seeds"], verdict=Verdict(data["verdict"]),
            per_seed=tuple(SeedPair(**pair) for pair in data["per_seed"]),
            counterexamples=None if c is None else Counterexamples(**c), below_b=data.get("below_b"),
            seeds_significant=None if s is None else (s["for"], s["against"]),
            power=None if p is None else Power(**p), family=data.get("family", ""), level=data.get("level"),
            margin=data.get("margin"), p_below=data.get("p_below"), p_below_raw=data.get("p_below_raw"),
        )
