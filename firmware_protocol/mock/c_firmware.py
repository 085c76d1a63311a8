"""The C firmware (``c/colony_firmware.c``) as a mock robot: a :class:`RobotFirmware` beside the Python one.

Its hardware layer (``c/colony_mock_hal.c``) is plain memory: before each call the mock writes
the clock (ms since the robot was first booted), the ranges as wire codes, odometry in whole mm,
the hardware's health and the stop input; after it, it reads the wheel speeds the firmware applied
and the frames it sent, exactly as it put them on the wire (CAN frames, or COBS serial frames with
its own frame counter). Every unit from the host's side reaches the C code as it was on the wire,
corrupt ones too: first its receive-interrupt entry point (where an emergency stop latches), then
a receive ring of 16 CAN frames or 256 serial bytes that drops and reports what does not fit,
then the main loop's decoder, so the C decoders and refusal counters are the ones under test.

C-only test hooks: :meth:`hang` (the next HAL call takes that long, so that poll misses its
budget and does not kick the hardware watchdog; :attr:`last_kick_s` tells when it last did),
:meth:`hold_receive` (the main loop stops emptying the ring). The colony's own hang
(``MockColony.hang``) works on either firmware by not running it.
"""

from __future__ import annotations

import ctypes
import math

import numpy as np

from firmware_protocol.errors import SettingError, UsageError
from firmware_protocol.mock.c_library import load_library
from firmware_protocol.mock.robot_firmware import CanFrame, FirmwareCounters, FirmwareSnapshot, WireUnit
from firmware_protocol.mock.settings import FirmwareSettings, firmware_settings
from firmware_protocol.wire.schema import MAX_ROBOT_ID, RANGE_COUNT, RANGE_MAX_MM, is_robot_id
from firmware_protocol.wire.vocabulary import HealthFlags, LatchReason, RangeSentinel, RobotState, SensorStatus

__all__ = ["CRobotFirmware", "WIRES", "range_codes"]

WIRES = {"can": 0, "can_fd": 1, "serial": 2}
"""The wires the C firmware speaks, as ``colony_wire_t`` values."""
_SERIAL_ID = 0xFFFF
_SERIAL_RING = 256
"""The mock HAL's serial receive ring, bytes (RX_BYTES in colony_mock_hal.c)."""
_OUTBOX = 4096
_STATE_FIELDS = 30
_COUNTERS_AT = 17
_COUNTER_NAMES = (
    "frames", "crc_failures", "length_failures", "overruns", "speed_clamps", "ramp_clamps", "stale_commands",
    "stale_releases", "unauthenticated", "unknown_stops", "watchdog_trips", "bus_off_count", "send_failures",
)
_HARDWARE_BITS = 0x1E
_STATUS_BITS = 0x03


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
    """One robot running the C firmware (implements :class:`~firmware_protocol.mock.robot_firmware.RobotFirmware`).

    It takes the arguments of :class:`~firmware_protocol.mock.firmware.MockRobotFirmware`, checked
    by the same table (:mod:`~firmware_protocol.mock.settings`, whose bounds are the C config's),
    so the colony's firmware table makes either alike.

    Args:
        robot_id: 1..31.
        settings: what it is built with (default: :class:`FirmwareSettings`'s defaults); they
            become its ``colony_fw_config_t``.
        seed: seeds its boot ids and sessions (the mock HAL's ``random16``); None draws fresh entropy.
        unique_id: what its Identity reports (the mock HAL's ``unique_id()``, u32).
        wire: "can", "can_fd" or "serial"; ``require_auth`` on classic CAN is refused.
        library: the loaded firmware library (default: built or named as
            :func:`~firmware_protocol.mock.c_library.library_path` says).
        **overrides: settings by name (``watchdog_s=2.0``), checked as :class:`FirmwareSettings`.
    """

    def __init__(
        self,
        robot_id: int,
        settings: FirmwareSettings | None = None,
        *,
        seed: int | np.random.SeedSequence | None = None,
        unique_id: int = 0,
        wire: str = "can",
        library: ctypes.CDLL | None = None,
        **overrides,
    ):
        owner = type(self).__name__
        if not is_robot_id(robot_id):
            raise SettingError(f"{owner}.robot_id must be an int in 1..{MAX_ROBOT_ID}, got {robot_id!r}")
        if type(unique_id) is not int or not 0 <= unique_id < 1 << 32:
            raise SettingError(f"{owner}.unique_id must be an int in 0..2**32-1, got {unique_id!r}")
        self.settings = s = firmware_settings(owner, settings, **overrides)
        s.check_wire(owner, wire)
        self.robot_id = robot_id
        self.unique_id = unique_id
        self.wire = wire
        self._rng = np.random.default_rng(seed)
        self._lib = library if library is not None else load_library()
        self._memory = ctypes.create_string_buffer(int(self._lib.colony_mock_robot_size()))
        self._robot = ctypes.addressof(self._memory)
        self._fw = self._lib.colony_mock_robot_firmware(self._robot)
        self._epoch: float | None = None
        self._now_ms = 0
        self._booted = False
        self._ranges = np.full(RANGE_COUNT, int(RangeSentinel.NO_ECHO), np.uint16)
        self._travel = (ctypes.c_int32 * 2)()
        self._state = (ctypes.c_uint32 * _STATE_FIELDS)()
        self._outbox = ctypes.create_string_buffer(_OUTBOX)
        self.hardware = HealthFlags(0)
        """What the hardware reports now (MOTOR_FAULT, SENSOR_FAULT, LOW_BATTERY, BUS_ERROR); the mock sets it."""
        self.sensor_status = SensorStatus(0)
        """BUMPER and STALE as the sensors say now (HAL read_sensor_status); a test may set them."""
        self.stop_input = False
        """The hardware stop input (HAL read_stop_input): while True the robot latches and refuses releases."""
        status = self._lib.colony_mock_robot_init(
            self._robot, robot_id, WIRES[wire], s.watchdog_ms, s.heartbeat_ms, s.odometry_every, s.schema_hash,
            s.protocol_version, s.max_speed_mm_s, s.ramp_mm_s_per_ms, s.status_every, s.poll_budget_ms, s.build_id,
            s.auth_key or bytes(16), int(s.require_auth), unique_id,
        )
        if status != 0:  # the settings table holds the C config's bounds: a refusal here is a bug
            raise UsageError(f"colony_fw_init refused robot {robot_id}'s configuration (status {status}): {s}")
        self._refresh()

    # --- the RobotFirmware protocol -------------------------------------------------------------

    @property
    def booted(self) -> bool:
        return self._booted

    @property
    def speed_mm_s(self) -> np.ndarray:
        """(2,) float64 wheel speeds applied now (what the HAL's set_wheels was last given), mm/s."""
        return np.array([self._signed(5), self._signed(6)], dtype=np.float64)

    @property
    def last_kick_s(self) -> float:
        """When the firmware last kicked the hardware watchdog (colony seconds), -inf before it did."""
        if self._epoch is None or not self._state[15]:
            return -math.inf
        return self._epoch + self._state[14] / 1000.0

    def boot(self, now_s: float, travel_mm: np.ndarray) -> list[WireUnit]:
        """Power up (again): new boot id and session, odometry from zero, latched (BOOT); return the
        hello (Heartbeat, Status, Identity, ReceiveCounters, SafetyCounters)."""
        if self._epoch is None:
            self._epoch = now_s
        self._lib.colony_mock_robot_set_random(self._robot, int(self._rng.integers(0, 1 << 16)))
        self._inputs(now_s, travel_mm)
        self._lib.colony_fw_boot(self._fw)
        self._booted = True
        return self._take()

    def receive(self, unit: WireUnit, now_s: float, ranges_mm: np.ndarray, travel_mm: np.ndarray) -> list[WireUnit]:
        """Run the timers (a poll), then hand one unit from the host's side (a :class:`CanFrame`, or
        serial bytes in any chunking) to the C code: its receive interrupt, its ring, then (unless
        :meth:`hold_receive`) its main loop's decoder. Returns what it sent."""
        if not self._booted:
            return []
        self._ranges = range_codes(ranges_mm)
        self._inputs(now_s, travel_mm)
        self._lib.colony_fw_poll(self._fw)
        if isinstance(unit, CanFrame):
            data = bytes(unit.data)
            self._lib.colony_mock_robot_can_rx(self._robot, unit.arbitration_id, data, len(data), int(unit.fd))
            self._lib.colony_mock_robot_drain(self._robot)
            return self._take()
        # A UART's bytes come a few at a time and the main loop keeps up (unless held): the ring
        # takes the chunk a ring at a time, and what the firmware sent leaves after each.
        data = bytes(unit)
        units = self._take()
        for at in range(0, len(data), _SERIAL_RING):
            piece = data[at:at + _SERIAL_RING]
            self._lib.colony_mock_robot_serial_rx(self._robot, piece, len(piece))
            self._lib.colony_mock_robot_drain(self._robot)
            units += self._take()
        return units

    def tick(self, now_s: float, travel_mm: np.ndarray) -> list[WireUnit]:
        """The main loop at ``now_s``: what waits in the ring, then a poll (stop input, health,
        watchdog, ramp, heartbeats, status, the hardware watchdog's kick)."""
        if not self._booted:
            return []
        self._inputs(now_s, travel_mm)
        self._lib.colony_mock_robot_drain(self._robot)
        self._lib.colony_fw_poll(self._fw)
        return self._take()

    def next_event_s(self) -> float:
        """When :meth:`tick` next has something to do, s."""
        if self._epoch is None or not self._booted:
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

    def note_overrun(self, count: int = 1) -> None:
        """The receive queue before the firmware dropped ``count`` frames: ``colony_fw_note_overrun``."""
        self._lib.colony_fw_note_overrun(self._fw, count)
        self._refresh()

    # --- C-only test hooks ------------------------------------------------------------------------

    def hang(self, duration_s: float) -> None:
        """Make the next HAL call that reads the hardware (at the next poll) take ``duration_s``: the
        robot's clock moves on inside that poll, which then misses its budget and does not kick.
        (``MockColony.hang`` is the colony's hook, for either firmware: it does not run the firmware.)"""
        self._lib.colony_mock_robot_hang(self._robot, max(0, round(duration_s * 1000)))

    def hold_receive(self, held: bool = True) -> None:
        """While held, the main loop leaves the receive ring alone (it fills, then drops and reports)."""
        self._lib.colony_mock_robot_hold(self._robot, int(bool(held)))

    @property
    def kicks(self) -> int:
        """How many times the firmware kicked the hardware watchdog."""
        return int(self._state[15])

    @property
    def queued(self) -> int:
        """CAN frames waiting in the receive ring."""
        return int(self._state[16])

    # --- state, as MockRobotFirmware has it ---------------------------------------------------------

    @property
    def boot_id(self) -> int | None:
        return int(self._state[2]) if self._booted else None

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
    def counters(self) -> FirmwareCounters:
        return self.snapshot().counters

    # --- plumbing ---------------------------------------------------------------------------------

    def _signed(self, index: int) -> int:
        value = int(self._state[index])
        return value - (1 << 32) if value & 0x80000000 else value

    def _inputs(self, now_s: float, travel_mm: np.ndarray) -> None:
        epoch = self._epoch if self._epoch is not None else now_s
        self._now_ms = max(self._now_ms, math.floor((now_s - epoch) * 1000.0 + 1e-6))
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
