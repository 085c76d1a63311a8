"""The robots' hardware watchdogs and the mock's hang hook: a hung firmware is not run, and the watchdog resets it.

A real robot's main loop can hang in a HAL call (an I2C bus that never answers) while its motor
driver keeps the last speed: the hazard. :meth:`HardwareWatchdogs.hang` models that call: the
mock does not run the robot's firmware for the hang's duration, while the physics goes on with
the speeds the firmware last applied. The watchdog is fed only by the firmware's own kicks
(``RobotFirmware.last_kick_s``); once ``timeout_s`` passes without one it resets the robot: its
wheels are 0 for the physics at once (a reset cuts the motor driver), and the firmware boots
again as soon as the hung call returns. Frames that arrive while a robot hangs wait in its
receive queue (:data:`QUEUE_FRAMES` deep; the rest are counted as overruns) and reach the
firmware after the hang, unless the reset cleared them.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from firmware_protocol.mock.robot_firmware import RobotFirmware, WireUnit

__all__ = ["HardwareWatchdogs", "QUEUE_FRAMES"]

QUEUE_FRAMES = 64
"""Wire units a hung robot's receive queue holds."""


@dataclass
class _Hang:
    until_s: float
    queue: list[WireUnit] = field(default_factory=list)
    dropped: int = 0
    reset: bool = False


class HardwareWatchdogs:
    """One hardware watchdog per robot row, and the hangs the mock imposes.

    Args:
        rows: number of robots.
        timeout_s: time without a kick after which a robot is reset, s (None: no hardware watchdog).
    """

    def __init__(self, rows: int, timeout_s: float | None):
        self.timeout_s = timeout_s
        self._hangs: dict[int, _Hang] = {}
        self.resets = [0] * rows

    def hang(self, row: int, now_s: float, duration_s: float) -> None:
        """From ``now_s`` the robot's firmware is not run for ``duration_s`` (longer if it already hangs)."""
        hang = self._hangs.get(row)
        if hang is None:
            self._hangs[row] = _Hang(now_s + duration_s)
        else:
            hang.until_s = max(hang.until_s, now_s + duration_s)

    def hung(self, row: int) -> bool:
        """True while the robot's firmware must not be run (its hang has not been ended by :meth:`resume`)."""
        return row in self._hangs

    def hold(self, row: int, unit: WireUnit) -> None:
        """Keep a wire unit that reached a hung robot for when it resumes."""
        hang = self._hangs[row]
        if len(hang.queue) < QUEUE_FRAMES:
            hang.queue.append(unit)
        else:
            hang.dropped += 1

    def wheels_off(self, row: int) -> bool:
        """True while the robot is held in reset: its wheels are 0 whatever its firmware last applied."""
        hang = self._hangs.get(row)
        return hang is not None and hang.reset

    def watch(self, row: int, now_s: float, last_kick_s: float) -> bool:
        """Check the robot's watchdog at ``now_s``; True when it resets the robot now."""
        hang = self._hangs.get(row)
        timeout = self.timeout_s
        if timeout is None or now_s - last_kick_s <= timeout:
            return False
        if hang is None:  # a firmware that runs but does not kick (C: polls over budget)
            self._hangs[row] = hang = _Hang(now_s)
        if hang.reset:
            return False
        hang.reset = True
        self.resets[row] += 1
        return True

    def step(
        self, row: int, firmware: RobotFirmware, now_s: float, ranges_mm: np.ndarray, travel_mm: np.ndarray,
    ) -> list[WireUnit]:
        """One robot's main loop and hardware watchdog at ``now_s``; return what its firmware sent.

        A robot whose hang is over reboots (it was reset) or takes the frames that waited; one
        that runs has its timers run when due, and at least every half watchdog timeout (a main
        loop polls all the time; its kicks feed the watchdog); then the watchdog checks the kicks.
        """
        out: list[WireUnit] = []
        resumed = self.resume(row, now_s)
        if resumed is not None:
            reboot, queued, dropped = resumed
            if reboot:
                out += firmware.boot(now_s, travel_mm)
            else:
                if dropped:
                    firmware.note_overrun(dropped)
                for unit in queued:
                    out += firmware.receive(unit, now_s, ranges_mm, travel_mm)
        if not self.hung(row):
            timeout = self.timeout_s
            if firmware.next_event_s() <= now_s or (timeout is not None and now_s - firmware.last_kick_s >= timeout / 2):
                out += firmware.tick(now_s, travel_mm)
        self.watch(row, now_s, firmware.last_kick_s)
        return out

    def resume(self, row: int, now_s: float) -> tuple[bool, list[WireUnit], int] | None:
        """End the robot's hang if it is over: (reboot, queued units, dropped units); None while it hangs on."""
        hang = self._hangs.get(row)
        if hang is None or now_s < hang.until_s:
            return None
        del self._hangs[row]
        if hang.reset:
            return True, [], 0
        return False, hang.queue, hang.dropped
