"""Every message of an MCAP file decoded (mcap-ros2-support's decoder for ROS 2, Foxglove's protobuf
schemas from the file, JSON) and read into the same plain values whichever schema wrote it."""

from __future__ import annotations

import json
import math
from collections import defaultdict
from typing import Any

from mcap.reader import make_reader
from mcap_protobuf.decoder import DecoderFactory as ProtobufDecoders
from mcap_ros2.decoder import DecoderFactory as Ros2Decoders


class _Json:
    """A decoder factory for JSON channels (the diagnostics of the Foxglove variant)."""

    def decoder_for(self, message_encoding, schema):
        return (lambda data: json.loads(data)) if message_encoding == "json" else None


def read_mcap(path) -> tuple[dict[str, list[tuple[int, Any]]], dict[str, str], dict[str, dict[str, str]]]:
    """({topic: [(log time ns, plain values)]}, {topic: schema name}, the file's metadata records)."""
    messages: dict[str, list[tuple[int, Any]]] = defaultdict(list)
    schemas: dict[str, str] = {}
    with open(path, "rb") as handle:
        reader = make_reader(handle, decoder_factories=[Ros2Decoders(), ProtobufDecoders(), _Json()])
        for schema, channel, message, decoded in reader.iter_decoded_messages(log_time_order=False):
            schemas[channel.topic] = schema.name
            messages[channel.topic].append((message.log_time, plain(schema.name, decoded)))
        handle.seek(0)
        metadata = {record.name: dict(record.metadata) for record in make_reader(handle).iter_metadata()}
    return dict(messages), schemas, metadata


def _stamp(value) -> int:
    if hasattr(value, "nanosec"):  # builtin_interfaces/Time
        return value.sec * 10**9 + value.nanosec
    if isinstance(value, dict):
        return value["sec"] * 10**9 + value["nsec"]
    return value.seconds * 10**9 + value.nanos  # google.protobuf.Timestamp


def _yaw(q) -> float:
    assert q.x == 0 and q.y == 0
    return 2.0 * math.atan2(q.z, q.w)


def plain(schema: str, m: Any) -> dict[str, Any]:
    """The values a test compares, by kind of message."""
    if schema == "sensor_msgs/msg/LaserScan":
        return {"stamp": _stamp(m.header.stamp), "frame": m.header.frame_id, "first": m.angle_min,
                "last": m.angle_max, "increment": m.angle_increment, "ranges": list(m.ranges),
                "range_min": m.range_min, "range_max": m.range_max, "time_increment": m.time_increment,
                "scan_time": m.scan_time, "intensities": list(m.intensities)}
    if schema == "foxglove.LaserScan":
        assert (m.pose.position.x, m.pose.position.y, m.pose.position.z) == (0, 0, 0)  # at the robot's centre
        assert (m.pose.orientation.z, m.pose.orientation.w) == (0, 1) and not list(m.intensities)
        return {"stamp": _stamp(m.timestamp), "frame": m.frame_id, "first": m.start_angle, "last": m.end_angle,
                "ranges": list(m.ranges)}
    if schema == "sensor_msgs/msg/JointState":
        assert not list(m.position) and not list(m.effort)
        return {"stamp": _stamp(m.header.stamp), "frame": m.header.frame_id, "names": list(m.name),
                "velocity": list(m.velocity)}
    if schema == "foxglove.JointStates":
        return {"stamp": _stamp(m.timestamp), "names": [j.name for j in m.joints], "velocity": [j.velocity for j in m.joints]}
    if schema == "geometry_msgs/msg/PoseStamped":
        p = m.pose
        return {"stamp": _stamp(m.header.stamp), "frame": m.header.frame_id, "x": p.position.x, "y": p.position.y,
                "z": p.position.z, "heading": _yaw(p.orientation)}
    if schema == "foxglove.PoseInFrame":
        p = m.pose
        return {"stamp": _stamp(m.timestamp), "frame": m.frame_id, "x": p.position.x, "y": p.position.y,
                "z": p.position.z, "heading": _yaw(p.orientation)}
    if schema == "tf2_msgs/msg/TFMessage":
        return {"transforms": [(_stamp(t.header.stamp), t.header.frame_id, t.child_frame_id, t.transform.translation.x,
                                t.transform.translation.y, _yaw(t.transform.rotation)) for t in m.transforms]}
    if schema == "foxglove.FrameTransforms":
        return {"transforms": [(_stamp(t.timestamp), t.parent_frame_id, t.child_frame_id, t.translation.x,
                                t.translation.y, _yaw(t.rotation)) for t in m.transforms]}
    if schema == "nav_msgs/msg/OccupancyGrid":
        origin = m.info.origin
        assert (origin.position.x, origin.position.y, origin.position.z, origin.orientation.w) == (0, 0, 0, 1)
        assert _stamp(m.info.map_load_time) == _stamp(m.header.stamp)
        return {"stamp": _stamp(m.header.stamp), "frame": m.header.frame_id, "width": m.info.width,
                "height": m.info.height, "cell": m.info.resolution, "data": bytes(v & 0xFF for v in m.data)}
    if schema == "foxglove.Grid":
        assert m.cell_size.x == m.cell_size.y and m.cell_stride == 1 and m.row_stride == m.column_count
        assert [(f.name, f.offset, f.type) for f in m.fields] == [("occupancy", 0, 1)]  # UINT8
        assert (m.pose.position.x, m.pose.position.y, m.pose.position.z, m.pose.orientation.w) == (0, 0, 0, 1)
        return {"stamp": _stamp(m.timestamp), "frame": m.frame_id, "width": m.column_count,
                "height": len(m.data) // m.column_count, "cell": m.cell_size.x, "data": bytes(m.data)}
    if schema == "diagnostic_msgs/msg/DiagnosticArray":
        assert m.header.frame_id == ""
        return {"stamp": _stamp(m.header.stamp), "status": [
            (s.level, s.name, s.message, s.hardware_id, {v.key: v.value for v in s.values}) for s in m.status]}
    if schema == "colony.DiagnosticArray":
        return {"stamp": _stamp(m["timestamp"]), "status": [
            (s["level"], s["name"], s["message"], s["hardware_id"], {v["key"]: v["value"] for v in s["values"]})
            for s in m["status"]]}
    raise AssertionError(f"a message of an unexpected schema {schema!r}")
