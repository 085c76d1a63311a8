"""``firmware_protocol.link``, the documented import path of :class:`Link` (code in :mod:`firmware_protocol.host.link`)."""

from firmware_protocol.host.link import Link
from firmware_protocol.host.robot_state import RobotStatus
from firmware_protocol.host.session import CycleResult

__all__ = ["CycleResult", "Link", "RobotStatus"]
