"""Mock robots with simulated physics: the protocol layer's MockColony around a SimPhysics."""

from __future__ import annotations

import uuid
from collections.abc import Iterable
from typing import Any

import numpy as np

from colony.errors import ConfigError
from colony.hardware.calibration import Calibration
from colony.hardware.physics import SimPhysics
from colony.sim.robot_model import RobotModel
from colony.sim.robot import RobotSpec
from colony.sim.swarm import random_poses
from colony.sim.world import World
from colony.sim.worldgen import make_world
from firmware_protocol import COLONY_ROBOT_IDS
from firmware_protocol.mock import FaultPlan, MockColony
from firmware_protocol.transport import CanTransport, SerialTransport, Transport

__all__ = ["mock_start_poses", "mock_world", "simulated_colony", "serve"]


def simulated_colony(
    world: str | World = "maze",
    *,
    robot_ids: Iterable[int] = COLONY_ROBOT_IDS,
    seed: int = 0,
    faults: FaultPlan | None = None,
    calibration: Calibration | None = None,
    spec: RobotSpec | None = None,
    watchdog_s: float = 0.1,
    poses: np.ndarray | None = None,
    robot_model: tuple[RobotModel, ...] | None = None,
    **mock_options: Any,
) -> MockColony:
    """A MockColony whose robots live in a world of the simulator (not yet serving).

    ``world`` is a generated world's name or a World; ``poses`` (R, 3) place the robots (default:
    random free poses from ``seed``); ``robot_model`` gives each robot its own actuators and sensors
    (:mod:`colony.hardware.mock_models`; default the simulator's ideal robot). Call :func:`serve`
    (or ``serve_can``/``serve_serial`` and ``start``) on the result; ``mock_options`` go to
    :class:`~firmware_protocol.mock.MockColony` (e.g. ``schema_hashes``).
    """
    ids = tuple(robot_ids)
    noise_seed = _streams(seed)[2]
    sim_world = mock_world(world, seed)
    physics = SimPhysics(
        sim_world,
        poses if poses is not None else mock_start_poses(sim_world, len(ids), seed),
        spec=spec,
        calibration=calibration,
        num_robots=len(ids),
        robot_model=robot_model,
        noise_rng=np.random.default_rng(noise_seed),
    )
    return MockColony(physics, robot_ids=ids, faults=faults, seed=seed, watchdog_s=watchdog_s, **mock_options)


def _streams(seed: int) -> list[np.random.SeedSequence]:
    """The mock's world, pose and sensor-noise streams (the third spawned after the two always drawn)."""
    return np.random.SeedSequence(seed).spawn(3)


def mock_world(world: str | World = "maze", seed: int = 0) -> World:
    """The world :func:`simulated_colony` puts its robots in: ``world`` itself, or the world of that
    name generated from ``seed`` (what a recording keeps as its map)."""
    if isinstance(world, World):
        return world
    return make_world(world, seed=np.random.default_rng(_streams(seed)[0]))


def mock_start_poses(world: World, num_robots: int, seed: int = 0) -> np.ndarray:
    """(R, 3) float64 where :func:`simulated_colony` places its robots in ``world`` (its :func:`mock_world`)
    when given no poses: random free poses from ``seed`` (what a recording keeps as ``start_poses``)."""
    return random_poses(world, num_robots, np.random.default_rng(_streams(seed)[1]))


def serve(mock: MockColony, wire: str, *, listeners: tuple = ()) -> Transport:
    """Serve ``mock`` on ``wire`` ("can": python-can virtual bus, "serial": one shared pty), start it,
    and return the host's transport to it."""
    if wire == "can":
        # Virtual channels are process-global, hence unique. Log writers read a channel number from the
        # name's trailing digits (BLF stores it in 16 bits), so it ends in a small one, as can0 does.
        channel = f"colony-mock-{uuid.uuid4().hex}-0"
        mock.serve_can(channel)
        mock.start()
        return CanTransport(interface="virtual", channel=channel, robot_ids=mock.robot_ids, listeners=listeners)
    if wire == "serial":
        ports = mock.serve_serial(shared=True)
        mock.start()
        return SerialTransport(ports, robot_ids=mock.robot_ids)
    raise ConfigError(f"wire must be 'can' or 'serial', got {wire!r}")
