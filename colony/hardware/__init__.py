"""The colony side of the hardware bridge: units, simulated physics for the mock robots, the env.

``firmware_protocol`` knows bytes and buses; this package knows robots and worlds and plugs
the simulator core into the protocol layer's mock colony, never the other way round.
"""

from colony.hardware.calibration import Calibration
from colony.hardware.env import HardwareEnv, hardware_env
from colony.hardware.physics import SimPhysics

__all__ = ["Calibration", "HardwareEnv", "SimPhysics", "hardware_env"]
