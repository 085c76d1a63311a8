"""A loopback colony for tests and benchmarks: mock firmware, a plugged-in physics, fault injection.

:class:`MockRobotFirmware` is the sans-IO Python firmware of one robot, and
:class:`~firmware_protocol.mock.robot_firmware.RobotFirmware` the interface it shares with the C
firmware's binding; :class:`MockColony` runs one per robot around a
:class:`~firmware_protocol.mock.physics.Physics` and serves them on python-can's ``virtual`` or
``udp_multicast`` interface or on pseudo-terminals; :class:`FaultPlan` says what to break on the
way to the host, and ``MockColony.injected`` counts what was broken.
"""

from firmware_protocol.mock.colony import MockColony
from firmware_protocol.mock.faults import FaultCounters, FaultInjector, FaultPlan, OutgoingFrame
from firmware_protocol.mock.firmware import MockRobotFirmware
from firmware_protocol.mock.firmwares import FIRMWARES
from firmware_protocol.mock.robot_firmware import CanFrame, FirmwareCounters, FirmwareSnapshot, RobotFirmware, WireUnit
from firmware_protocol.mock.robot_snapshot import RobotSnapshot
from firmware_protocol.mock.settings import FirmwareSettings

__all__ = [
    "MockColony", "RobotSnapshot", "MockRobotFirmware", "FIRMWARES", "FaultPlan", "FaultCounters", "FaultInjector",
    "OutgoingFrame", "RobotFirmware", "CanFrame", "WireUnit", "FirmwareCounters", "FirmwareSnapshot", "FirmwareSettings",
]


def __getattr__(name: str):
    if name == "CRobotFirmware":  # the C binding, loaded only when asked for
        from firmware_protocol.mock.c_firmware import CRobotFirmware

        return CRobotFirmware
    raise AttributeError(f"module 'firmware_protocol.mock' has no attribute {name!r}")
