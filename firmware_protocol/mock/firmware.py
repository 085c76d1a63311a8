"""What a robot's firmware does according to the protocol, as a sans-IO state machine.

The caller passes messages, times and sensor readings in and sends the returned messages out;
nothing here touches a port or a clock. The rules:

- **Boot.** :meth:`MockRobotFirmware.boot` (power-up, and :meth:`reboot`) draws a new
  ``boot_id``, zeroes odometry, disables the motors and returns a heartbeat in state BOOT;
  from then on the robot is latched in STOPPED, "not enabled since boot", exactly as after a
  watchdog trip (but without ``WATCHDOG_TRIPPED``): a host that missed the BOOT heartbeat and
  still sends plain ENABLE commands cannot drive a robot that reset. Heartbeats follow every
  ``heartbeat_s``.
- **Commands.** Every Command to this robot is answered with a SensorReport of the command's
  seq (the medium splits it into halves on classic CAN), whether obeyed or not; every
  ``odometry_every``-th command also with an Odometry. A command is *obeyed* unless the robot
  is latched. Obeying: CLEAR_FAULTS first releases a latch; then STOP brakes and disables the
  motors (IDLE), ENABLE runs the wheels at the commanded speeds (RUNNING), and neither flag
  holds them at zero (IDLE).
- **Latch.** A boot, an EmergencyStop or the watchdog latches the robot in STOPPED: wheels at
  zero, every command ignored except one carrying CLEAR_FAULTS. Exactly that re-enables a
  robot: a Command with CLEAR_FAULTS | ENABLE releases the latch and drives in the same step.
- **Watchdog.** While RUNNING, if no command has been obeyed for ``watchdog_s``, the wheels
  stop, the state becomes STOPPED with ``WATCHDOG_TRIPPED`` in the heartbeat's errors (latched
  until CLEAR_FAULTS) and a heartbeat goes out at once.
- **Health.** :attr:`MockRobotFirmware.hardware` is what the robot's hardware reports
  (MOTOR_FAULT, SENSOR_FAULT, LOW_BATTERY, BUS_ERROR), read before every command and timer.
  MOTOR_FAULT puts the robot in FAULT: wheels at zero, latched like STOPPED, and CLEAR_FAULTS
  leaves it only once the hardware no longer reports the fault, and sends a heartbeat at once, as
  a newly reported SENSOR_FAULT or LOW_BATTERY does. BUS_ERROR waits for the next heartbeat
  and stays in the errors until a heartbeat carried it. Reports carry SENSOR_FAULT while the hardware reports it, and FAULT while in FAULT.

``firmware_protocol/c/colony_firmware.c`` implements the same rules in C for the robots, and
:class:`~firmware_protocol.mock.c_firmware.CRobotFirmware` runs it in the mock in place of this class.
"""

from __future__ import annotations

import math

import numpy as np

from firmware_protocol.errors import SettingError
from firmware_protocol.host.link_config import positive_number
from firmware_protocol.wire.messages import RANGE_BITS, Command, EmergencyStop, Heartbeat, Message, Odometry, SensorReport
from firmware_protocol.wire.schema import MAX_ROBOT_ID, PROTOCOL_VERSION, RANGE_COUNT, RANGE_MAX_MM, SCHEMA_HASH, is_robot_id
from firmware_protocol.wire.vocabulary import CommandFlags, HealthFlags, RobotState, SensorStatus

__all__ = ["MockRobotFirmware"]

_BLOCKED_BELOW_MM = 0.0


class MockRobotFirmware:
    """One robot's firmware.

    Args:
        robot_id: the robot's id, 1..31.
        watchdog_s: command watchdog time, s (default 0.1: five 50 Hz periods; see ``MockColony``).
        heartbeat_s: heartbeat period, s.
        odometry_every: send an Odometry after every this many commands.
        seed: seeds the boot ids; None draws fresh entropy.
        protocol_version: the version its heartbeats claim (another one emulates old firmware).
        schema_hash: the schema hash its heartbeats claim.

    Attributes:
        state: the heartbeat's operating state.
        errors: the heartbeat's error flags.
        boot_id: id of the current boot.
        last_command_seq: seq of the last command obeyed.
        speed_mm_s: (2,) float64 wheel speeds applied now, mm/s (left, right).
        commands_received: commands addressed to this robot since boot, obeyed or not.
    """

    def __init__(
        self,
        robot_id: int,
        *,
        watchdog_s: float = 0.1,
        heartbeat_s: float = 0.1,
        odometry_every: int = 1,
        seed: int | np.random.SeedSequence | None = None,
        protocol_version: int = PROTOCOL_VERSION,
        schema_hash: int = SCHEMA_HASH,
    ):
        if not is_robot_id(robot_id):
            raise SettingError(f"MockRobotFirmware.robot_id must be an int in 1..{MAX_ROBOT_ID}, got {robot_id!r}")
        if type(odometry_every) is not int or odometry_every < 1:
            raise SettingError(f"MockRobotFirmware.odometry_every must be an int >= 1, got {odometry_every!r}")
        self.robot_id = robot_id
        self.watchdog_s = positive_number("MockRobotFirmware", "watchdog_s", watchdog_s)
        self.heartbeat_s = positive_number("MockRobotFirmware", "heartbeat_s", heartbeat_s)
        self.odometry_every = odometry_every
        self.protocol_version = protocol_version
        self.schema_hash = schema_hash
        self._rng = np.random.default_rng(seed)
        self.state = RobotState.BOOT
        self.errors = HealthFlags(0)
        self.boot_id: int | None = None
        self.last_command_seq = 0
        self.speed_mm_s = np.zeros(2)
        self.commands_received = 0
        self.boots = 0
        self.hardware = HealthFlags(0)
        """What the hardware reports now (MOTOR_FAULT, SENSOR_FAULT, LOW_BATTERY, BUS_ERROR); the mock sets it."""
        self._bus_error = False
        self._travel_at_boot = np.zeros(2)
        self._last_obeyed_s = 0.0
        self._next_heartbeat_s = math.inf

    # --- life cycle -----------------------------------------------------------------------

    @property
    def booted(self) -> bool:
        """True once :meth:`boot` ran."""
        return self.boot_id is not None

    @property
    def latched(self) -> bool:
        """True while STOPPED (boot, emergency stop, watchdog) or in FAULT: only CLEAR_FAULTS is obeyed."""
        return self.state is RobotState.STOPPED or self.state is RobotState.FAULT

    @property
    def last_obeyed_s(self) -> float:
        """When the last command was obeyed (the watchdog counts from it), s; 0 before one."""
        return self._last_obeyed_s

    @property
    def watchdog_tripped(self) -> bool:
        """True while the watchdog trip is latched."""
        return HealthFlags.WATCHDOG_TRIPPED in self.errors

    def boot(self, now_s: float, travel_mm: np.ndarray) -> list[Message]:
        """Power up (again): new boot id, odometry from zero, motors off and latched; return the BOOT heartbeat.

        ``travel_mm`` is the (2,) wheel travel the world reports now; odometry counts from it.
        """
        previous = self.boot_id
        boot_id = int(self._rng.integers(0, 1 << 16))
        while boot_id == previous:
            boot_id = int(self._rng.integers(0, 1 << 16))
        self.boot_id = boot_id
        self.boots += 1
        self.state = RobotState.BOOT
        self.errors = HealthFlags(0)
        self._bus_error = False
        self.last_command_seq = 0
        self.speed_mm_s = np.zeros(2)
        self.commands_received = 0
        self._travel_at_boot = np.array(travel_mm, dtype=np.float64)
        hello = self.heartbeat()
        self._latch()  # not enabled since boot: only a command with CLEAR_FAULTS releases it
        self._next_heartbeat_s = now_s + self.heartbeat_s
        return [hello, *self._check_health(now_s)]

    def reboot(self, now_s: float, travel_mm: np.ndarray) -> list[Message]:
        """Reset, as a brown-out or a watchdog reset of the microcontroller would; same as :meth:`boot`."""
        return self.boot(now_s, travel_mm)

    def heartbeat(self) -> Heartbeat:
        """Return a heartbeat of the current state."""
        return Heartbeat(
            self.robot_id, self.state, self.errors, self.last_command_seq, self.boot_id or 0,
            self.protocol_version, self.schema_hash,
        )

    # --- inputs ---------------------------------------------------------------------------

    def receive(
        self, message: Message, now_s: float, ranges_mm: np.ndarray, travel_mm: np.ndarray,
    ) -> list[Message]:
        """Handle a message from the host; return the replies.

        ``ranges_mm`` (7,) are the current range readings, mm (NaN or negative: BLOCKED; above
        4093 or infinite: NO_ECHO); ``travel_mm`` (2,) the world's wheel travel, mm.
        """
        if not self.booted:
            return []
        replies = self.poll(now_s, travel_mm)
        if type(message) is EmergencyStop:
            self._latch()
            replies.append(self._send_heartbeat(now_s))
            return replies
        if type(message) is not Command or message.robot_id != self.robot_id:
            return replies
        replies.extend(self._check_health(now_s))  # the hardware as it is when the command is obeyed
        self.commands_received += 1
        if CommandFlags.CLEAR_FAULTS in message.flags:
            self.errors &= ~HealthFlags.WATCHDOG_TRIPPED
            if self.state is RobotState.STOPPED or (
                self.state is RobotState.FAULT and HealthFlags.MOTOR_FAULT not in self.hardware
            ):
                self.state = RobotState.IDLE
        if not self.latched:
            self._obey(message, now_s)
        replies.append(self._report(message.seq, ranges_mm))
        if self.commands_received % self.odometry_every == 0:
            replies.append(self.odometry(message.seq, travel_mm))
        return replies

    def poll(self, now_s: float, travel_mm: np.ndarray) -> list[Message]:
        """Run the timers at ``now_s``: watchdog and periodic heartbeat; return what they send."""
        if not self.booted:
            return []
        out: list[Message] = self._check_health(now_s)
        if self.state is RobotState.RUNNING and now_s - self._last_obeyed_s > self.watchdog_s:
            self.errors |= HealthFlags.WATCHDOG_TRIPPED
            self._latch()
            out.append(self._send_heartbeat(now_s))
        elif now_s >= self._next_heartbeat_s:
            due = self._next_heartbeat_s + self.heartbeat_s
            out.append(self._send_heartbeat(now_s))
            self._next_heartbeat_s = due if due > now_s else now_s + self.heartbeat_s
        return out

    def next_event_s(self) -> float:
        """The time :meth:`poll` next has something to do (heartbeat due or watchdog expiry), s."""
        if self.state is RobotState.RUNNING:
            return min(self._next_heartbeat_s, self._last_obeyed_s + self.watchdog_s)
        return self._next_heartbeat_s

    def odometry(self, seq: int, travel_mm: np.ndarray) -> Odometry:
        """Return the wheel travel since boot answering command ``seq``, given the world's cumulative travel (2,) mm."""
        return Odometry(self.robot_id, seq, np.asarray(travel_mm, dtype=np.float64) - self._travel_at_boot)

    # --- rules ----------------------------------------------------------------------------

    def _obey(self, command: Command, now_s: float) -> None:
        self.last_command_seq = command.seq
        self._last_obeyed_s = now_s
        if CommandFlags.STOP in command.flags or CommandFlags.ENABLE not in command.flags:
            self.state = RobotState.IDLE
            self.speed_mm_s = np.zeros(2)
        else:
            self.state = RobotState.RUNNING
            self.speed_mm_s = command.speed_mm_s.astype(np.float64)

    def _latch(self) -> None:
        if self.state is not RobotState.FAULT:
            self.state = RobotState.STOPPED
        self.speed_mm_s = np.zeros(2)

    def _send_heartbeat(self, now_s: float) -> Heartbeat:
        """A heartbeat now (BUS_ERROR then reported), the next one a period later."""
        beat = self.heartbeat()
        self._bus_error = False
        self.errors = self._current_errors()
        self._next_heartbeat_s = now_s + self.heartbeat_s
        return beat

    def _current_errors(self) -> HealthFlags:
        hardware = self.hardware & ~HealthFlags.BUS_ERROR & ~HealthFlags.WATCHDOG_TRIPPED
        latched = self.errors & HealthFlags.WATCHDOG_TRIPPED
        return HealthFlags(latched | hardware | (HealthFlags.BUS_ERROR if self._bus_error else 0))

    def _check_health(self, now_s: float) -> list[Message]:
        """Read the hardware: FAULT on MOTOR_FAULT, and a heartbeat at once for any new flag."""
        before = self.errors
        if HealthFlags.BUS_ERROR in self.hardware:
            self._bus_error = True
        self.errors = self._current_errors()
        if HealthFlags.MOTOR_FAULT in self.hardware and self.state is not RobotState.FAULT:
            self.state = RobotState.FAULT
            self.speed_mm_s = np.zeros(2)
            return [self._send_heartbeat(now_s)]
        if self.errors & ~before & ~HealthFlags.BUS_ERROR:  # BUS_ERROR waits for the next heartbeat
            return [self._send_heartbeat(now_s)]
        return []

    def _report(self, seq: int, ranges_mm: np.ndarray) -> SensorReport:
        ranges = np.asarray(ranges_mm, dtype=np.float64)
        if ranges.shape != (RANGE_COUNT,):
            raise SettingError(f"ranges_mm must have shape ({RANGE_COUNT},), got {ranges.shape}")
        blocked_mask = np.isnan(ranges) | (ranges < _BLOCKED_BELOW_MM)
        no_echo_mask = ~blocked_mask & (ranges >= RANGE_MAX_MM + 0.5)
        flagged = blocked_mask | no_echo_mask
        status = SensorStatus.MOTORS_ENABLED if self.state is RobotState.RUNNING else SensorStatus(0)
        if HealthFlags.SENSOR_FAULT in self.hardware:
            status |= SensorStatus.SENSOR_FAULT
        if self.state is RobotState.FAULT:
            status |= SensorStatus.FAULT
        return SensorReport(
            self.robot_id, seq, np.where(flagged, 0.0, ranges), status,
            int(RANGE_BITS[no_echo_mask].sum()), int(RANGE_BITS[blocked_mask].sum()),
        )
