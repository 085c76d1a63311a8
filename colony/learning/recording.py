"""What a recording says about how it was made (world, seed, controller, robot), and the columns a
robot recording keeps of each cycle besides its readings: odometry, host time and the link's view.

Robot recordings of format version 4 (:data:`colony.learning.dataset.FORMAT_VERSION`) carry
``time`` (the host clock when the cycle's commands went out, s since the Unix epoch) and ``link``
(:data:`~colony.logs.link_view.LINK_FIELDS`: status, health, counters, as
:func:`~colony.logs.link_view.link_rows` makes them); older ones have odometry alone and still
load (an export places their step k at ``k / rate_hz``).
"""

from __future__ import annotations

from dataclasses import asdict
from typing import Any

from colony.control.controllers import Controller
from colony.logs.link_view import LINK_FIELDS, link_statuses
from colony.sim.robot import RobotSpec
from colony.sim.world import World

__all__ = ["HARDWARE_COLUMNS", "hardware_columns", "recording_metadata"]

HARDWARE_COLUMNS = ("odometry", "time", "link")
"""The optional columns a robot recording keeps of every row."""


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


def hardware_columns() -> dict[str, Any]:
    """The metadata entries that declare a robot recording's columns and say how to read ``link``:
    ``link_fields`` its fields, ``link_statuses`` the link statuses by the code its ``status`` holds."""
    return {"columns": list(HARDWARE_COLUMNS), "link_fields": list(LINK_FIELDS), "link_statuses": list(link_statuses())}
