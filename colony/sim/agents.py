"""The agent interface every colony env shares (the simulator's and the robots'): spaces and actions.

Agents are ``robot_0`` ... ``robot_{n-1}``; each observes (S,) float32 range readings in world
units and acts with (2,) float32 wheel speeds ``left, right`` in world units per second.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import gymnasium
import numpy as np

from colony.errors import ActionError
from colony.sim.robot import RobotSpec

__all__ = ["action_array", "robot_spaces"]


def robot_spaces(
    spec: RobotSpec, agents: list[str]
) -> tuple[dict[str, gymnasium.spaces.Box[np.float32]], dict[str, gymnasium.spaces.Box[np.float32]]]:
    """Observation and action space of each agent: range readings and wheel speeds of ``spec``."""
    limit = spec.max_wheel_speed
    observations = {a: gymnasium.spaces.Box(0.0, spec.max_range, (spec.num_sensors,), np.float32) for a in agents}
    actions = {a: gymnasium.spaces.Box(-limit, limit, (2,), np.float32) for a in agents}
    return observations, actions


def action_array(actions: Mapping[str, Any], agents: list[str], live: frozenset[str]) -> np.ndarray:
    """Stack a dict of per-agent (left, right) actions into an (N, 2) float64 array in ``agents`` order.

    Raises:
        ActionError: an unknown or finished agent, a live agent without an action, a wrong
            shape, or a value that is NaN or infinite; the message names the agent.
    """
    if not isinstance(actions, Mapping):
        raise ActionError(
            f"actions must be a dict mapping each agent name to its (left, right) wheel speeds, "
            f"e.g. {{'robot_0': [1.0, 1.0]}}; got {type(actions).__name__}"
        )
    unknown = [a for a in actions if a not in live]
    if unknown:
        if not agents:
            raise ActionError(f"action for {unknown[0]!r} but the episode is over; call reset()")
        raise ActionError(
            f"action for unknown or finished agent {unknown[0]!r}; live agents are {agents[0]} ... {agents[-1]}"
        )
    if len(actions) != len(agents):
        missing = next(a for a in agents if a not in actions)
        raise ActionError(f"no action for agent {missing!r}; every live robot needs (left, right)")
    try:
        raw = np.array([actions[a] for a in agents])
    except (TypeError, ValueError):  # ragged nesting: reported as a shape below
        raw = np.empty(0, dtype=object)
    if raw.dtype.kind not in "iuf":
        # Strings, complex or bool (which np.array(..., dtype=float64) would quietly convert),
        # or objects: name the first agent whose action is not two real numbers.
        for agent in agents:
            try:
                kind = np.asarray(actions[agent]).dtype.kind
            except (TypeError, ValueError):
                continue
            if kind not in "iufO":
                raise ActionError(
                    f"action for {agent!r} must be two numbers (left, right wheel speeds); got {actions[agent]!r}"
                )
    try:
        array = raw.astype(np.float64) if raw.dtype.kind in "iuf" else np.array(
            [actions[a] for a in agents], dtype=np.float64
        )
    except (TypeError, ValueError):
        array = None
    if array is None or array.shape != (len(agents), 2):
        for agent in agents:
            if np.shape(actions[agent]) != (2,):
                raise ActionError(
                    f"action for {agent!r} must have shape (2,) (left, right); got {actions[agent]!r}"
                )
        raise ActionError(f"actions could not be read as numbers: {dict(actions)!r}")
    bad = ~np.isfinite(array)
    if bad.any():
        agent = agents[int(np.argwhere(bad)[0, 0])]
        raise ActionError(f"action for {agent!r} is not finite: {actions[agent]!r}")
    return array
