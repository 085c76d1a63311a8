"""Fixtures for the bridge tests: mock colonies on every wire and both firmwares, stopped after each test."""

from __future__ import annotations

import contextlib

import pytest

from firmware_protocol import Link, LinkConfig
from firmware_protocol.mock import MockColony

from constant_physics import ConstantPhysics
from firmwares import c_firmware_library, firmware  # noqa: F401 - fixtures
from wires import WIRES, open_wire


@pytest.fixture(params=WIRES)
def wire(request) -> str:
    return request.param


@pytest.fixture
def colony(firmware):
    """Return ``make(wire, *, config=None, start=True, **mock_options) -> (mock, link)``; all stopped after.

    Every test that uses it runs on both firmwares (``firmware`` is a parametrised fixture).
    """
    stack = contextlib.ExitStack()

    def make(wire, *, config=None, start=True, physics=None, **options):
        # A long watchdog unless a test is about it: a VM stalled for 100 ms must not latch the robots.
        options.setdefault("watchdog_s", 2.0)
        options.setdefault("firmware", firmware)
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
