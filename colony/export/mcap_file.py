"""A recording (``.cds``) as an MCAP file that Foxglove and ROS 2's tools open.

:func:`recording_scene` and :func:`recording_steps` read a :class:`~colony.learning.dataset.Dataset`
as :mod:`colony.logs` sees a run; :func:`write_mcap` writes it with Foxglove's schemas (protobuf,
the default) or ROS 2's message types (CDR). The channels are in :mod:`colony.logs`. Timeline:
a simulated recording's step k is at ``k * dt`` s from the epoch's start; a robot recording's
rows carry the host's clock (format 4), and an older one's step k is placed at ``k / rate_hz``.
The recording's metadata is in the file's ``colony`` metadata record (JSON under ``recording``).
``/map`` holds the map the recording keeps (:func:`recorded_world`): a simulated run's, the mock
robots' (``collect_from_robots.py --mock``) or a calibration arena's; a run on robots elsewhere has none.
``/tf_static`` places each robot's odom frame on the map (``map`` -> ``robot_<id>/odom``, REP 105) where the
recording knows its start pose (:func:`recorded_start_poses`) and the robot stood still until its first
odometry reading (:class:`~colony.logs.odometry.OdomStart`); elsewhere none is invented (:func:`placement_note`).
"""

from __future__ import annotations

import json
import os
from collections.abc import Iterator
from dataclasses import fields
from pathlib import Path
from typing import Any

import numpy as np

from colony.errors import ConfigError, DatasetError, MissingExtraError
from colony.learning.dataset import Dataset
from colony.logs.link_view import LINK_FIELDS
from colony.logs.odometry import DeadReckoning, OdomStart
from colony.logs.steps import Scene, StepRows
from colony.sim.robot import RobotSpec
from colony.sim.world import World

__all__ = ["SCHEMAS", "map_note", "placement_note", "recorded_start_poses", "recorded_world", "recording_scene",
           "recording_steps", "timeline_note", "write_mcap"]

SCHEMAS = ("foxglove", "ros2")
"""``foxglove``: Foxglove's protobuf schemas (foxglove-sdk); ``ros2``: ROS 2 message types in CDR."""


def _spec(metadata: dict[str, Any]) -> RobotSpec:
    robot = metadata.get("robot")
    if not isinstance(robot, dict):
        return RobotSpec()
    known = {f.name for f in fields(RobotSpec)}
    try:
        return RobotSpec(**{k: v for k, v in robot.items() if k in known})
    except (TypeError, ValueError) as err:
        raise DatasetError(f"the recording's robot parameters are not valid: {err}") from err


def _hardware(dataset: Dataset) -> bool:
    return dataset.metadata.get("source") == "hardware"


def _cell_mm(dataset: Dataset) -> float:
    value = dataset.metadata.get("cell_mm")
    if not isinstance(value, (int, float)) or not value > 0:
        raise DatasetError(f"a robot recording needs cell_mm (mm per world unit) in its metadata; got {value!r}")
    return float(value)


def recording_scene(dataset: Dataset) -> Scene:
    """What holds for the whole recording: its robots (ids in order), sensors, map and unit."""
    metadata = dict(dataset.metadata)
    if len(dataset) == 0:
        raise ConfigError("the recording has no rows: nothing to export")
    if "parts" in metadata:
        raise ConfigError("an MCAP export takes one recording, not several concatenated")
    world = recorded_world(metadata)
    hardware = _hardware(dataset)
    statuses = tuple(metadata.get("link_statuses", ())) if dataset.link is not None else ()
    robot_ids = tuple(int(r) for r in np.unique(dataset.robot))
    return Scene(
        robot_ids=robot_ids,
        spec=_spec(metadata), world=world,
        metres_per_unit=_cell_mm(dataset) / 1000.0 if hardware else 1.0,
        dead_reckoned=hardware, link_statuses=statuses,
        start_poses=recorded_start_poses(metadata, robot_ids) if hardware else (),
    )


def recorded_start_poses(metadata: dict[str, Any], robot_ids: tuple[int, ...]) -> tuple[
        tuple[float, float, float] | None, ...]:
    """Where each of ``robot_ids`` was placed, ``(x, y, heading)`` (cells, radians): the recording's
    ``start_poses`` (mock robots), else its calibration arena's start (every robot starts there); empty
    when it keeps neither, None for a robot it does not name.

    Raises:
        DatasetError: ``start_poses`` or the arena is damaged.
    """
    poses = metadata.get("start_poses")
    if poses is not None:
        if not isinstance(poses, dict):
            raise DatasetError(f"the recording's start_poses must map robot ids to [x, y, heading]; got {poses!r}")
        out: list[tuple[float, float, float] | None] = []
        for robot in robot_ids:
            pose = poses.get(str(robot))
            if pose is not None and not (isinstance(pose, list) and len(pose) == 3 and all(
                    isinstance(v, (int, float)) and not isinstance(v, bool) and np.isfinite(v) for v in pose)):
                raise DatasetError(f"robot {robot}'s start pose in the recording must be [x, y, heading], "
                                   f"three finite numbers; got {pose!r}: the recording's metadata is damaged")
            out.append(None if pose is None else (float(pose[0]), float(pose[1]), float(pose[2])))
        return tuple(out)
    if "arena" in metadata:
        from colony.hardware.arena import Arena

        try:
            start = Arena.from_json(metadata["arena"], "the recording's arena").start
        except ConfigError as err:
            raise DatasetError(f"{err}; the recording's metadata is damaged") from err
        return tuple(start for _ in robot_ids)
    return ()


def recorded_world(metadata: dict[str, Any]) -> World | None:
    """The map a recording says its robots ran in: its ``world_map`` (a simulated run, mock robots), else
    the ``arena`` of a calibration routine; None when it keeps none (robots elsewhere)."""
    if isinstance(metadata.get("world_map"), str):
        return World.from_text(metadata["world_map"], cell_size=float(metadata.get("cell_size", 1.0)),
                               name=str(metadata.get("world", "recorded")))
    if "arena" in metadata:
        from colony.hardware.arena import Arena

        try:
            return Arena.from_json(metadata["arena"], "the recording's arena").world
        except ConfigError as err:
            raise DatasetError(f"{err}; the recording's metadata is damaged") from err
    return None


def map_note(dataset: Dataset) -> str | None:
    """What the export says when the recording keeps no map, so ``/map`` is not written."""
    if recorded_world(dict(dataset.metadata)) is not None:
        return None
    return (f"the recording keeps no map (world {dataset.metadata.get('world', 'unknown')!r}): the export has no /map; "
            "each robot's dead-reckoned pose is in its own odom frame")


def placement_note(dataset: Dataset) -> str | None:
    """What the export says of a robot recording whose robots' odom frames it does not all place on the
    map (no ``/tf_static`` transform for them), None where it places every one (or the poses are true)."""
    if not _hardware(dataset):
        return None
    scene = recording_scene(dataset)
    keep = "each robot's dead-reckoned pose stays in its own odom frame"
    keep += ", apart from /map" if scene.world is not None else ""
    if not scene.placed:
        return (f"the recording (format version {dataset.metadata.get('format_version')}) keeps no start poses: "
                f"the export writes no transform from map to any robot's odom frame (no /tf_static); {keep}")
    placed = {i for rows in recording_steps(dataset, scene) for i in rows.placed}
    missing = [robot for i, robot in enumerate(scene.robot_ids) if i not in placed]
    if not missing:
        return None
    many = len(missing) > 1
    return (f"robot{'s' if many else ''} {', '.join(map(str, missing))}: no start pose recorded, no odometry, or "
            f"commanded to move before the first odometry reading (the odom frame is not where the robot was "
            f"placed): no /tf_static transform for {'them' if many else 'it'}; {keep}")


def timeline_note(dataset: Dataset) -> str | None:
    """What the export says of a recording's timeline when it is not the host's clock or ``step * dt``."""
    if _hardware(dataset) and dataset.times is None:
        return (f"the recording (format version {dataset.metadata.get('format_version')}) has no host times: "
                f"step k is placed at k / rate_hz ({dataset.metadata.get('rate_hz')} Hz) from the epoch's start")
    return None


def _times_s(dataset: Dataset, spec: RobotSpec) -> np.ndarray:
    """(R,) each row's time, s since the epoch (see the module docstring)."""
    if not _hardware(dataset):
        return dataset.step * spec.dt
    if dataset.times is not None:
        return dataset.times
    rate = dataset.metadata.get("rate_hz")
    if not isinstance(rate, (int, float)) or not rate > 0:
        raise DatasetError(f"a robot recording without host times needs rate_hz in its metadata; got {rate!r}")
    return dataset.step / float(rate)


def recording_steps(dataset: Dataset, scene: Scene) -> Iterator[StepRows]:
    """The recording's steps in order, every robot of ``scene`` in each (NaN where a robot has no row).

    Raises:
        DatasetError: at once, before any step: the metadata lacks what the timeline needs.
    """
    return _steps(dataset, scene, _times_s(dataset, scene.spec))


def _steps(dataset: Dataset, scene: Scene, times_s: np.ndarray) -> Iterator[StepRows]:
    order = np.lexsort((dataset.robot, dataset.step))
    steps = dataset.step[order]
    starts = np.flatnonzero(np.r_[True, steps[1:] != steps[:-1]])
    column = {robot: i for i, robot in enumerate(scene.robot_ids)}
    n = len(scene.robot_ids)
    reckoning = None
    if scene.dead_reckoned and dataset.odometry is not None:
        cell_mm = scene.metres_per_unit * 1000.0
        reckoning = DeadReckoning(n, wheel_base=scene.spec.wheel_base, mm_per_unit=cell_mm,
                                  max_speed_mm_s=scene.spec.max_wheel_speed * cell_mm)
    poses = dataset.poses if not scene.dead_reckoned else None
    start = None
    if scene.placed and dataset.odometry is not None:
        start = OdomStart(np.array([pose is not None for pose in scene.start_poses]))
    for rows in np.split(order, starts[1:]):
        at = np.array([column[int(r)] for r in dataset.robot[rows]])

        def spread(values: np.ndarray, width: int) -> np.ndarray:
            out = np.full((n, width), np.nan, dtype=values.dtype if values.dtype.kind == "f" else np.float64)
            out[at] = values[rows].reshape(len(rows), width)
            return out

        time_s = float(times_s[rows[0]])
        step_poses = spread(poses, 3) if poses is not None else None
        speeds = spread(dataset.actions, dataset.actions.shape[1])
        placed: tuple[int, ...] = ()
        if dataset.odometry is not None:
            travel = spread(dataset.odometry, 2)
            if reckoning is not None:
                step_poses = reckoning.update(travel, time_s)
            if start is not None:
                placed = start.placed(travel)
                start.commanded(speeds)
        yield StepRows(
            time_ns=int(round(time_s * 1e9)), step=int(dataset.step[rows[0]]),
            ranges=spread(dataset.observations, dataset.observations.shape[1]),
            speeds=speeds, poses=step_poses,
            link=spread(dataset.link, len(LINK_FIELDS)) if dataset.link is not None else None, placed=placed,
        )


def write_mcap(dataset: Dataset, path: str | os.PathLike[str], *, schema: str = "foxglove") -> int:
    """Write ``dataset`` as an MCAP file at ``path`` (replacing it) in ``schema`` (:data:`SCHEMAS`);
    returns the messages written.

    Raises:
        MissingExtraError: foxglove-sdk (``foxglove``) or mcap-ros2-support (``ros2``) is not installed.
        ConfigError: an unknown schema, or nothing to export.
    """
    if schema not in SCHEMAS:
        raise ConfigError(f"unknown MCAP schema {schema!r}; choose one of {', '.join(SCHEMAS)}")
    scene = recording_scene(dataset)
    steps = recording_steps(dataset, scene)
    metadata = {"recording": json.dumps(dict(dataset.metadata), sort_keys=True)}
    if schema == "foxglove":
        return _write_foxglove(scene, steps, Path(path), metadata)
    return _write_ros2(scene, steps, Path(path), metadata)


def _write_foxglove(scene: Scene, steps: Iterator[StepRows], path: Path, metadata: dict[str, str]) -> int:
    from colony.logs.foxglove_messages import FoxgloveChannels, import_foxglove

    foxglove = import_foxglove()
    context = foxglove.Context()
    writer = foxglove.open_mcap(str(path), allow_overwrite=True, context=context)
    count = 0
    try:
        channels = FoxgloveChannels(scene, context)
        writer.write_metadata("colony", metadata)
        for index, rows in enumerate(steps):
            if index == 0 and scene.world is not None:
                channels.log_map(rows.time_ns)
                count += 1
            count += channels.log(rows)
    finally:
        writer.close()
    return count


def _write_ros2(scene: Scene, steps: Iterator[StepRows], path: Path, metadata: dict[str, str]) -> int:
    try:
        from mcap_ros2.writer import Writer
    except ImportError as err:
        raise MissingExtraError(f"ROS 2 MCAP output needs mcap-ros2-support: pip install -e '.[logs]' from a colony "
                                f"checkout ({err})") from err
    from colony.logs.ros2_messages import MESSAGE_DEFINITIONS, ros2_map, ros2_messages, ros2_placements
    from colony.logs.steps import odom_placements

    count = 0
    placements = []
    with open(path, "wb") as handle:
        writer = Writer(handle)
        schemas = {name: writer.register_msgdef(name, text) for name, text in MESSAGE_DEFINITIONS.items()}
        writer.add_metadata("colony", metadata)
        for index, rows in enumerate(steps):
            messages = list(ros2_messages(scene, rows))
            if index == 0 and (grid := ros2_map(scene, rows.time_ns)) is not None:
                messages.insert(0, grid)
            if rows.placed:
                placements.extend(odom_placements(scene, rows.placed, rows.time_ns))
                messages.insert(0, ros2_placements(placements))
            for topic, kind, message in messages:
                writer.write_message(topic, schemas[kind], message, log_time=rows.time_ns, publish_time=rows.time_ns)
                count += 1
        writer.finish()
    return count
