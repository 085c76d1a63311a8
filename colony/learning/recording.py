"""What a recording says about how it was made (world, seed, controller, robot), and the columns a
robot recording keeps of each cycle besides its readings: odometry, host time and the link's view.

Robot recordings of format version 4 (:data:`colony.learning.dataset.FORMAT_VERSION`) carry
``time`` (the host clock when the cycle's commands went out, s since the Unix epoch) and ``link``
(:data:`~colony.learning.dataset_rows.LINK_FIELDS`: status, health, counters); older ones have
odometry alone and still load (their timeline is ``step / rate_hz``).
"""

from __future__ import annotations

import time
from dataclasses import asdict
from typing import Any

import numpy as np

from colony.control.controllers import Controller
from colony.learning.dataset_rows import LINK_FIELDS
from colony.sim.robot import RobotSpec
from colony.sim.world import World

__all__ = ["HARDWARE_COLUMNS", "HostClock", "hardware_columns", "link_rows", "recording_metadata"]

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
    ``link_statuses`` lists the link statuses by the code ``link``'s ``status`` holds."""
    from firmware_protocol.host.robot_state import RobotStatus  # the host side, loaded by those who record it

    return {"columns": list(HARDWARE_COLUMNS), "link_fields": list(LINK_FIELDS),
            "link_statuses": [status.value for status in RobotStatus]}


def link_rows(result: Any, counters: Any) -> np.ndarray:
    """(R, len(LINK_FIELDS)) float64: each robot's status code (its place in ``link_statuses``) and
    health flags after a cycle (a :class:`~firmware_protocol.host.link.CycleResult`), then the link's
    counters (a :class:`~firmware_protocol.host.counters.LinkCounters`)."""
    from firmware_protocol.host.robot_state import RobotStatus

    codes = {status: code for code, status in enumerate(RobotStatus)}
    shared = [float(counters.dropped_total if name == "dropped" else getattr(counters, name)) for name in LINK_FIELDS[2:]]
    rows = np.empty((len(result.status), len(LINK_FIELDS)))
    rows[:, 0] = [codes[status] for status in result.status]
    rows[:, 1] = np.asarray(result.health, dtype=np.float64)
    rows[:, 2:] = shared
    return rows


class HostClock:
    """The link's monotonic seconds as the host's wall clock (s since the Unix epoch), offset taken once,
    so a recording's times are both placed in the world and never run backwards within a run."""

    def __init__(self) -> None:
        self.offset_s = time.time() - time.monotonic()

    def __call__(self, monotonic_s: float) -> float:
        """The wall-clock time of a :func:`time.monotonic` reading (a cycle's ``started_s``)."""
        return monotonic_s + self.offset_s
