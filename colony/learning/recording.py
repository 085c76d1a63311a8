"""What a simulated recording says about how it was made: world, seed, controller, robot."""

from __future__ import annotations

from dataclasses import asdict
from typing import Any

from colony.control.controllers import Controller
from colony.sim.robot import RobotSpec
from colony.sim.world import World

__all__ = ["recording_metadata"]


def recording_metadata(
    world: World,
    controller: Controller,
    spec: RobotSpec,
    *,
    seed: int | None,
    source: str = "sim",
    interact: bool = False,
    sensor_noise: float = 0.0,
    **extra: Any,
) -> dict[str, Any]:
    """Metadata for a recording: world, seed, controller and its parameters, source, robot.

    A simulated recording (``source="sim"``) keeps each row's reward and pose besides
    (``columns``: see :data:`colony.learning.dataset.COLUMNS`).
    """
    params = controller.params() if hasattr(controller, "params") else {}
    return {
        **({"columns": ["reward", "pose"]} if source == "sim" else {}),
        "source": source,
        "world": world.name,
        "world_map": world.to_text(),
        "cell_size": world.cell_size,
        "seed": seed,
        "controller": type(controller).__name__,
        "controller_params": params,
        "robot": asdict(spec),
        "interact": interact,
        "sensor_noise": sensor_noise,
        "num_sensors": spec.num_sensors,
        "num_actions": 2,
        **extra,
    }
