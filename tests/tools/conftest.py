"""The collection tool's tests run on both mock firmwares where they exercise the robots."""

import pytest

from firmware_protocol.mock import FIRMWARES
from firmwares import c_firmware_library  # noqa: F401 - fixture


@pytest.fixture(params=FIRMWARES)
def firmware(request) -> str:
    """Each firmware in turn; "c" is skipped while CRobotFirmware lacks ``tick`` (until 23-c is merged)."""
    if request.param == "c":
        from firmware_protocol.mock.c_firmware import CRobotFirmware

        if not hasattr(CRobotFirmware, "tick"):
            pytest.skip("waits for branch 23-c: the C firmware on protocol 3 behind RobotFirmware")
        request.getfixturevalue("c_firmware_library")
    return request.param
