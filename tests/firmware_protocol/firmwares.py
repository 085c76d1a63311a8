"""The firmwares a mock robot runs, as fixtures: the Python state machine and the robots' C code.

The C firmware is built once per test session into the session's temporary folder, and
``COLONY_C_FIRMWARE_LIBRARY`` points every mock, in this process and in the processes the tests
start, at that build. conftest modules import these fixtures.
"""

from __future__ import annotations

import os
from pathlib import Path

import pytest

from firmware_protocol.mock import FIRMWARES
from firmware_protocol.mock.c_library import LIBRARY_ENV, build_library


@pytest.fixture(scope="session")
def c_firmware_library(tmp_path_factory) -> Path:
    """The C firmware's shared library, built once per session; exported to subprocesses by its env variable."""
    path = build_library(tmp_path_factory.getbasetemp() / "c_firmware")
    previous = os.environ.get(LIBRARY_ENV)
    os.environ[LIBRARY_ENV] = str(path)
    yield path
    if previous is None:
        os.environ.pop(LIBRARY_ENV, None)
    else:
        os.environ[LIBRARY_ENV] = previous


@pytest.fixture(params=FIRMWARES)
def firmware(request) -> str:
    """Each firmware in turn: "python", then "c" (built for the session first)."""
    if request.param == "c":
        request.getfixturevalue("c_firmware_library")
    return request.param
