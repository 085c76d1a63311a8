"""How a study's settings stand to the paper's: the settings it states, the readings of its ambiguous words.

:func:`departures` names the settings of a :class:`~colony.study.config.StudyConfig` that differ
from an explicit statement of the paper; :func:`choices` says how the config reads the paper
where it reads two ways, and what it chose where the paper is silent. Both go into results.json.
"""

from __future__ import annotations

from typing import Any

from colony.learning.training import PAPER_MUTATION_RANGE
from colony.study.config import StudyConfig

__all__ = ["PAPER_SETTINGS", "READINGS", "departures", "choices"]


PAPER_SETTINGS: dict[str, tuple[Any, str]] = {
    "robots": (10, "ten robot agents in every case (Sec. V)"),
    "repetitions": (3, "three simulations per environment (Sec. V)"),
    "train_world": ("maze", "training set derived in Maze World (Sec. IV)"),
    "train_steps": (50, "training set from 50 time steps (Sec. IV)"),
    "min_corner_escapes": (0, "a fixed 50-step recording (Sec. IV)"),
    "test_layouts": ("training", "controllers used in the environments the data came from (Sec. I)"),
    "steps_maze": (1000, "1000 time steps in Maze World (Sec. V)"),
    "steps_aggregate": (1000, "1000 time steps in Aggregate World (Sec. V)"),
    "steps_empty": (100, "100 time steps in Empty World (Sec. V)"),
    "sensor_noise": (0.0, "exact range readings (Sec. II)"),
    "actuator_noise": (0.0, "exact wheel motion (Sec. II)"),
    "interact": (False, "the robot agents do not interact (Sec. V)"),
    "bias": (False, "no bias term in eq. 3"),
    "acceptance": ("example", "mutation after each example, kept if it reduces error for that example (Sec. III)"),
    "base_mutate_prob": (None, "BaseMutateProb = one mutation out of all weights on average (Sec. III)"),
}
"""Settings the paper states explicitly: value and where. A config that departs from one says so."""

READINGS: dict[str, dict[Any, str]] = {
    "repetitions": {
        3: "'three simulations ... using ten robot agents' (Sec. V) read as three per controller and world, "
           "each from new poses shared by the controllers",
        1: "'three simulations ... using ten robot agents' (Sec. V) read as one per controller, three in all",
    },
}
"""Settings whose statement in the paper reads two ways: each reading's value and what it takes the words to mean."""


def departures(config: StudyConfig) -> list[str]:
    """The settings of ``config`` that differ from an explicit statement of the paper, in words."""
    out = []
    settings = config.settings()
    for name, (value, where) in PAPER_SETTINGS.items():
        if settings[name] != value and settings[name] not in READINGS.get(name, {}):
            out.append(f"{name} = {settings[name]!r} (paper: {value!r}, {where})")
    if config.robot_model != "ideal":
        out.append(f"robot_model = {config.robot_model!r} (paper: the ideal robot, exact motion and readings, Sec. II)")
    training = config.training
    if not 0.5 <= training.hb <= 2.0:
        out.append(f"hb = {training.hb!r} (paper: close to unity, Sec. III)")
    lo, hi = PAPER_MUTATION_RANGE
    if not lo <= training.mutation_fraction <= hi:
        out.append(f"mutation_fraction = {training.mutation_fraction!r} (paper: {lo:g} to {hi:g}, Sec. III)")
    return out


def choices(config: StudyConfig) -> list[str]:
    """How ``config`` reads the paper where it reads two ways, and what it chose where the paper is silent."""
    out = [f"{name} = {getattr(config, name)!r}: {readings[getattr(config, name)]}"
           for name, readings in READINGS.items() if getattr(config, name) in readings]
    out += [
        f"random controller: each wheel's speed drawn afresh every step from N(mean, {config.random_spread:g} x "
        "the rule controller's standard deviation) (the paper states the mean only)",
        f"hidden = {config.training.hidden} units, {config.world_size} x {config.world_size} cell worlds, Rule 2 "
        f"threshold {config.rule_threshold:g} cells, {config.training.trials:,} trials per network (the paper states "
        "none)",
        f"'as well as' = non-inferiority within {config.margin:.0%}; stuck = not leaving a cell for 100 steps",
    ]
    return out
