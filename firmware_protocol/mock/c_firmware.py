"""The C firmware (``c/colony_firmware.c``) as a mock robot: a :class:`RobotFirmware` beside the Python one.

Its hardware layer (``c/colony_mock_hal.c``) is plain memory: before each call the mock writes
the clock (ms since the robot was first booted), the ranges as wire codes, odometry in whole mm,
the hardware's health and the stop input; after it, it reads the wheel speeds the firmware applied
and the frames it sent, exactly as it put them on the wire (CAN frames, or COBS serial frames with
its own frame counter). Every unit from the host's side reaches the C code as it was on the wire,
corrupt ones too: first its receive-interrupt entry point (where an emergency stop latches), then
a receive ring of 16 CAN frames or 256 serial bytes that drops and reports what does not fit,
then the main loop's decoder, so the C decoders and refusal counters are the ones under test.

Test hooks: :meth:`hang` (the next HAL call takes that long, so that poll misses its budget and
does not kick the hardware watchdog; :attr:`last_kick_s` tells when it last did),
:meth:`hold_receive` (the main loop stops emptying the ring), :attr:`stop_input`.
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
from firmware_protocol.mock.robot_firmware import CanFrame, FirmwareCounters, FirmwareSnapshot, WireUnit
from firmware_protocol.wire.can_codec import decode_can
from firmware_protocol.wire.messages import Message
from firmware_protocol.wire.schema import (
    MAX_ROBOT_ID, PROTOCOL_VERSION, RANGE_COUNT, RANGE_MAX_MM, SCHEMA_HASH, is_robot_id,
)
from firmware_protocol.wire.serial_frame import decode_frame
from firmware_protocol.wire.vocabulary import HealthFlags, LatchReason, RangeSentinel, RobotState, SensorStatus

__all__ = ["CRobotFirmware", "SentFrame", "WIRES", "range_codes"]

WIRES = {"can": 0, "can_fd": 1, "serial": 2}
"""The wires the C firmware speaks, as ``colony_wire_t`` values."""
_SERIAL_ID = 0xFFFF
_OUTBOX = 4096
_STATE_FIELDS = 30
_COUNTERS_AT = 17
_COUNTER_NAMES = (
    "frames", "crc_failures", "length_failures", "overruns", "speed_clamps", "ramp_clamps", "stale_commands",
    "stale_releases", "unauthenticated", "unknown_stops", "watchdog_trips", "bus_off_count", "send_failures",
)
_HARDWARE_BITS = 0x1E
_STATUS_BITS = 0x03


@dataclass(frozen=True, slots=True)
class SentFrame:
    """One frame the C firmware sent: the message it decodes to and the wire unit as sent (the old interface)."""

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


def _int_in(name: str, value: object, low: int, high: int) -> int:
    if type(value) is not int or not low <= value <= high:
        raise SettingError(f"CRobotFirmware.{name} must be an int in {low}..{high}, got {value!r}")
    return value


class CRobotFirmware:
    """One robot running the C firmware (implements :class:`~firmware_protocol.mock.robot_firmware.RobotFirmware`).

    Args:
        robot_id: 1..31.
        wire: "can", "can_fd" or "serial" (or later, before :meth:`boot`, :meth:`use_wire`).
        watchdog_s, heartbeat_s: rounded to whole milliseconds (1..65535 ms).
        odometry_every: an odometry after every this many commands (1..65535).
        seed: seeds the boot ids, sessions and (unless given) the unique id.
        protocol_version, schema_hash: what its heartbeats claim.
        max_speed_mm_s: the firmware's wheel speed limit (1..32767, default 300).
        ramp_mm_s_per_ms: its ramp (1..65535, default 20).
        status_every: counters every this many heartbeats (1..65535, default 10).
        unique_id: what its Identity reports (u32; default drawn from ``seed``).
        build_id: its build id (u24).
        auth_key: 16 bytes, the key its MACs are checked with (None: zeros).
        require_auth: take only SecureCommand / SecureRelease (refused on classic CAN).
        poll_budget_ms: a poll taking longer does not kick the hardware watchdog (0..65535, default 5).
        library: the loaded firmware library (default: built or named as
            :func:`~firmware_protocol.mock.c_library.library_path` says).
    """

    def __init__(
        self,
        robot_id: int,
        *,
        wire: str | None = None,
        watchdog_s: float = 0.1,
        heartbeat_s: float = 0.1,
        odometry_every: int = 1,
        seed: int | np.random.SeedSequence | None = None,
        protocol_version: int = PROTOCOL_VERSION,
        schema_hash: int = SCHEMA_HASH,
        max_speed_mm_s: int = 300,
        ramp_mm_s_per_ms: int = 20,
        status_every: int = 10,
        unique_id: int | None = None,
        build_id: int = 0,
        auth_key: bytes | None = None,
        require_auth: bool = False,
        poll_budget_ms: int = 5,
        library: ctypes.CDLL | None = None,
    ):
        if not is_robot_id(robot_id):
            raise SettingError(f"CRobotFirmware.robot_id must be an int in 1..{MAX_ROBOT_ID}, got {robot_id!r}")
        self.robot_id = robot_id
        self.odometry_every = _int_in("odometry_every", odometry_every, 1, 0xFFFF)
        self.watchdog_s = positive_number("CRobotFirmware", "watchdog_s", watchdog_s)
        self.heartbeat_s = positive_number("CRobotFirmware", "heartbeat_s", heartbeat_s)
        self._watchdog_ms = self._milliseconds("watchdog_s", watchdog_s)
        self._heartbeat_ms = self._milliseconds("heartbeat_s", heartbeat_s)
        self.protocol_version = _int_in("protocol_version", protocol_version, 0, 0xFF)
        self.schema_hash = _int_in("schema_hash", schema_hash, 0, 0xFFFF)
        self.max_speed_mm_s = _int_in("max_speed_mm_s", max_speed_mm_s, 1, 0x7FFF)
        self.ramp_mm_s_per_ms = _int_in("ramp_mm_s_per_ms", ramp_mm_s_per_ms, 1, 0xFFFF)
        self.status_every = _int_in("status_every", status_every, 1, 0xFFFF)
        self.build_id = _int_in("build_id", build_id, 0, 0xFFFFFF)
        self.poll_budget_ms = _int_in("poll_budget_ms", poll_budget_ms, 0, 0xFFFF)
        if auth_key is not None and (not isinstance(auth_key, (bytes, bytearray)) or len(auth_key) != 16):
            raise SettingError(f"CRobotFirmware.auth_key must be 16 bytes or None, got {auth_key!r:.40}")
        self.auth_key = bytes(auth_key) if auth_key is not None else None
        self.require_auth = bool(require_auth)
        self._rng = np.random.default_rng(seed)
        self.unique_id = _int_in("unique_id", int(self._rng.integers(0, 1 << 32)) if unique_id is None else unique_id,
                                 0, 0xFFFFFFFF)
        self._lib = library if library is not None else load_library()
        self._memory = ctypes.create_string_buffer(int(self._lib.colony_mock_robot_size()))
        self._robot = ctypes.addressof(self._memory)
        self._fw = self._lib.colony_mock_robot_firmware(self._robot)
        self._wire: str | None = None
        self._epoch: float | None = None
        self._now_ms = 0
        self._ranges = np.full(RANGE_COUNT, int(RangeSentinel.NO_ECHO), np.uint16)
        self._travel = (ctypes.c_int32 * 2)()
        self._state = (ctypes.c_uint32 * _STATE_FIELDS)()
        self._outbox = ctypes.create_string_buffer(_OUTBOX)
        self._held = False
        self.hardware = HealthFlags(0)
        """What the hardware reports now (MOTOR_FAULT, SENSOR_FAULT, LOW_BATTERY, BUS_ERROR); the mock sets it."""
        self.sensor_status = SensorStatus(0)
        """BUMPER and STALE as the sensors say now; the mock may set them."""
        self.stop_input = False
        """The hardware stop input (HAL read_stop_input): while True the robot latches and refuses releases."""
        self.boot_id: int | None = None
        if wire is not None:
            self.use_wire(wire)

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
        if self.require_auth and wire == "can":
            raise SettingError(
                f"robot {self.robot_id}: require_auth needs CAN FD or serial (classic CAN has no room for a MAC)"
            )
        status = self._lib.colony_mock_robot_init(
            self._robot, self.robot_id, WIRES[wire], self._watchdog_ms, self._heartbeat_ms, self.odometry_every,
            self.schema_hash, self.protocol_version, self.max_speed_mm_s, self.ramp_mm_s_per_ms, self.status_every,
            self.poll_budget_ms, self.build_id, self.auth_key or bytes(16), int(self.require_auth), self.unique_id,
        )
        if status != 0:
            raise SettingError(f"the C firmware refused its configuration (status {status}) for robot {self.robot_id}")
        self._wire = wire
        self.boot_id = None
        self._refresh()

    # --- the RobotFirmware protocol -------------------------------------------------------------

    @property
    def booted(self) -> bool:
        return self.boot_id is not None

    @property
    def speed_mm_s(self) -> np.ndarray:
        """(2,) float64 wheel speeds applied now (what the HAL's set_wheels was last given), mm/s."""
        return np.array([self._signed(5), self._signed(6)], dtype=np.float64)

    def boot(self, now_s: float, travel_mm: np.ndarray) -> list[WireUnit]:
        """Power up (again): new boot id and session, odometry from zero, latched; return the hello
        (Heartbeat, Status, Identity)."""
        if self._wire is None:
            raise UsageError("CRobotFirmware needs its wire (wire= or use_wire()) before boot()")
        if self._epoch is None:
            self._epoch = now_s
        self._lib.colony_mock_robot_set_random(self._robot, int(self._rng.integers(0, 1 << 16)))
        self._inputs(now_s, travel_mm)
        self._lib.colony_fw_boot(self._fw)
        units = self._take()
        self.boot_id = int(self._state[2])
        return units

    def receive(self, unit: WireUnit, now_s: float, ranges_mm: np.ndarray, travel_mm: np.ndarray) -> list[WireUnit]:
        """Run the timers, then hand one unit from the host's side to the C code (a :class:`CanFrame`,
        a ``can.Message``, or serial bytes in any chunking): its receive interrupt, its ring, then
        (unless :meth:`hold_receive`) its main loop's decoder. Returns what it sent."""
        if not self.booted:
            return []
        self._ranges = range_codes(ranges_mm)
        self._inputs(now_s, travel_mm)
        self._lib.colony_fw_poll(self._fw)
        if isinstance(unit, CanFrame):
            data = bytes(unit.data)
            self._lib.colony_mock_robot_can_rx(self._robot, unit.arbitration_id, data, len(data), int(unit.fd))
        elif isinstance(unit, can.Message):
            data = bytes(unit.data)
            self._lib.colony_mock_robot_can_rx(self._robot, unit.arbitration_id, data, len(data), int(unit.is_fd))
        else:
            data = bytes(unit)
            self._lib.colony_mock_robot_serial_rx(self._robot, data, len(data))
        self._lib.colony_mock_robot_drain(self._robot)
        return self._take()

    def tick(self, now_s: float, travel_mm: np.ndarray) -> list[WireUnit]:
        """Run the timers (stop input, watchdog, ramp, heartbeats, status) and the main loop at ``now_s``."""
        if not self.booted:
            return []
        self._inputs(now_s, travel_mm)
        self._lib.colony_mock_robot_drain(self._robot)
        self._lib.colony_fw_poll(self._fw)
        return self._take()

    def next_event_s(self) -> float:
        """When :meth:`tick` next has something to do, s."""
        if self._epoch is None or not self.booted:
            return math.inf
        return self._epoch + (self._now_ms + int(self._state[8])) / 1000.0

    def snapshot(self) -> FirmwareSnapshot:
        state = self._state
        counters = FirmwareCounters(**{name: int(state[_COUNTERS_AT + i]) for i, name in enumerate(_COUNTER_NAMES)})
        return FirmwareSnapshot(
            robot_id=self.robot_id,
            state=RobotState(state[0]),
            errors=HealthFlags(state[1]),
            boot_id=int(state[2]),
            session=int(state[11]),
            latch_reason=LatchReason(state[12]),
            last_command_seq=int(state[3]),
            speed_mm_s=self.speed_mm_s,
            commands_received=int(state[4]),
            last_obeyed_s=self.last_obeyed_s,
            hardware=HealthFlags(state[13]),
            boots=int(state[9]),
            counters=counters,
        )

    # --- test hooks -------------------------------------------------------------------------------

    def hang(self, duration_s: float) -> None:
        """Make the next HAL call that reads the hardware (at the next poll) take ``duration_s``."""
        self._lib.colony_mock_robot_hang(self._robot, max(0, round(duration_s * 1000)))

    def hold_receive(self, held: bool = True) -> None:
        """While held, the main loop leaves the receive ring alone (it fills, then drops and reports)."""
        self._held = bool(held)
        self._lib.colony_mock_robot_hold(self._robot, int(self._held))

    @property
    def last_kick_s(self) -> float | None:
        """When the firmware last kicked the hardware watchdog (colony seconds), None if never."""
        if self._epoch is None or not self._state[15]:
            return None
        return self._epoch + self._state[14] / 1000.0

    @property
    def kicks(self) -> int:
        """How many times the firmware kicked the hardware watchdog."""
        return int(self._state[15])

    @property
    def queued(self) -> int:
        """CAN frames waiting in the receive ring."""
        return int(self._state[16])

    # --- state, as the old interface had it -------------------------------------------------------

    @property
    def state(self) -> RobotState:
        return RobotState(self._state[0])

    @property
    def errors(self) -> HealthFlags:
        return HealthFlags(self._state[1])

    @property
    def session(self) -> int:
        return int(self._state[11])

    @property
    def latch_reason(self) -> LatchReason:
        return LatchReason(self._state[12])

    @property
    def last_command_seq(self) -> int:
        return int(self._state[3])

    @property
    def commands_received(self) -> int:
        return int(self._state[4])

    @property
    def last_obeyed_s(self) -> float:
        if self._epoch is None or not self.commands_received and self._state[7] == 0:
            return 0.0
        return self._epoch + self._state[7] / 1000.0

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
    def counters(self) -> FirmwareCounters:
        return self.snapshot().counters

    @property
    def frames_refused(self) -> int:
        """Frames addressed to this robot that its C decoders refused (CRC, length, values)."""
        counters = self.counters
        return counters.crc_failures + counters.length_failures

    def reboot(self, now_s: float, travel_mm: np.ndarray) -> list[WireUnit]:
        """Reset, as a brown-out would; same as :meth:`boot`."""
        return self.boot(now_s, travel_mm)

    def receive_wire(self, wire: Any, now_s: float, ranges_mm: np.ndarray, travel_mm: np.ndarray) -> list[SentFrame]:
        """:meth:`receive`, its units decoded (the interface the mock colony had before RobotFirmware)."""
        return [self._decoded(unit) for unit in self.receive(wire, now_s, ranges_mm, travel_mm)]

    def poll(self, now_s: float, travel_mm: np.ndarray) -> list[SentFrame]:
        """:meth:`tick`, its units decoded (the interface the mock colony had before RobotFirmware)."""
        return [self._decoded(unit) for unit in self.tick(now_s, travel_mm)]

    @staticmethod
    def _decoded(unit: WireUnit) -> SentFrame:
        if isinstance(unit, CanFrame):
            return SentFrame(decode_can(unit.arbitration_id, unit.data, is_fd=unit.fd),
                             (unit.arbitration_id, unit.data, unit.fd))
        return SentFrame(decode_frame(unit[:-1]).message, unit)

    # --- plumbing ---------------------------------------------------------------------------------

    def _signed(self, index: int) -> int:
        value = int(self._state[index])
        return value - (1 << 32) if value & 0x80000000 else value

    def _inputs(self, now_s: float, travel_mm: np.ndarray) -> None:
        epoch = self._epoch if self._epoch is not None else now_s
        self._now_ms = max(0, math.floor((now_s - epoch) * 1000.0 + 1e-6))
        travel = np.asarray(travel_mm, dtype=np.float64)
        whole = np.clip(np.trunc(travel + np.copysign(0.5, travel)), -(2**31), 2**31 - 1)
        self._travel[0], self._travel[1] = int(whole[0]), int(whole[1])
        ranges = np.ascontiguousarray(self._ranges, dtype=np.uint16)
        self._lib.colony_mock_robot_inputs(
            self._robot, self._now_ms & 0xFFFFFFFF, ranges.ctypes.data, int(self.sensor_status) & _STATUS_BITS,
            self._travel, int(self.hardware) & _HARDWARE_BITS, int(bool(self.stop_input)),
        )

    def _refresh(self) -> None:
        self._lib.colony_mock_robot_state(self._robot, self._state)

    def _take(self) -> list[WireUnit]:
        length = int(self._lib.colony_mock_robot_take_outbox(self._robot, self._outbox, _OUTBOX))
        self._refresh()
        if self._state[10]:
            raise UsageError(f"robot {self.robot_id}: the C firmware's outbox overflowed")
        raw = self._outbox.raw[:length]
        units: list[WireUnit] = []
        at = 0
        while at < length:
            size, fd, ident = raw[at], bool(raw[at + 1]), raw[at + 2] | raw[at + 3] << 8
            data = raw[at + 4:at + 4 + size]
            at += 4 + size
            units.append(data if ident == _SERIAL_ID else CanFrame(ident, data, fd))
        return units
