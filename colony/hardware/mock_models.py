"""Which robot model each mock robot runs: presets and model files, per robot, optionally drawn.

``--robot-model`` takes a preset name or a robot model file (:mod:`colony.sim.robot_model`: what
``colony calibrate`` writes), or several joined by commas, given to the robots in turn. With
``vary`` each robot draws its own model from its model's standard errors, from the seed (the same
seed, the same robots). A model's latency is converted to the mock's physics ticks (the control
period, 0.02 s at 50 Hz) from the period its file states; a file stating none counts those ticks.
"""

from __future__ import annotations

import argparse

import numpy as np

from colony.errors import ConfigError
from colony.sim.robot_model import PRESETS, RobotModel, resolve_robot_model

__all__ = ["resolve_models", "describe"]


def resolve_models(text: str, num_robots: int, *, seed: int = 0, vary: bool = False) -> tuple[RobotModel, ...]:
    """Each of ``num_robots`` robots' model from ``"worn"``, ``"worn,ideal"`` or ``"model.toml"`` (a list goes
    round the robots in turn), each drawn from its standard errors with ``vary``."""
    names = [part.strip() for part in str(text).split(",") if part.strip()]
    if not names:
        raise ConfigError(f"--robot-model needs a preset ({', '.join(PRESETS)}) or a robot model file, got {text!r}")
    distributions = [resolve_robot_model(name, name="--robot-model") for name in names]
    chosen = [distributions[i % len(distributions)] for i in range(num_robots)]
    if not vary:
        return tuple(d.mean for d in chosen)
    rng = np.random.default_rng(np.random.SeedSequence([seed, 27]))
    return tuple(d.sample(rng) for d in chosen)


def describe(text: str, vary: bool) -> str:
    """The models in a line: ``worn`` or ``worn, ideal (each robot drawn from its standard errors)``."""
    names = ", ".join(part.strip() for part in str(text).split(",") if part.strip())
    return names + (" (each robot drawn from its standard errors)" if vary else "")


def add_flags(parser: argparse.ArgumentParser | argparse._ArgumentGroup, *, when: str = "") -> None:
    """``--robot-model`` and ``--robot-model-vary``, as ``colony mock-robots`` and the collection tool's ``--mock``
    take them; ``when`` starts each help text (e.g. ``"with --mock: "``)."""
    parser.add_argument("--robot-model", default=None, metavar="PRESET|FILE[,...]",
                        help=f"{when}the mock robots' own actuators and sensors: a preset ({', '.join(PRESETS)}) or a "
                             "model file (.toml, as colony calibrate writes), or several joined by commas, given to "
                             "the robots in turn (default: none, the simulator's ideal robot)")
    parser.add_argument("--robot-model-vary", action="store_true",
                        help=f"{when}with --robot-model, each robot draws its own model from its model's standard "
                             "errors, from --seed (default: off, every robot exactly its model)")
