"""The closed sets of the protocol: message kinds, robot states, flag bits and sensor sentinels.

Their numeric values are wire values; changing one changes the schema hash.
"""

from __future__ import annotations

import enum
from collections.abc import Mapping
from types import MappingProxyType

__all__ = [
    "drop_counts",
    "MessageKind",
    "Direction",
    "CommandFlags",
    "SensorStatus",
    "RobotState",
    "HealthFlags",
    "StopReason",
    "LatchReason",
    "RangeSentinel",
    "DropReason",
]


class MessageKind(enum.IntEnum):
    """Kind of a message; its value is the top six bits of the CAN identifier, so lower wins arbitration."""

    EMERGENCY_STOP = 0
    COMMAND = 1
    SENSOR_LOW = 2
    SENSOR_HIGH = 3
    SENSOR_REPORT = 4
    ODOMETRY = 5
    HEARTBEAT = 6
    RELEASE = 7
    STATUS = 8
    RECEIVE_COUNTERS = 9
    SAFETY_COUNTERS = 10
    IDENTITY = 11
    SECURE_COMMAND = 12
    SECURE_RELEASE = 13


class Direction(enum.Enum):
    """Who sends a message to whom."""

    HOST_TO_ALL = "host to all robots"
    HOST_TO_ROBOT = "host to robot"
    ROBOT_TO_HOST = "robot to host"


class CommandFlags(enum.IntFlag):
    """Flag bits of an actuator command."""

    ENABLE = 0x01
    """Motors may run; without it the robot holds its wheels at zero."""
    STOP = 0x02
    """Brake to zero now and latch STOPPED, whatever the speeds say; only a fresh Release frees it."""


class SensorStatus(enum.IntFlag):
    """Status bits of a sensor report."""

    BUMPER = 0x01
    """A bumper switch is pressed."""
    STALE = 0x02
    """At least one range did not refresh since the previous report."""
    SENSOR_FAULT = 0x04
    """A range sensor failed its self-test; its readings are flagged BLOCKED."""
    MOTORS_ENABLED = 0x08
    """The motors were enabled when the ranges were read."""
    FAULT = 0x10
    """The robot is in FAULT (see its heartbeat's errors): motors off until a fresh Release finds the
    fault gone. In every report, so the answer to a release says whether it took."""


class RobotState(enum.IntEnum):
    """Operating state reported in a heartbeat."""

    BOOT = 0
    """Just reset; the first heartbeat after power-up doubles as the hello. STOPPED follows."""
    IDLE = 1
    """Ready, motors disabled."""
    RUNNING = 2
    """Obeying commands, motors enabled."""
    STOPPED = 3
    """Latched (its Status says why: boot, emergency stop, a STOP command, the watchdog, the stop
    input); wheels held at zero until a Release carrying the robot's current boot id and session."""
    FAULT = 4
    """A hardware fault (MOTOR_FAULT): wheels held at zero, every command ignored until a fresh
    Release arrives while the hardware no longer reports the fault."""


class HealthFlags(enum.IntFlag):
    """Error flags reported in a heartbeat."""

    WATCHDOG_TRIPPED = 0x01
    """No valid command arrived within the watchdog time; latched until a fresh Release."""
    MOTOR_FAULT = 0x02
    """A motor driver reports a fault (over-current, stall, driver error): the robot goes to FAULT."""
    SENSOR_FAULT = 0x04
    """A range sensor failed its self-test; reports carry SensorStatus.SENSOR_FAULT. The robot still obeys."""
    LOW_BATTERY = 0x08
    """The battery is below its working voltage; the robot still obeys, the host should retire it soon."""
    BUS_ERROR = 0x10
    """The robot's CAN controller went error-passive or bus-off since the last heartbeat."""


class StopReason(enum.IntEnum):
    """Why the host broadcast an emergency stop; a robot stops on any other code too, counting it unknown."""

    OPERATOR = 0
    HOST_SHUTDOWN = 1
    HOST_FAULT = 2
    LINK_LOST = 3


class LatchReason(enum.IntEnum):
    """Why a robot is latched, as its Status reports; NONE while released."""

    NONE = 0
    """Released: commands with ENABLE drive the wheels."""
    BOOT = 1
    """Not released since power-up or reset."""
    EMERGENCY_STOP = 2
    """An EmergencyStop frame (any payload) arrived."""
    HOST_STOP = 3
    """A command with STOP arrived."""
    WATCHDOG = 4
    """No command was obeyed within the watchdog time."""
    MOTOR_FAULT = 5
    """The motor driver reported a fault (state FAULT)."""
    STOP_INPUT = 6
    """The robot's hardware stop input is active (a button or a stop circuit)."""


class RangeSentinel(enum.IntEnum):
    """Reserved range codes; a flagged range decodes to a documented value, never to a distance."""

    BLOCKED = 4094
    """The sensor is covered or saturated; decodes to 0.0 mm."""
    NO_ECHO = 4095
    """Nothing within range; decodes to the maximum range, RANGE_MAX_MM."""

    @property
    def meaning(self) -> str:
        """One line on what the code says and what it decodes to."""
        if self is RangeSentinel.BLOCKED:
            return "sensor covered or saturated; decodes to 0.0 mm, flagged in `blocked`"
        return "nothing within range; decodes to RANGE_MAX_MM (4093.0 mm), flagged in `no_echo`"


class DropReason(enum.Enum):
    """Why a decoder or the sensor assembler discarded a frame instead of delivering it."""

    EXTENDED_ID = "CAN frame with a 29-bit identifier"
    REMOTE_FRAME = "CAN remote or error frame"
    UNKNOWN_ID = "identifier or kind code of no message"
    FOREIGN_ROBOT = "robot id outside the colony"
    LENGTH = "payload length differs from the layout"
    INVALID = "field value outside its enum, flags or reserved bits"
    FRAMING = "malformed COBS or frame shorter than a header"
    TOO_LONG = "more bytes than the largest frame before a delimiter"
    CHECKSUM = "CRC-16 (serial frame) or CRC-8 (command payload) mismatch"
    VERSION = "another protocol version"
    UNPAIRED = "sensor half left unpaired: a newer cycle's half overtook it, or it came after one"
    DUPLICATE = "sensor half of a cycle already seen"


def drop_counts(dropped: Mapping[DropReason, int]) -> Mapping[DropReason, int]:
    """Return ``dropped`` as a read-only mapping with every :class:`DropReason` a key (0 if absent)."""
    return MappingProxyType({reason: int(dropped.get(reason, 0)) for reason in DropReason})
