"""The paper's claims (Sections V-VI, Figure 4) as data: which world, which controllers, which direction.

Each :class:`Claim` names what it compares; :mod:`colony.study.stats` turns a kind into a
statistic, an effect size, a test and a verdict. Thresholds the paper does not state are not
invented: "A travels farther than B" is tested against no difference, and "performs as well
as" is an equivalence within the study's ``margin`` (the project's documented choice, 25%).
"""

from __future__ import annotations

import enum
from dataclasses import dataclass

__all__ = ["Kind", "Claim", "CLAIMS", "claims_for", "comparisons"]


class Kind(enum.StrEnum):
    """What a claim asserts, and so how it is measured."""

    FARTHER = "farther"
    """A travels farther than B (paired per robot); effect: ratio of mean distances A / B."""
    AS_FAR = "as_far"
    """A travels as far as B, within the margin; effect: ratio A / B, equivalence test."""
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
    """

    key: str
    text: str
    kind: Kind
    world: str
    a: str = ""
    b: str = ""
    other_world: str = ""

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
)
"""The paper's claims, in the order of its Section VI."""


def comparisons(learner: str, *, paper_network: str = "neural") -> tuple[Claim, ...]:
    """The paper's claims about its network, asked of another learned controller, and how it compares with it.

    Not claims of the paper: they put a controller the paper does not have (a gradient fit, a
    fitness-evolved network) through the same tests, so their verdicts read the same way.
    """
    n = paper_network
    return (
        Claim(f"maze_{learner}_as_rule", f"Maze: {learner} performs as well as rule (comparison)", Kind.AS_FAR,
              "maze", learner, "rule"),
        Claim(f"maze_{learner}_vs_rule", f"Maze: {learner} travels farther than rule (comparison)", Kind.FARTHER,
              "maze", learner, "rule"),
        Claim(f"maze_{learner}_never_stuck", f"Maze: {learner} robots never get stuck (comparison)",
              Kind.NEVER_STUCK, "maze", learner),
        Claim(f"maze_{learner}_vs_{n}", f"Maze: {learner} travels farther than {n} (comparison)", Kind.FARTHER,
              "maze", learner, n),
        Claim(f"aggregate_{learner}_as_rule", f"Aggregate: {learner} performs as well as rule (comparison)",
              Kind.AS_FAR, "aggregate", learner, "rule"),
        Claim(f"aggregate_{learner}_vs_rule", f"Aggregate: {learner} travels farther than rule (comparison)",
              Kind.FARTHER, "aggregate", learner, "rule"),
        Claim(f"aggregate_{learner}_vs_{n}", f"Aggregate: {learner} travels farther than {n} (comparison)",
              Kind.FARTHER, "aggregate", learner, n),
    )


def claims_for(controllers: tuple[str, ...], *, paper_network: str = "neural") -> tuple[Claim, ...]:
    """The claims a study with ``controllers`` can test (those about absent controllers are left out).

    Learned controllers other than the paper's network and the reference ones (rule, random)
    add their :func:`comparisons`.
    """
    present = set(controllers)
    paper = tuple(c for c in CLAIMS if set(c.controllers) <= present and (c.kind is not Kind.ALL_MOVE
                                                                          or {"rule", "random", paper_network} <= present))
    extra = tuple(c for learner in controllers if learner not in {"rule", "random", paper_network}
                  for c in comparisons(learner, paper_network=paper_network)
                  if set(c.controllers) <= present)
    return paper + extra
