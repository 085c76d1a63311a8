"""A run as the log formats see it: a :class:`Scene` that holds for the whole run, and its :class:`StepRows`.

Both the MCAP export (from a recording) and the live view (from a running simulator or link)
produce these; the message builders (:mod:`colony.logs.foxglove_messages`,
:mod:`colony.logs.ros2_messages`) read only these, and the content both kinds of message share
(scan angles, orientations, the occupancy grid, diagnostics) is computed here once.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from colony.errors import ConfigError
from colony.logs import topics
from colony.logs.link_view import LINK_FIELDS
from colony.sim.robot import RobotSpec
from colony.sim.world import World

__all__ = [
    "Diagnostic", "OdomPlacement", "Scene", "StepRows", "diagnostics", "occupancy", "odom_placements", "quaternion",
]

OCCUPIED = 100
"""An occupied cell's value in the occupancy grid (ROS's convention: 0 free, 100 occupied)."""

_OK, _WARN, _ERROR = 0, 1, 2
_WARNING_STATUSES = frozenset({"stale", "rejoined", "unknown"})


@dataclass(frozen=True, slots=True)
class Scene:
    """What holds for a whole run.

    Attributes:
        robot_ids: the robots, in the row order of every :class:`StepRows`.
        spec: the robots' parameters (sensor angles, range).
        world: the map (the occupancy grid), or None where there is none (physical robots).
        metres_per_unit: how long a world unit is, m (1 in simulation; ``cell_mm / 1000`` on robots).
        dead_reckoned: poses are integrated from odometry, each in its robot's odom frame (robots),
            not the true poses on the map (simulation).
        link_statuses: the link statuses by code (robots), or empty where there is no link.
        start_poses: per robot (dead-reckoned), ``(x, y, heading)`` (world units, radians) where it was
            placed on the map, or None where that is not known; empty: none is known. A robot's odom
            frame is there if it stood still until its first odometry reading
            (:class:`~colony.logs.odometry.OdomStart`).
    """

    robot_ids: tuple[int, ...]
    spec: RobotSpec = field(default_factory=RobotSpec)
    world: World | None = None
    metres_per_unit: float = 1.0
    dead_reckoned: bool = False
    link_statuses: tuple[str, ...] = ()
    start_poses: tuple[tuple[float, float, float] | None, ...] = ()

    def __post_init__(self) -> None:
        if not self.robot_ids or len(set(self.robot_ids)) != len(self.robot_ids):
            raise ConfigError(f"a scene needs distinct robot ids; got {self.robot_ids!r}")
        if not (np.isfinite(self.metres_per_unit) and self.metres_per_unit > 0):
            raise ConfigError(f"metres_per_unit must be a positive number of metres; got {self.metres_per_unit!r}")
        if self.start_poses:
            if not self.dead_reckoned:
                raise ConfigError("start_poses place dead-reckoned robots' odom frames; a scene of true poses has none")
            if len(self.start_poses) != len(self.robot_ids):
                raise ConfigError(f"start_poses lists {len(self.start_poses)} poses for {len(self.robot_ids)} robots; "
                                  "give one per robot (None where it is not known)")
            for robot, pose in zip(self.robot_ids, self.start_poses):
                if pose is not None and (len(pose) != 3 or not np.isfinite(np.asarray(pose, dtype=float)).all()):
                    raise ConfigError(f"robot {robot}'s start pose must be x, y, heading (3 finite numbers); "
                                      f"got {pose!r}")

    @property
    def placed(self) -> bool:
        """Whether some robot's start pose is known, so ``/tf_static`` may place its odom frame on the map."""
        return any(pose is not None for pose in self.start_poses)

    @property
    def has_link(self) -> bool:
        """Whether the run had a link to robots, so diagnostics are told."""
        return bool(self.link_statuses)

    def scan_angles(self) -> tuple[float, float, float]:
        """(first, last, increment) of a scan's rays, radians counter-clockwise from ahead (REP 103)."""
        angles = self.spec.sensor_angles
        increment = float(angles[1] - angles[0]) if len(angles) > 1 else 0.0
        return float(angles[0]), float(angles[-1]), increment


@dataclass(frozen=True, slots=True, eq=False)
class StepRows:
    """One step of every robot, in :attr:`Scene.robot_ids` order.

    Attributes:
        time_ns: when, ns since the Unix epoch (simulation: ``step * dt`` from 0).
        step: the step index.
        ranges: (R, S) float32 range readings, world units, NaN where not valid.
        speeds: (R, 2) float32 commanded wheel speeds (left, right), world units per second.
        poses: (R, 3) float64 ``x, y, heading`` (world units, radians), or None.
        link: (R, len(LINK_FIELDS)) float64 the link's view (robots), or None.
        placed: the robots (indices into :attr:`Scene.robot_ids`) whose odom frame this step places
            at their start pose on the map: their first odometry reading, taken standing still.
    """

    time_ns: int
    step: int
    ranges: np.ndarray
    speeds: np.ndarray
    poses: np.ndarray | None = None
    link: np.ndarray | None = None
    placed: tuple[int, ...] = ()


@dataclass(frozen=True, slots=True)
class OdomPlacement:
    """A robot's ``map`` -> ``robot_<id>/odom`` transform: its start pose, metres and radians (REP 105)."""

    time_ns: int
    parent: str
    child: str
    x_m: float
    y_m: float
    heading: float


def odom_placements(scene: Scene, placed: tuple[int, ...], time_ns: int) -> list[OdomPlacement]:
    """The transforms of the ``placed`` robots (indices into ``scene.robot_ids``) stamped ``time_ns``."""
    out = []
    for i in placed:
        pose = scene.start_poses[i]
        if pose is None:
            raise ConfigError(f"robot {scene.robot_ids[i]} has no start pose to place its odom frame at")
        x, y, heading = pose
        out.append(OdomPlacement(time_ns, topics.MAP_FRAME, topics.odom_frame(scene.robot_ids[i]),
                                 float(x) * scene.metres_per_unit, float(y) * scene.metres_per_unit, float(heading)))
    return out


def quaternion(heading: float) -> tuple[float, float, float, float]:
    """(x, y, z, w) of a rotation by ``heading`` radians about +z."""
    return 0.0, 0.0, float(np.sin(heading / 2.0)), float(np.cos(heading / 2.0))


def occupancy(world: World) -> np.ndarray:
    """(rows * cols,) uint8: 0 free, :data:`OCCUPIED` solid, row-major from the world's lower-left
    corner (row 0 the bottom, as both Foxglove's Grid and ROS's OccupancyGrid read it)."""
    return np.where(np.asarray(world.solid), OCCUPIED, 0).astype(np.uint8).ravel()


@dataclass(frozen=True, slots=True)
class Diagnostic:
    """One robot's diagnostic status (what ROS's ``diagnostic_msgs/DiagnosticStatus`` holds)."""

    level: int
    name: str
    message: str
    hardware_id: str
    values: tuple[tuple[str, str], ...]


def diagnostics(scene: Scene, link: np.ndarray) -> list[Diagnostic]:
    """Each robot's status from its ``link`` row: level OK (enabled, healthy), WARN (stale, rejoined,
    unknown, or a health warning) or ERROR (stopped, offline, rebooted, watchdog, fault, incompatible,
    or a motor fault), the status as its message, and every field as a key and value."""
    from firmware_protocol.wire.vocabulary import HealthFlags  # loaded only by those who drive robots

    out = []
    for robot, row in zip(scene.robot_ids, np.asarray(link)):
        code = int(row[0])
        status = scene.link_statuses[code] if 0 <= code < len(scene.link_statuses) else f"code {code}"
        health = HealthFlags(int(row[1]))
        level = _OK if status == "enabled" else _WARN if status in _WARNING_STATUSES else _ERROR
        if health & HealthFlags.MOTOR_FAULT:
            level = _ERROR
        elif health:
            level = max(level, _WARN)
        names = ", ".join(str(flag.name) for flag in HealthFlags if health & flag)
        values = (("status", status), ("health", names or "ok"),
                  *((name, str(int(value))) for name, value in zip(LINK_FIELDS[2:], row[2:])))
        out.append(Diagnostic(level, f"robot_{robot}", status + (f" ({names})" if names else ""), str(robot), values))
    return out

