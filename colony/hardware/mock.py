"""Mock robots with simulated physics: the protocol layer's MockColony around a SimPhysics."""

from __future__ import annotations

from collections.abc import Iterable

import numpy as np

from colony.hardware.calibration import Calibration
from colony.hardware.physics import SimPhysics
from colony.robot import RobotSpec
from colony.worldgen import make_world
from firmware_protocol import COLONY_ROBOT_IDS
from firmware_protocol.mock import FaultPlan, MockColony

__all__ = ["simulated_colony"]


def simulated_colony(
    world: str = "maze",
    *,
    robot_ids: Iterable[int] = COLONY_ROBOT_IDS,
    seed: int = 0,
    faults: FaultPlan | None = None,
    calibration: Calibration | None = None,
    spec: RobotSpec | None = None,
    watchdog_s: float = 0.1,
) -> MockColony:
    """A MockColony whose robots live in a generated world of the simulator (not yet serving).

    Call ``serve_can(channel)`` or ``serve_serial()`` and then ``start()`` on the result.
    """
    ids = tuple(robot_ids)
    world_seed, pose_seed = np.random.SeedSequence(seed).spawn(2)
    physics = SimPhysics(
        make_world(world, seed=np.random.default_rng(world_seed)),
        spec=spec,
        calibration=calibration,
        num_robots=len(ids),
        rng=np.random.default_rng(pose_seed),
    )
    return MockColony(physics, robot_ids=ids, faults=faults, seed=seed, watchdog_s=watchdog_s)
