"""The simulator core as the physics of mock robots (``firmware_protocol.mock.physics.Physics``)."""

from __future__ import annotations

import threading

import numpy as np

from colony.errors import ConfigError
from colony.hardware.calibration import Calibration
from colony.sim.robot_model import RobotModel
from colony.sim.robot import RobotSpec
from colony.sim.swarm import Swarm, random_poses
from colony.sim.world import World

__all__ = ["SimPhysics"]


class SimPhysics:
    """R robots of a :class:`~colony.sim.swarm.Swarm`, seen in millimetres by the mock firmware.

    Wheel travel counts only motion that happened: a robot whose move is refused by a wall
    stalls, and its odometry does not advance, so odometry distance equals simulated distance.

    Args:
        world: the world the mock robots live in.
        poses: (R, 3) initial poses, or None for random free poses drawn from ``rng``.
        spec: robot parameters; its ``dt`` is the physics tick (default 0.02 s, 50 Hz).
        calibration: millimetres per world unit.
        num_robots: R when ``poses`` is None.
        rng: generator for random poses.
        robot_model: each robot's actuators, kinematics and sensors (one per robot, latency converted to
            ticks of ``spec.dt`` from its ``period_s``, or counting them without one), run by the simulator core; None: the ideal robot. Odometry counts the wheels'
            own motion, as encoders do.
        noise_rng: generator of the robot model's sensor noise keys (default seeded 0).
    """

    def __init__(
        self,
        world: World,
        poses: np.ndarray | None = None,
        spec: RobotSpec | None = None,
        *,
        calibration: Calibration | None = None,
        num_robots: int = 8,
        rng: np.random.Generator | None = None,
        robot_model: tuple[RobotModel, ...] | None = None,
        noise_rng: np.random.Generator | None = None,
    ) -> None:
        self.spec = spec if spec is not None else RobotSpec(dt=0.02)
        self.calibration = calibration if calibration is not None else Calibration()
        if poses is None:
            poses = random_poses(world, num_robots, rng if rng is not None else np.random.default_rng(0))
        if robot_model is not None and len(robot_model) != len(poses):
            raise ConfigError(f"robot_model lists {len(robot_model)} models for {len(poses)} robots; give one per robot")
        self.swarm = Swarm(world, poses, self.spec, robot_model=robot_model,
                           rng=noise_rng if noise_rng is not None else np.random.default_rng(0))
        self.dt_s = self.spec.dt
        self._lock = threading.Lock()
        self._travel_mm = np.zeros((self.swarm.num_robots, 2))
        self._ranges_mm = self.calibration.ranges_to_mm(self.swarm.sense())
        self.distance = np.zeros(self.swarm.num_robots)

    @property
    def num_robots(self) -> int:
        """Number of robots R."""
        return self.swarm.num_robots

    def advance(self, speeds_mm_s: np.ndarray) -> None:
        """Apply (R, 2) wheel speeds in mm/s for one tick of ``dt_s``."""
        limit = self.spec.max_wheel_speed
        speeds = np.clip(np.asarray(speeds_mm_s, dtype=np.float64) / self.calibration.cell_mm, -limit, limit)
        with self._lock:
            travelled = self.swarm.step(speeds)
            state = self.swarm.model_state
            if state is not None:  # the wheels turn as the model's motors make them
                speeds = np.clip(state.wheels, -limit, limit)
            # The wheels turn unless the move was refused (a wall ahead): a pivot in place turns them too.
            refused = (travelled == 0.0) & (speeds.sum(axis=1) != 0.0)
            moved = ~refused[:, None]
            self._travel_mm = self._travel_mm + np.where(moved, speeds * self.dt_s * self.calibration.cell_mm, 0.0)
            self.distance = self.distance + travelled
            self._ranges_mm = self.calibration.ranges_to_mm(self.swarm.sense())

    def ranges_mm(self) -> np.ndarray:
        """(R, 7) float32 range readings at the current poses, mm."""
        return self._ranges_mm

    def wheel_travel_mm(self) -> np.ndarray:
        """(R, 2) float64 cumulative wheel travel (left, right) since creation, mm."""
        return self._travel_mm

    def poses(self) -> np.ndarray:
        """(R, 3) current poses in world units (for tests and pictures)."""
        with self._lock:
            return self.swarm.poses.copy()
