"""The collection tool's tests run on both mock firmwares where they exercise the robots."""

from firmwares import c_firmware_library, firmware  # noqa: F401 - fixtures
