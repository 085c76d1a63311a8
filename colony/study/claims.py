"""The paper's claims (Sections V-VI, Figure 4) as data: which world, which controllers, which direction.

Each :class:`Claim` names what it compares and on which :class:`Measure`;
:mod:`colony.study.stats` turns a kind into a statistic, an effect size, a test and a verdict.
Thresholds the paper does not state are not invented: "A travels farther than B" is tested
against no difference, and "performs as well as" is equivalence: A / B within ``1 - margin``
and ``1 / (1 - margin)`` (the margin fixed in advance, 25% by default, or derived: half the rule
controller's advantage over random). "Very quickly" has no threshold either: the
random robots' time to stuck is compared with the rule robots'.
"""

from __future__ import annotations

import enum
from dataclasses import dataclass

__all__ = ["Kind", "Measure", "Claim", "CLAIMS", "PAPER_FAMILY", "COMPARISON_FAMILY", "PAIR_FAMILY", "SUBSTANTIVE",
           "claims_for", "comparisons", "pair_claims", "families", "absent_from_paper_family"]


class Measure(enum.StrEnum):
    """What is measured of each robot in a run (:class:`colony.control.rollout.Trajectory`)."""

    DISTANCE = "distance"
    """Path length travelled, cells (the paper's measure)."""
    CELLS = "cells"
    """Distinct grid cells visited (coverage): exploring, not circling."""
    DISPLACEMENT = "displacement"
    """Straight-line distance from start to end, cells."""
    STUCK_FRACTION = "stuck_fraction"
    """Fraction of the steps at which the robot had not left a cell for the last 100 steps."""
    TURNING = "turning"
    """Mean absolute heading change per step, radians."""

    @property
    def label(self) -> str:
        """The measure in words."""
        return {"distance": "distance", "cells": "cells visited", "displacement": "displacement",
                "stuck_fraction": "fraction of steps stuck", "turning": "turning"}[self.value]


class Kind(enum.StrEnum):
    """What a claim asserts, and so how it is measured."""

    FARTHER = "farther"
    """A's mean measure exceeds B's (distance: travels farther); effect: ratio of means A / B."""
    AS_FAR = "as_far"
    """A does as well as B within the margin (equivalence, two one-sided tests); effect: ratio A / B."""
    MORE_SPREAD = "more_spread"
    """A's distances vary more across robots than B's; effect: ratio of standard deviations."""
    NEVER_STUCK = "never_stuck"
    """No robot of A ends stuck; effect: fraction of A's robots stuck."""
    MORE_STUCK = "more_stuck"
    """A's robots end stuck more often than B's (paired); effect: difference of stuck fractions."""
    ALL_MOVE = "all_move"
    """Every controller's robots travel; effect: the smallest mean distance, cells."""
    FASTER_THAN_IN = "faster_than_in"
    """A travels farther per step in ``world`` than in ``other_world``; effect: ratio of speeds."""
    STUCK_SOONER = "stuck_sooner"
    """A's robots get stuck sooner than B's; effect: ratio of mean steps before first stuck A / B."""


@dataclass(frozen=True, slots=True)
class Claim:
    """One claim of the paper.

    Attributes:
        key: short identifier used in results.json and figures.
        text: the claim in words, with where the paper makes it.
        kind: what is asserted.
        world: the world it is about.
        a, b: the controllers compared (``b`` empty when the claim is about ``a`` alone).
        other_world: the second world of a :attr:`Kind.FASTER_THAN_IN` claim.
        measure: what :attr:`Kind.FARTHER`, :attr:`Kind.AS_FAR` and :attr:`Kind.MORE_SPREAD` compare.
    """

    key: str
    text: str
    kind: Kind
    world: str
    a: str = ""
    b: str = ""
    other_world: str = ""
    measure: Measure = Measure.DISTANCE

    @property
    def controllers(self) -> tuple[str, ...]:
        """The controllers the claim needs."""
        return tuple(c for c in (self.a, self.b) if c)


CLAIMS: tuple[Claim, ...] = (
    Claim("maze_rule_vs_random", "Maze: rule travels farther than random (Sec. VI, Fig. 4)", Kind.FARTHER,
          "maze", "rule", "random"),
    Claim("maze_neural_vs_random", "Maze: neural travels farther than random (Sec. VI, Fig. 4)", Kind.FARTHER,
          "maze", "neural", "random"),
    Claim("maze_neural_as_rule", "Maze: neural performs as well as rule (Sec. VI)", Kind.AS_FAR,
          "maze", "neural", "rule"),
    Claim("maze_neural_spread", "Maze: neural's spread of distance exceeds rule's (Sec. VI)", Kind.MORE_SPREAD,
          "maze", "neural", "rule"),
    Claim("maze_neural_never_stuck", "Maze: neural robots never get stuck (Sec. VI)", Kind.NEVER_STUCK,
          "maze", "neural"),
    Claim("maze_random_stuck", "Maze: random robots get stuck more than rule (Sec. VI)", Kind.MORE_STUCK,
          "maze", "random", "rule"),
    Claim("aggregate_rule_vs_random", "Aggregate: rule travels farther than random (Sec. VI, Fig. 4)",
          Kind.FARTHER, "aggregate", "rule", "random"),
    Claim("aggregate_neural_vs_random", "Aggregate: neural travels farther than random (Sec. VI)", Kind.FARTHER,
          "aggregate", "neural", "random"),
    Claim("aggregate_rule_vs_neural", "Aggregate: rule travels farther than neural (Sec. VI)", Kind.FARTHER,
          "aggregate", "rule", "neural"),
    Claim("aggregate_random_stuck", "Aggregate: random robots get stuck more than rule (Sec. VI)",
          Kind.MORE_STUCK, "aggregate", "random", "rule"),
    Claim("empty_all_move", "Empty: all three controllers move (Sec. VI)", Kind.ALL_MOVE, "empty"),
    Claim("empty_rule_faster", "Empty: rule travels faster than in Maze (Sec. VI)", Kind.FASTER_THAN_IN,
          "empty", "rule", other_world="maze"),
    Claim("empty_rule_faster_aggregate", "Empty: rule travels faster than in Aggregate (Sec. VI)",
          Kind.FASTER_THAN_IN, "empty", "rule", other_world="aggregate"),
    Claim("maze_random_stuck_sooner", "Maze: random robots get stuck sooner than rule (Sec. VI)", Kind.STUCK_SOONER,
          "maze", "random", "rule"),
    Claim("aggregate_random_stuck_sooner", "Aggregate: random robots get stuck sooner than rule (Sec. VI)",
          Kind.STUCK_SOONER, "aggregate", "random", "rule"),
)
"""The paper's claims, in the order of its Section VI: Figure 4's comparisons, then the
rule robots' speed in Empty World against both other worlds ("than in either of the other
environments") and the random robots' getting stuck "very quickly"."""

SUBSTANTIVE = frozenset({"maze_neural_as_rule", "maze_neural_spread", "maze_neural_never_stuck",
                         "aggregate_rule_vs_neural"})
"""The paper's substantive claims: its network against the rule controller. The others of
:data:`CLAIMS` are controls (the random controller, Empty World), which the method could hardly fail."""

PAPER_FAMILY = "the paper's claims"
"""The Holm family of :data:`CLAIMS`: always all of them, whatever else a study runs."""
COMPARISON_FAMILY = "comparisons"
"""The Holm families of the further learned controllers' comparisons: ``comparisons: LEARNER``, one per learner."""
PAIR_FAMILY = "head to head"
"""The Holm family of the claims of the study's ``pairs``."""
PAIR_WORLDS = ("maze", "aggregate", "empty")
_HEAD_TO_HEAD = "(head to head)"
"""How a pair claim's text ends: what :func:`families` knows it by."""


def pair_claims(a: str, b: str) -> tuple[Claim, ...]:
    """Learned controller ``a`` against ``b`` in every world, on distance and on cells visited (ratios A / B)."""
    return tuple(claim for world in PAIR_WORLDS for claim in (
        Claim(f"{world}_{a}_vs_{b}", f"{world.capitalize()}: {a} travels farther than {b} {_HEAD_TO_HEAD}", Kind.FARTHER,
              world, a, b),
        Claim(f"{world}_{a}_cells_vs_{b}", f"{world.capitalize()}: {a} covers more cells than {b} {_HEAD_TO_HEAD}",
              Kind.FARTHER, world, a, b, measure=Measure.CELLS),
    ))


def comparisons(learner: str, *, paper_network: str = "neural") -> tuple[Claim, ...]:
    """The paper's claims about its network, asked of another learned controller, and how it compares with it.

    Not claims of the paper: they put a controller the paper does not have (a gradient fit, a
    fitness-evolved network) through the same tests, so their verdicts read the same way, and
    ask whether it explores (cells visited) as well as it travels. For the paper's network
    itself only the exploring ones.
    """
    n = paper_network
    explores = (
        Claim(f"maze_{learner}_cells_as_rule", f"Maze: {learner} covers as many cells as rule (comparison)",
              Kind.AS_FAR, "maze", learner, "rule", measure=Measure.CELLS),
        Claim(f"maze_{learner}_cells_vs_rule", f"Maze: {learner} covers more cells than rule (comparison)",
              Kind.FARTHER, "maze", learner, "rule", measure=Measure.CELLS),
    )
    if learner == n:
        return explores
    return (
        Claim(f"maze_{learner}_as_rule", f"Maze: {learner} performs as well as rule (comparison)", Kind.AS_FAR,
              "maze", learner, "rule"),
        Claim(f"maze_{learner}_vs_rule", f"Maze: {learner} travels farther than rule (comparison)", Kind.FARTHER,
              "maze", learner, "rule"),
        Claim(f"maze_{learner}_never_stuck", f"Maze: {learner} robots never get stuck (comparison)",
              Kind.NEVER_STUCK, "maze", learner),
        Claim(f"maze_{learner}_vs_{n}", f"Maze: {learner} travels farther than {n} (comparison)", Kind.FARTHER,
              "maze", learner, n),
        *explores,
        Claim(f"aggregate_{learner}_as_rule", f"Aggregate: {learner} performs as well as rule (comparison)",
              Kind.AS_FAR, "aggregate", learner, "rule"),
        Claim(f"aggregate_{learner}_vs_rule", f"Aggregate: {learner} travels farther than rule (comparison)",
              Kind.FARTHER, "aggregate", learner, "rule"),
        Claim(f"aggregate_{learner}_vs_{n}", f"Aggregate: {learner} travels farther than {n} (comparison)",
              Kind.FARTHER, "aggregate", learner, n),
    )


def claims_for(controllers: tuple[str, ...], *, paper_network: str = "neural",
               pairs: tuple[tuple[str, str], ...] = ()) -> tuple[Claim, ...]:
    """The claims a study with ``controllers`` can test (those about absent controllers are left out).

    The paper's network asks the exploring :func:`comparisons`; learned controllers other than
    it and the reference ones (rule, random) add all of theirs; each of ``pairs`` adds its
    :func:`pair_claims`. The paper's claims come first.
    """
    present = set(controllers)
    paper = tuple(c for c in CLAIMS if set(c.controllers) <= present and (c.kind is not Kind.ALL_MOVE
                                                                          or {"rule", "random", paper_network} <= present))
    extra = tuple(c for learner in controllers if learner not in {"rule", "random"}
                  for c in comparisons(learner, paper_network=paper_network)
                  if set(c.controllers) <= present)
    head = tuple(c for a, b in pairs for c in pair_claims(a, b) if {a, b} <= present)
    return paper + extra + head


def families(claims: tuple[Claim, ...], declared: tuple[tuple[str, tuple[str, ...]], ...] = ()) -> dict[str, list[str]]:
    """The Holm families of ``claims`` by name, fixed by the study's definition, not by what else it runs.

    The paper's claims are one family (:data:`PAPER_FAMILY`); each ``declared`` family (the
    config's ``[families]``) holds the comparisons it names; the head-to-head claims of the
    study's ``pairs`` are :data:`PAIR_FAMILY`; every other comparison is in its learner's own
    family, ``comparisons: LEARNER``, so a learner's p-values are the same whichever other
    learners a study runs.

    Raises:
        ConfigError: a declared family names a paper claim (they are one family) or a claim the
            study does not test.
    """
    from colony.errors import ConfigError

    paper = {c.key for c in CLAIMS}
    present = {c.key for c in claims}
    named: dict[str, str] = {}
    for name, keys in declared:
        for key in keys:
            if key in paper:
                raise ConfigError(f"families: {name!r} names {key!r}, a claim of the paper; the paper's claims are "
                                  "one family of their own")
            if key not in present:
                raise ConfigError(f"families: {name!r} names {key!r}, which this study does not test; its "
                                  f"comparisons are {', '.join(k for k in present if k not in paper) or 'none'}")
            named[key] = name
    out: dict[str, list[str]] = {PAPER_FAMILY: [c.key for c in claims if c.key in paper]}
    out.update({name: [] for name, _ in declared})
    for c in claims:
        if c.key in paper:
            continue
        own = PAIR_FAMILY if c.text.endswith(_HEAD_TO_HEAD) else f"{COMPARISON_FAMILY}: {c.a}"
        out.setdefault(named.get(c.key, own), []).append(c.key)
    return {name: keys for name, keys in out.items() if keys}


def absent_from_paper_family(claims: tuple[Claim, ...]) -> int:
    """The paper's tested claims (all but "never stuck") a study cannot test for want of a controller: counted as p = 1."""
    present = {c.key for c in claims}
    return sum(c.key not in present for c in CLAIMS if c.kind is not Kind.NEVER_STUCK)
