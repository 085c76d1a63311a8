"""A run's channels in Foxglove's schemas (protobuf, through foxglove-sdk), for an MCAP file and the
live server alike: both log into a :class:`foxglove.Context` whose sinks are the file, the server or both."""

from __future__ import annotations

import json
from typing import Any

import numpy as np

from colony.errors import MissingExtraError
from colony.logs import topics
from colony.logs.steps import OdomPlacement, Scene, StepRows, diagnostics, occupancy, odom_placements, quaternion

__all__ = ["DIAGNOSTICS_SCHEMA", "FoxgloveChannels", "import_foxglove"]

DIAGNOSTICS_SCHEMA: dict[str, Any] = {
    "title": "colony.DiagnosticArray",
    "description": "The link's view of each robot, as ROS's diagnostic_msgs/DiagnosticArray (level 0 OK, 1 WARN, 2 ERROR)",
    "type": "object",
    "properties": {
        "timestamp": {"type": "object", "properties": {"sec": {"type": "integer"}, "nsec": {"type": "integer"}}},
        "status": {"type": "array", "items": {"type": "object", "properties": {
            "level": {"type": "integer"}, "name": {"type": "string"}, "message": {"type": "string"},
            "hardware_id": {"type": "string"},
            "values": {"type": "array", "items": {"type": "object", "properties": {
                "key": {"type": "string"}, "value": {"type": "string"}}}},
        }}},
    },
}
"""The JSON schema of ``/diagnostics`` (Foxglove has no diagnostics schema of its own)."""


def import_foxglove() -> Any:
    """foxglove-sdk, or a MissingExtraError that says how to install it."""
    try:
        import foxglove
    except ImportError as err:
        raise MissingExtraError(f"Foxglove output needs foxglove-sdk: pip install -e '.[logs]' from a colony "
                                f"checkout ({err})") from err
    return foxglove


class FoxgloveChannels:
    """The channels of :mod:`colony.logs.topics` in ``context``; :meth:`log_map` once, :meth:`log` each step
    (:meth:`log_placements` again for a client that joins late)."""

    def __init__(self, scene: Scene, context: Any) -> None:
        import_foxglove()
        from foxglove import Channel, Schema
        from foxglove import channels as fc

        self.scene = scene
        ids = scene.robot_ids
        self._scans = [fc.LaserScanChannel(topics.scan_topic(r), context=context) for r in ids]
        self._poses = [fc.PoseInFrameChannel(topics.pose_topic(r, scene.dead_reckoned), context=context) for r in ids]
        self._wheels = [fc.JointStatesChannel(topics.wheels_topic(r), context=context) for r in ids]
        self._tf = fc.FrameTransformsChannel(topics.TF, context=context)
        self._map = fc.GridChannel(topics.MAP, context=context) if scene.world is not None else None
        self._tf_static = fc.FrameTransformsChannel(topics.TF_STATIC, context=context) if scene.placed else None
        self._placements: list[OdomPlacement] = []
        self._diagnostics = Channel(
            topics.DIAGNOSTICS, message_encoding="json", context=context,
            schema=Schema(name="colony.DiagnosticArray", encoding="jsonschema",
                          data=json.dumps(DIAGNOSTICS_SCHEMA).encode()),
        ) if scene.has_link else None

    def log_map(self, time_ns: int) -> None:
        """The occupancy grid on ``/map`` (nothing where the scene has no world)."""
        from foxglove.messages import Grid, PackedElementField, PackedElementFieldNumericType, Pose, Vector2

        world = self.scene.world
        if self._map is None or world is None:
            return
        size = world.cell_size * self.scene.metres_per_unit
        self._map.log(Grid(
            timestamp=_stamp(time_ns), frame_id=topics.MAP_FRAME, pose=_pose(0.0, 0.0, 0.0),
            column_count=world.cols, cell_size=Vector2(x=size, y=size), row_stride=world.cols, cell_stride=1,
            fields=[PackedElementField(name="occupancy", offset=0, type=PackedElementFieldNumericType.Uint8)],
            data=occupancy(world).tobytes(),
        ), log_time=time_ns)

    def log_placements(self) -> int:
        """Every ``map`` -> odom transform placed so far on ``/tf_static``, each as of when it was placed
        (one message, or none); returns the messages logged."""
        from foxglove.messages import FrameTransform, FrameTransforms

        if self._tf_static is None or not self._placements:
            return 0
        self._tf_static.log(FrameTransforms(transforms=[
            FrameTransform(timestamp=_stamp(p.time_ns), parent_frame_id=p.parent, child_frame_id=p.child,
                           translation=_position(p.x_m, p.y_m), rotation=_orientation(p.heading))
            for p in self._placements]), log_time=max(p.time_ns for p in self._placements))
        return 1

    def log(self, rows: StepRows) -> int:
        """Every robot's scan, pose, wheel speeds and transform of one step, the diagnostics, and the
        odom frames the step places on the map; returns the messages logged."""
        from foxglove.messages import (
            FrameTransform, FrameTransforms, JointState, JointStates, LaserScan, Pose, PoseInFrame,
        )

        scene, t = self.scene, rows.time_ns
        stamp = _stamp(t)
        count = 0
        if rows.placed:
            self._placements.extend(odom_placements(scene, rows.placed, t))
            count += self.log_placements()
        first, last, _ = scene.scan_angles()
        scale = scene.metres_per_unit
        ranges = np.asarray(rows.ranges, dtype=np.float64) * scale
        speeds = np.asarray(rows.speeds, dtype=np.float64) * scale
        transforms = []
        count += 2 * len(scene.robot_ids)
        for i, robot in enumerate(scene.robot_ids):
            self._scans[i].log(LaserScan(timestamp=stamp, frame_id=topics.base_frame(robot), pose=_pose(0.0, 0.0, 0.0),
                                         start_angle=first, end_angle=last, ranges=ranges[i].tolist()), log_time=t)
            self._wheels[i].log(JointStates(timestamp=stamp, joints=[
                JointState(name=name, velocity=float(v)) for name, v in zip(topics.WHEEL_NAMES, speeds[i])
            ]), log_time=t)
            if rows.poses is not None:
                x, y, heading = rows.poses[i]
                parent = topics.pose_frame(robot, scene.dead_reckoned)
                position, orientation = _position(x * scale, y * scale), _orientation(heading)
                self._poses[i].log(PoseInFrame(timestamp=stamp, frame_id=parent,
                                               pose=Pose(position=position, orientation=orientation)), log_time=t)
                transforms.append(FrameTransform(timestamp=stamp, parent_frame_id=parent,
                                                 child_frame_id=topics.base_frame(robot),
                                                 translation=position, rotation=orientation))
        if transforms:
            self._tf.log(FrameTransforms(transforms=transforms), log_time=t)
            count += len(transforms) + 1
        if self._diagnostics is not None and rows.link is not None:
            count += 1
            self._diagnostics.log({
                "timestamp": {"sec": t // 10**9, "nsec": t % 10**9},
                "status": [{"level": d.level, "name": d.name, "message": d.message, "hardware_id": d.hardware_id,
                            "values": [{"key": k, "value": v} for k, v in d.values]}
                           for d in diagnostics(scene, rows.link)],
            }, log_time=t)
        return count


def _stamp(time_ns: int) -> Any:
    from foxglove.messages import Timestamp

    return Timestamp(sec=time_ns // 10**9, nsec=time_ns % 10**9)


def _position(x: float, y: float) -> Any:
    from foxglove.messages import Vector3

    return Vector3(x=float(x), y=float(y), z=0.0)


def _orientation(heading: float) -> Any:
    from foxglove.messages import Quaternion

    qx, qy, qz, qw = quaternion(heading)
    return Quaternion(x=qx, y=qy, z=qz, w=qw)


def _pose(x: float, y: float, heading: float) -> Any:
    from foxglove.messages import Pose

    return Pose(position=_position(x, y), orientation=_orientation(heading))
