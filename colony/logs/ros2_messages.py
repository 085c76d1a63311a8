"""A run's channels as ROS 2 messages (CDR, through mcap-ros2-support), the same content as
:mod:`colony.logs.foxglove_messages`: what ``ros2 bag`` and Foxglove read from an MCAP file."""

from __future__ import annotations

from collections.abc import Iterator
from typing import Any

import numpy as np

from colony.logs import topics
from colony.logs.steps import OdomPlacement, Scene, StepRows, diagnostics, occupancy, quaternion

__all__ = ["MESSAGE_DEFINITIONS", "ros2_map", "ros2_messages", "ros2_placements"]

_SEP = "=" * 80 + "\n"
_TIME = "int32 sec\nuint32 nanosec\n"
_HEADER = "builtin_interfaces/Time stamp\nstring frame_id\n"
_POINT = "float64 x\nfloat64 y\nfloat64 z\n"
_QUATERNION = "float64 x\nfloat64 y\nfloat64 z\nfloat64 w\n"
_POSE = "geometry_msgs/Point position\ngeometry_msgs/Quaternion orientation\n"


def _definition(body: str, *parts: tuple[str, str]) -> str:
    """A message definition with those it depends on after it, as ROS 2's MCAP files carry them."""
    return body + "".join(f"{_SEP}MSG: {name}\n{text}" for name, text in parts)


_STD = (("std_msgs/Header", _HEADER), ("builtin_interfaces/Time", _TIME))
_POSE_PARTS = (("geometry_msgs/Pose", _POSE), ("geometry_msgs/Point", _POINT), ("geometry_msgs/Quaternion", _QUATERNION))

MESSAGE_DEFINITIONS: dict[str, str] = {
    "sensor_msgs/msg/LaserScan": _definition(
        "std_msgs/Header header\nfloat32 angle_min\nfloat32 angle_max\nfloat32 angle_increment\n"
        "float32 time_increment\nfloat32 scan_time\nfloat32 range_min\nfloat32 range_max\n"
        "float32[] ranges\nfloat32[] intensities\n", *_STD),
    "geometry_msgs/msg/PoseStamped": _definition("std_msgs/Header header\ngeometry_msgs/Pose pose\n",
                                                 *_STD, *_POSE_PARTS),
    "sensor_msgs/msg/JointState": _definition(
        "std_msgs/Header header\nstring[] name\nfloat64[] position\nfloat64[] velocity\nfloat64[] effort\n", *_STD),
    "tf2_msgs/msg/TFMessage": _definition(
        "geometry_msgs/TransformStamped[] transforms\n",
        ("geometry_msgs/TransformStamped", "std_msgs/Header header\nstring child_frame_id\n"
                                           "geometry_msgs/Transform transform\n"),
        *_STD,
        ("geometry_msgs/Transform", "geometry_msgs/Vector3 translation\ngeometry_msgs/Quaternion rotation\n"),
        ("geometry_msgs/Vector3", _POINT), ("geometry_msgs/Quaternion", _QUATERNION)),
    "nav_msgs/msg/OccupancyGrid": _definition(
        "std_msgs/Header header\nnav_msgs/MapMetaData info\nint8[] data\n", *_STD,
        ("nav_msgs/MapMetaData", "builtin_interfaces/Time map_load_time\nfloat32 resolution\nuint32 width\n"
                                 "uint32 height\ngeometry_msgs/Pose origin\n"), *_POSE_PARTS),
    "diagnostic_msgs/msg/DiagnosticArray": _definition(
        "std_msgs/Header header\ndiagnostic_msgs/DiagnosticStatus[] status\n", *_STD,
        ("diagnostic_msgs/DiagnosticStatus", "byte OK=0\nbyte WARN=1\nbyte ERROR=2\nbyte STALE=3\nbyte level\n"
                                             "string name\nstring message\nstring hardware_id\n"
                                             "diagnostic_msgs/KeyValue[] values\n"),
        ("diagnostic_msgs/KeyValue", "string key\nstring value\n")),
}
"""Every ROS 2 type a run's MCAP file holds, with the definitions it depends on."""


def _header(time_ns: int, frame: str) -> dict[str, Any]:
    return {"stamp": {"sec": time_ns // 10**9, "nanosec": time_ns % 10**9}, "frame_id": frame}


def _pose(x: float, y: float, heading: float) -> dict[str, Any]:
    qx, qy, qz, qw = quaternion(heading)
    return {"position": {"x": float(x), "y": float(y), "z": 0.0}, "orientation": {"x": qx, "y": qy, "z": qz, "w": qw}}


def ros2_map(scene: Scene, time_ns: int) -> tuple[str, str, dict[str, Any]] | None:
    """(topic, type, message) of the occupancy grid, or None where the scene has no world."""
    world = scene.world
    if world is None:
        return None
    return topics.MAP, "nav_msgs/msg/OccupancyGrid", {
        "header": _header(time_ns, topics.MAP_FRAME),
        "info": {"map_load_time": _header(time_ns, "")["stamp"], "resolution": world.cell_size * scene.metres_per_unit,
                 "width": world.cols, "height": world.rows, "origin": _pose(0.0, 0.0, 0.0)},
        "data": occupancy(world).astype(np.int8).tolist(),
    }


def ros2_placements(placements: list[OdomPlacement]) -> tuple[str, str, dict[str, Any]]:
    """(topic, type, message) of ``/tf_static``: every ``map`` -> odom transform placed so far, each
    stamped when it was placed (as tf2's static broadcaster sends all it holds)."""
    transforms = []
    for p in placements:
        pose = _pose(p.x_m, p.y_m, p.heading)
        transforms.append({"header": _header(p.time_ns, p.parent), "child_frame_id": p.child,
                           "transform": {"translation": pose["position"], "rotation": pose["orientation"]}})
    return topics.TF_STATIC, "tf2_msgs/msg/TFMessage", {"transforms": transforms}


def ros2_messages(scene: Scene, rows: StepRows) -> Iterator[tuple[str, str, dict[str, Any]]]:
    """(topic, type, message) of every channel of one step, as :class:`FoxgloveChannels.log` logs them."""
    t, scale = rows.time_ns, scene.metres_per_unit
    first, last, increment = scene.scan_angles()
    ranges = np.asarray(rows.ranges, dtype=np.float64) * scale
    speeds = np.asarray(rows.speeds, dtype=np.float64) * scale
    transforms = []
    for i, robot in enumerate(scene.robot_ids):
        yield topics.scan_topic(robot), "sensor_msgs/msg/LaserScan", {
            "header": _header(t, topics.base_frame(robot)), "angle_min": first, "angle_max": last,
            "angle_increment": increment, "time_increment": 0.0, "scan_time": 0.0, "range_min": 0.0,
            "range_max": scene.spec.max_range * scale, "ranges": ranges[i].tolist(), "intensities": [],
        }
        yield topics.wheels_topic(robot), "sensor_msgs/msg/JointState", {
            "header": _header(t, topics.base_frame(robot)), "name": list(topics.WHEEL_NAMES), "position": [],
            "velocity": speeds[i].tolist(), "effort": [],
        }
        if rows.poses is not None:
            x, y, heading = rows.poses[i]
            parent = topics.pose_frame(robot, scene.dead_reckoned)
            pose = _pose(x * scale, y * scale, heading)
            yield topics.pose_topic(robot, scene.dead_reckoned), "geometry_msgs/msg/PoseStamped", {
                "header": _header(t, parent), "pose": pose,
            }
            transforms.append({"header": _header(t, parent), "child_frame_id": topics.base_frame(robot),
                               "transform": {"translation": pose["position"], "rotation": pose["orientation"]}})
    if transforms:
        yield topics.TF, "tf2_msgs/msg/TFMessage", {"transforms": transforms}
    if scene.has_link and rows.link is not None:
        yield topics.DIAGNOSTICS, "diagnostic_msgs/msg/DiagnosticArray", {
            "header": _header(t, ""),
            "status": [{"level": d.level, "name": d.name, "message": d.message, "hardware_id": d.hardware_id,
                        "values": [{"key": k, "value": v} for k, v in d.values]} for d in diagnostics(scene, rows.link)],
        }
