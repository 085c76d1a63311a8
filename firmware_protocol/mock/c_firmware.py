"""The C firmware (``c/colony_firmware.c``) as a mock robot, in place of :class:`MockRobotFirmware`.

Its hardware layer (``c/colony_mock_hal.c``) is plain memory: before each call the mock writes
the clock (ms since the robot was first booted), the ranges as wire codes, odometry in whole mm
and the hardware's health; after it, it reads the wheel speeds the firmware applied and the frames
it sent, exactly as it put them on the wire (CAN frames, or COBS serial frames with its own frame
counter). The host's frames reach it as wire bytes too, so the C decoders and encoders are the
ones under test. The frames it sends are decoded by the Python codec only to tell the fault
injector which robot and seq they carry.
"""

from __future__ import annotations

import ctypes
import math
from dataclasses import dataclass
from typing import Any

import can
import numpy as np

from firmware_protocol.errors import SettingError, UsageError
from firmware_protocol.host.link_config import positive_number
from firmware_protocol.mock.c_library import load_library
from firmware_protocol.wire.can_codec import decode_can
from firmware_protocol.wire.messages import Message
from firmware_protocol.wire.schema import MAX_ROBOT_ID, RANGE_COUNT, RANGE_MAX_MM, SCHEMA_HASH, is_robot_id
from firmware_protocol.wire.serial_frame import decode_frame
from firmware_protocol.wire.vocabulary import HealthFlags, RangeSentinel, RobotState, SensorStatus

__all__ = ["CRobotFirmware", "SentFrame", "WIRES", "range_codes"]

WIRES = {"can": 0, "can_fd": 1, "serial": 2}
"""The wires the C firmware speaks, as ``colony_wire_t`` values."""
_SERIAL_ID = 0xFFFF
_OUTBOX = 4096
_STATE_FIELDS = 13
_I24 = (-(1 << 23), (1 << 23) - 1)


@dataclass(frozen=True, slots=True)
class SentFrame:
    """One frame the C firmware sent: the message it decodes to and the wire unit as sent.

    ``wire`` is ``(arbitration_id, data, fd)`` on CAN, or the serial frame's bytes with its delimiter.
    """

    message: Message
    wire: Any


def range_codes(ranges_mm: np.ndarray) -> np.ndarray:
    """(7,) float mm to (7,) uint16 wire codes as the Python firmware sends them: NaN or negative is
    BLOCKED, above the wire's reach NO_ECHO, else rounded half away from zero."""
    # Through float32, as a SensorReport holds its ranges, so the two firmwares round alike.
    ranges = np.asarray(ranges_mm, dtype=np.float32).astype(np.float64)
    with np.errstate(invalid="ignore"):
        blocked = np.isnan(ranges) | (ranges < 0.0)
        no_echo = ~blocked & (ranges >= RANGE_MAX_MM + 0.5)
        codes = np.floor(np.where(blocked | no_echo, 0.0, ranges) + 0.5)
    codes = np.where(blocked, int(RangeSentinel.BLOCKED), np.where(no_echo, int(RangeSentinel.NO_ECHO), codes))
    return codes.astype(np.uint16)


class CRobotFirmware:
    """One robot running the C firmware; the interface of :class:`MockRobotFirmware`, with wire units.

    Args:
        robot_id: 1..31.
        watchdog_s, heartbeat_s: as the Python firmware's, rounded to whole milliseconds (1..65535 ms).
        odometry_every: an odometry after every this many commands (1..65535).
        seed: seeds the boot ids.
        schema_hash: what its heartbeats claim.
        library: the loaded firmware library (default: built or named as
            :func:`~firmware_protocol.mock.c_library.library_path` says).

    The wire is set with :meth:`use_wire` before :meth:`boot`.
    """

    def __init__(
        self,
        robot_id: int,
        *,
        watchdog_s: float = 0.1,
        heartbeat_s: float = 0.1,
        odometry_every: int = 1,
        seed: int | np.random.SeedSequence | None = None,
        schema_hash: int = SCHEMA_HASH,
        library: ctypes.CDLL | None = None,
    ):
        if not is_robot_id(robot_id):
            raise SettingError(f"CRobotFirmware.robot_id must be an int in 1..{MAX_ROBOT_ID}, got {robot_id!r}")
        if type(odometry_every) is not int or not 1 <= odometry_every <= 0xFFFF:
            raise SettingError(f"CRobotFirmware.odometry_every must be an int in 1..65535, got {odometry_every!r}")
        self.robot_id = robot_id
        self.watchdog_s = positive_number("CRobotFirmware", "watchdog_s", watchdog_s)
        self.heartbeat_s = positive_number("CRobotFirmware", "heartbeat_s", heartbeat_s)
        self._watchdog_ms = self._milliseconds("watchdog_s", watchdog_s)
        self._heartbeat_ms = self._milliseconds("heartbeat_s", heartbeat_s)
        self.odometry_every = odometry_every
        self.schema_hash = schema_hash
        self._lib = library if library is not None else load_library()
        self._memory = ctypes.create_string_buffer(int(self._lib.colony_mock_robot_size()))
        self._robot = ctypes.addressof(self._memory)
        self._fw = self._lib.colony_mock_robot_firmware(self._robot)
        self._rng = np.random.default_rng(seed)
        self._wire: str | None = None
        self._epoch: float | None = None
        self._now_ms = 0
        self._ranges = np.full(RANGE_COUNT, int(RangeSentinel.NO_ECHO), np.uint16)
        self._sensor_status = 0
        self._travel = (ctypes.c_int32 * 2)()
        self._state = (ctypes.c_int32 * _STATE_FIELDS)()
        self._outbox = ctypes.create_string_buffer(_OUTBOX)
        self.hardware = HealthFlags(0)
        """What the hardware reports now (MOTOR_FAULT, SENSOR_FAULT, LOW_BATTERY, BUS_ERROR); the mock sets it."""
        self.sensor_status = SensorStatus(0)
        """BUMPER and STALE as the sensors say now; the mock may set them."""
        self.boot_id: int | None = None

    @staticmethod
    def _milliseconds(name: str, seconds: float) -> int:
        ms = round(seconds * 1000)
        if not 1 <= ms <= 0xFFFF:
            raise SettingError(f"CRobotFirmware.{name} must be 0.001..65.535 s for the C firmware, got {seconds!r}")
        return ms

    def use_wire(self, wire: str) -> None:
        """Speak ``wire`` ("can", "can_fd" or "serial"); before the first :meth:`boot`."""
        if wire not in WIRES:
            raise SettingError(f"wire must be one of {sorted(WIRES)}, got {wire!r}")
        status = self._lib.colony_mock_robot_init(
            self._robot, self.robot_id, WIRES[wire], self._watchdog_ms, self._heartbeat_ms, self.odometry_every,
            self.schema_hash,
        )
        if status != 0:
            raise SettingError(f"the C firmware refused its configuration (status {status}) for robot {self.robot_id}")
        self._wire = wire
        self._refresh()

    # --- the MockRobotFirmware interface ----------------------------------------------------

    @property
    def booted(self) -> bool:
        return self.boot_id is not None

    @property
    def state(self) -> RobotState:
        return RobotState(self._state[0])

    @property
    def errors(self) -> HealthFlags:
        return HealthFlags(self._state[1])

    @property
    def last_command_seq(self) -> int:
        return int(self._state[3])

    @property
    def commands_received(self) -> int:
        return int(self._state[4])

    @property
    def speed_mm_s(self) -> np.ndarray:
        """(2,) float64 wheel speeds applied now, mm/s."""
        return np.array([self._state[5], self._state[6]], dtype=np.float64)

    @property
    def last_obeyed_s(self) -> float:
        if self._epoch is None or not self.commands_received and self._state[7] == 0:
            return 0.0
        return self._epoch + (self._state[7] & 0xFFFFFFFF) / 1000.0

    @property
    def boots(self) -> int:
        return int(self._state[9])

    @property
    def latched(self) -> bool:
        return self.state in (RobotState.STOPPED, RobotState.FAULT)

    @property
    def watchdog_tripped(self) -> bool:
        return HealthFlags.WATCHDOG_TRIPPED in self.errors

    @property
    def frames_refused(self) -> int:
        """Frames addressed to this robot that its C decoders refused (CRC, length, values)."""
        return int(self._state[12])

    def boot(self, now_s: float, travel_mm: np.ndarray) -> list[SentFrame]:
        """Power up (again): new boot id, odometry from zero, latched; return the BOOT heartbeat's frame."""
        if self._wire is None:
            raise UsageError("call use_wire() before boot()")
        if self._epoch is None:
            self._epoch = now_s
        self._lib.colony_mock_robot_set_random(self._robot, int(self._rng.integers(0, 1 << 16)))
        self._inputs(now_s, travel_mm)
        self._lib.colony_fw_boot(self._fw)
        sent = self._take()
        self.boot_id = int(self._state[2])
        return sent

    def reboot(self, now_s: float, travel_mm: np.ndarray) -> list[SentFrame]:
        """Reset, as a brown-out would; same as :meth:`boot`."""
        return self.boot(now_s, travel_mm)

    def receive_wire(self, wire: Any, now_s: float, ranges_mm: np.ndarray, travel_mm: np.ndarray) -> list[SentFrame]:
        """Hand one wire unit from the host to the firmware (a ``can.Message``, or a serial frame's
        bytes with its delimiter) after running its timers, as the Python firmware does; return what it sent."""
        if not self.booted:
            return []
        self._ranges = range_codes(ranges_mm)
        self._inputs(now_s, travel_mm)
        self._lib.colony_fw_poll(self._fw)
        if isinstance(wire, can.Message):
            data = bytes(wire.data)
            self._lib.colony_fw_on_can(self._fw, wire.arbitration_id, data, len(data), int(wire.is_fd))
        else:
            self._lib.colony_fw_on_serial(self._fw, bytes(wire), len(wire))
        return self._take()

    def poll(self, now_s: float, travel_mm: np.ndarray) -> list[SentFrame]:
        """Run the timers and read the health at ``now_s``; return what they sent."""
        if not self.booted:
            return []
        self._inputs(now_s, travel_mm)
        self._lib.colony_fw_poll(self._fw)
        return self._take()

    def next_event_s(self) -> float:
        """When :meth:`poll` next has something to do, s."""
        if self._epoch is None or not self.booted:
            return math.inf
        return self._epoch + (self._now_ms + int(self._state[8])) / 1000.0

    # --- plumbing -----------------------------------------------------------------------------

    def _inputs(self, now_s: float, travel_mm: np.ndarray) -> None:
        epoch = self._epoch if self._epoch is not None else now_s
        self._now_ms = max(0, math.floor((now_s - epoch) * 1000.0 + 1e-6))
        travel = np.asarray(travel_mm, dtype=np.float64)
        whole = np.clip(np.trunc(travel + np.copysign(0.5, travel)), -(2**31), 2**31 - 1)
        self._travel[0], self._travel[1] = int(whole[0]), int(whole[1])
        ranges = np.ascontiguousarray(self._ranges, dtype=np.uint16)
        self._lib.colony_mock_robot_inputs(
            self._robot, self._now_ms & 0xFFFFFFFF, ranges.ctypes.data, int(self.sensor_status) & 0x03,
            self._travel, int(self.hardware) & 0x1E,
        )

    def _refresh(self) -> None:
        self._lib.colony_mock_robot_state(self._robot, self._state)

    def _take(self) -> list[SentFrame]:
        length = int(self._lib.colony_mock_robot_take_outbox(self._robot, self._outbox, _OUTBOX))
        self._refresh()
        if self._state[10]:
            raise UsageError(f"robot {self.robot_id}: the C firmware's outbox overflowed")
        raw = self._outbox.raw[:length]
        sent = []
        at = 0
        while at < length:
            size, fd, ident = raw[at], bool(raw[at + 1]), raw[at + 2] | raw[at + 3] << 8
            data = raw[at + 4:at + 4 + size]
            at += 4 + size
            if ident == _SERIAL_ID:
                sent.append(SentFrame(decode_frame(data[:-1]).message, data))
            else:
                sent.append(SentFrame(decode_can(ident, data, is_fd=fd), (ident, data, fd)))
        return sent
