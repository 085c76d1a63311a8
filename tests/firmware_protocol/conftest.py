"""Fixtures for the bridge tests: unique virtual CAN channels, mock colonies on every wire."""

from __future__ import annotations

import contextlib
import uuid

import pytest

from firmware_protocol import CanTransport, Link, LinkConfig, SerialTransport
from firmware_protocol.mock import MockColony

from constant_physics import ConstantPhysics

WIRES = ("can", "can_fd", "serial", "serial_per_robot")
"""Every transport the mock serves: classic CAN, CAN FD, one shared pty, one pty per robot."""


def unique_channel() -> str:
    """Return a virtual CAN channel no other test uses (python-can's channels are process-global)."""
    return f"firmware-protocol-test-{uuid.uuid4().hex}"


def open_wire(wire: str, mock: MockColony):
    """Serve ``mock`` on ``wire`` and return the host's transport to it."""
    if wire.startswith("can"):
        channel, fd = unique_channel(), wire == "can_fd"
        mock.serve_can(channel, fd=fd)
        return CanTransport(interface="virtual", channel=channel, fd=fd, robot_ids=mock.robot_ids)
    paths = mock.serve_serial(shared=wire == "serial")
    return SerialTransport(paths, robot_ids=mock.robot_ids)


@pytest.fixture(params=WIRES)
def wire(request) -> str:
    return request.param


@pytest.fixture
def colony():
    """Return ``make(wire, *, config=None, start=True, **mock_options) -> (mock, link)``; all stopped after."""
    stack = contextlib.ExitStack()

    def make(wire, *, config=None, start=True, physics=None, **options):
        mock = MockColony(physics or ConstantPhysics(), **options)
        stack.callback(mock.stop)
        transport = open_wire(wire, mock)
        stack.callback(transport.close)
        link = Link(transport, config or LinkConfig(period_s=None, deadline_s=0.5))
        stack.callback(link.stop)
        mock.start()
        if start:
            link.start()
        return mock, link

    with stack:
        yield make
