"""A loopback colony for tests and benchmarks: mock firmware, a plugged-in physics, fault injection.

:class:`MockRobotFirmware` is the sans-IO state machine of one robot; :class:`MockColony` runs
one per robot around a :class:`~firmware_protocol.mock.physics.Physics` and serves them on python-can's
``virtual`` interface or on pseudo-terminals; :class:`FaultPlan` says what to break on the way
to the host, and ``MockColony.injected`` counts what was broken.
"""

from firmware_protocol.mock.c_firmware import CRobotFirmware
from firmware_protocol.mock.colony import FIRMWARES, MockColony, RobotSnapshot
from firmware_protocol.mock.faults import FaultCounters, FaultInjector, FaultPlan, OutgoingFrame
from firmware_protocol.mock.firmware import MockRobotFirmware

__all__ = [
    "MockColony", "RobotSnapshot", "MockRobotFirmware", "CRobotFirmware", "FIRMWARES", "FaultPlan", "FaultCounters", "FaultInjector",
    "OutgoingFrame",
]
