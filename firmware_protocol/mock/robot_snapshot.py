"""What a test sees of one mock robot: its firmware's snapshot and what the mock knows around it."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from firmware_protocol.errors import SettingError
from firmware_protocol.mock.robot_firmware import FirmwareCounters
from firmware_protocol.wire.vocabulary import HealthFlags, LatchReason, RobotState

__all__ = ["RobotSnapshot"]


@dataclass(frozen=True, slots=True)
class RobotSnapshot:
    """One mock robot's firmware state at an instant.

    Attributes:
        robot_id: the robot.
        state: operating state, as its heartbeat says.
        errors: error flags, as its heartbeat says.
        boot_id: id of the current boot.
        last_command_seq: seq of the last command obeyed.
        speed_mm_s: (2,) float64 wheel speeds applied, mm/s.
        silent: the robot sends nothing.
        commands_received: commands addressed to it since boot.
        last_command_s: monotonic time it last obeyed a command, s (0 before one).
        wheels_stopped_s: monotonic time its wheels last came to rest, s: the end of the last
            physics tick that drove it (None: never stopped since the colony started).
        moving: its wheels turned in the last physics tick.
        hardware: the health flags its hardware reports (set by :meth:`MockColony.inject_health`).
        session: its session, as its Status says (what a Release must carry).
        latch_reason: why it is latched (NONE while released).
        counters: what its firmware counted since boot.
        hardware_resets: times its hardware watchdog reset it.
        hung: its firmware is not run now (:meth:`MockColony.hang`).
    """

    robot_id: int
    state: RobotState
    errors: HealthFlags
    boot_id: int
    last_command_seq: int
    speed_mm_s: np.ndarray
    silent: bool
    commands_received: int
    last_command_s: float = 0.0
    wheels_stopped_s: float | None = None
    moving: bool = False
    hardware: HealthFlags = HealthFlags(0)
    session: int = 0
    latch_reason: LatchReason = LatchReason.NONE
    counters: FirmwareCounters = FirmwareCounters()
    hardware_resets: int = 0
    hung: bool = False

    def __post_init__(self) -> None:
        speeds = np.array(self.speed_mm_s, dtype=np.float64)
        if speeds.shape != (2,):
            raise SettingError(f"RobotSnapshot.speed_mm_s must have shape (2,), got {speeds.shape}")
        speeds.flags.writeable = False
        object.__setattr__(self, "speed_mm_s", speeds)

    @property
    def watchdog_tripped(self) -> bool:
        """True while the watchdog trip is latched."""
        return HealthFlags.WATCHDOG_TRIPPED in self.errors
