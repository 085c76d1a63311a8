"""What a mock robot's firmware is to the mock colony: wire units in, wire units out, a clock tick.

Both firmwares implement :class:`RobotFirmware`: the Python state machine
(:class:`~firmware_protocol.mock.firmware.MockRobotFirmware`) and the robots' C code
(:class:`~firmware_protocol.mock.c_firmware.CRobotFirmware`). Each decodes what arrives itself,
corrupt frames included, so its own rejection paths run; the colony only routes wire units.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol, Union, runtime_checkable

import numpy as np

from firmware_protocol.wire.vocabulary import HealthFlags, LatchReason, RobotState

__all__ = ["CanFrame", "WireUnit", "FirmwareCounters", "FirmwareSnapshot", "RobotFirmware"]


@dataclass(frozen=True, slots=True)
class CanFrame:
    """One CAN frame as it is on the bus: an 11-bit identifier, its data, CAN FD or classic."""

    arbitration_id: int
    data: bytes
    fd: bool = False


WireUnit = Union[CanFrame, bytes]
"""A CAN frame, or serial bytes (input: any chunk of the stream; output: one whole frame with its delimiter)."""


@dataclass(frozen=True, slots=True)
class FirmwareCounters:
    """What a firmware counted since boot, unwrapped (the wire carries them modulo their width)."""

    frames: int = 0
    crc_failures: int = 0
    length_failures: int = 0
    overruns: int = 0
    speed_clamps: int = 0
    ramp_clamps: int = 0
    stale_commands: int = 0
    stale_releases: int = 0
    unauthenticated: int = 0
    unknown_stops: int = 0
    watchdog_trips: int = 0
    bus_off_count: int = 0
    send_failures: int = 0


@dataclass(frozen=True, slots=True)
class FirmwareSnapshot:
    """One robot's firmware at a moment: its state machine and its counters."""

    robot_id: int
    state: RobotState
    errors: HealthFlags
    boot_id: int
    session: int
    latch_reason: LatchReason
    last_command_seq: int
    speed_mm_s: np.ndarray
    """(2,) float64 wheel speeds applied now, mm/s (left, right)."""
    commands_received: int
    last_obeyed_s: float
    hardware: HealthFlags
    boots: int
    counters: FirmwareCounters


@runtime_checkable
class RobotFirmware(Protocol):
    """One robot's firmware as the mock colony drives it; times are the colony's monotonic seconds."""

    robot_id: int
    hardware: HealthFlags
    """What the robot's hardware reports now (MOTOR_FAULT, SENSOR_FAULT, LOW_BATTERY, BUS_ERROR); the mock sets it."""
    stop_input: bool
    """The robot's hardware stop input is active (C: what HAL ``read_stop_input`` returns); the mock sets it."""

    @property
    def last_kick_s(self) -> float:
        """When the firmware last kicked its hardware watchdog, s (-inf before it did).

        Python: at the end of every call (boot, receive, tick); C: the mock HAL's ``kick_watchdog``
        time, kicked at the end of a poll that took at most ``poll_budget_ms``.
        """
        ...

    @property
    def speed_mm_s(self) -> np.ndarray:
        """(2,) float64 wheel speeds applied now, mm/s."""
        ...

    @property
    def booted(self) -> bool:
        """True once :meth:`boot` ran."""
        ...

    def boot(self, now_s: float, travel_mm: np.ndarray) -> list[WireUnit]:
        """Power up (or reset): new boot id and session, wheels off, latched; return the hello and what follows it."""
        ...

    def receive(self, unit: WireUnit, now_s: float, ranges_mm: np.ndarray, travel_mm: np.ndarray) -> list[WireUnit]:
        """Take one wire unit from the host's side of the wire (any frame, valid or not); return the replies."""
        ...

    def tick(self, now_s: float, travel_mm: np.ndarray) -> list[WireUnit]:
        """Run the timers at ``now_s`` (watchdog, ramp, heartbeats, status); return what they send."""
        ...

    def next_event_s(self) -> float:
        """When :meth:`tick` next has something to do, s."""
        ...

    def snapshot(self) -> FirmwareSnapshot:
        """The firmware's state and counters now."""
        ...

    def note_overrun(self, count: int = 1) -> None:
        """Count ``count`` frames the receive queue before the firmware dropped (C: ``colony_fw_note_overrun``)."""
        ...
