"""The wires a mock colony serves, for back-to-back tests: unique CAN channels and host transports."""

from __future__ import annotations

import uuid

from firmware_protocol import CanTransport, SerialTransport
from firmware_protocol.mock import MockColony

WIRES = ("can", "can_fd", "serial", "serial_per_robot")
"""Every transport the mock serves: classic CAN, CAN FD, one shared pty, one pty per robot."""


def unique_channel() -> str:
    """Return a virtual CAN channel no other test uses (python-can's channels are process-global)."""
    return f"firmware-protocol-test-{uuid.uuid4().hex}"


# Duplicates colony.hardware.mock.serve on purpose: these tests must not import colony.
def open_wire(wire: str, mock: MockColony):
    """Serve ``mock`` on ``wire`` and return the host's transport to it."""
    if wire.startswith("can"):
        channel, fd = unique_channel(), wire == "can_fd"
        mock.serve_can(channel, fd=fd)
        return CanTransport(interface="virtual", channel=channel, fd=fd, robot_ids=mock.robot_ids)
    paths = mock.serve_serial(shared=wire == "serial")
    return SerialTransport(paths, robot_ids=mock.robot_ids)
