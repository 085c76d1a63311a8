"""The channels of a run: topic and frame names, one table for the MCAP export and the live view."""

from __future__ import annotations

__all__ = ["DIAGNOSTICS", "MAP", "MAP_FRAME", "TF", "TF_STATIC", "WHEEL_NAMES", "base_frame", "odom_frame",
           "pose_frame", "pose_topic", "scan_topic", "wheels_topic"]

MAP = "/map"
TF = "/tf"
TF_STATIC = "/tf_static"
"""Each robot's ``map`` -> ``robot_<id>/odom`` transform, where the run knows where its odom frame is on the map."""
DIAGNOSTICS = "/diagnostics"
MAP_FRAME = "map"
WHEEL_NAMES = ("left_wheel", "right_wheel")
"""The joints of the wheel-speed messages; their velocity is the commanded ground speed, m/s."""


def scan_topic(robot: int) -> str:
    return f"/robot_{robot}/scan"


def pose_topic(robot: int, dead_reckoned: bool) -> str:
    """``/robot_<id>/pose`` (true, simulation) or ``/robot_<id>/pose_dead_reckoned`` (from odometry)."""
    return f"/robot_{robot}/pose_dead_reckoned" if dead_reckoned else f"/robot_{robot}/pose"


def wheels_topic(robot: int) -> str:
    return f"/robot_{robot}/wheel_speeds"


def base_frame(robot: int) -> str:
    """The robot's body frame: x forward, y left (REP 103); its scans' frame."""
    return f"robot_{robot}/base_link"


def odom_frame(robot: int) -> str:
    """The frame a robot's dead-reckoned pose is in: where it stood at its first odometry reading."""
    return f"robot_{robot}/odom"


def pose_frame(robot: int, dead_reckoned: bool) -> str:
    """The parent frame of a robot's pose: its odom frame (dead-reckoned) or the map (true)."""
    return odom_frame(robot) if dead_reckoned else MAP_FRAME
