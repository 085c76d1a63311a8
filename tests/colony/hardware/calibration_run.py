"""The calibration routine run on mock robot physics without a link: the rows a collection run records.

Each cycle the robots report (ranges, odometry), the row keeps that report and the action chosen on
it, and the physics then moves on the command the cycle sent, the previous row's action: as over
the link, where an action goes out with the next cycle.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from colony.hardware.arena import Arena
from colony.hardware.calibration import Calibration
from colony.hardware.physics import SimPhysics
from colony.hardware.routine import calibration_routine
from colony.learning.dataset import DatasetWriter
from colony.sim.robot import RobotSpec
from colony.sim.robot_model import RobotModel

PERIOD_S = 0.02


def record_routine(path: Path, arena: Arena, models: tuple[RobotModel, ...], *, seed: int = 0,
                   cell_mm: float = 100.0) -> Path:
    """Write the routine's recording of ``len(models)`` robots (ids 1..R) to ``path``; returns it."""
    spec = RobotSpec(dt=PERIOD_S)
    routine = calibration_routine(PERIOD_S, wall_cells=arena.wall_ahead, radius=spec.radius)
    script = routine.speeds()
    n = len(models)
    calibration = Calibration(cell_mm)
    physics = SimPhysics(arena.world, arena.poses(n), spec, calibration=calibration, robot_model=models,
                         noise_rng=np.random.default_rng(seed))
    meta = {"source": "hardware", "transport": "offline", "robot_ids": list(range(1, n + 1)), "rate_hz": 1 / PERIOD_S,
            "cell_mm": cell_mm, "seed": seed, "world": "offline", "controller": "routine:calibrate",
            "robot": {"dt": PERIOD_S}, "num_sensors": 7, "num_actions": 2, "columns": ["odometry"],
            "control_period_s": PERIOD_S, "routine": routine.to_json(), "arena": arena.to_json()}
    ids = np.arange(1, n + 1)
    sent = np.zeros((n, 2))
    with DatasetWriter(path, meta) as writer:
        for step in range(len(script) + 1):
            readings = calibration.ranges_from_mm(physics.ranges_mm(), spec)
            travel = physics.wheel_travel_mm().copy()
            action = np.tile(script[step] if step < len(script) else np.zeros(2), (n, 1)).astype(np.float32)
            writer.append(readings, action, ids, np.full(n, step), np.ones(n, bool), odometry=travel)
            physics.advance(calibration.speeds_to_mm_s(sent))
            sent = action
    return path
