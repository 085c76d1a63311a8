"""A robot's firmware as the protocol says, in Python: a sans-IO state machine over wire units.

:class:`MockRobotFirmware` implements :class:`~firmware_protocol.mock.robot_firmware.RobotFirmware`
exactly as ``c/colony_firmware.c`` does: wire units in (CAN frames, or serial bytes in any
chunking), decoded here with the Python codec, corrupt ones included; wire units out; times are
the caller's seconds, turned into whole milliseconds on the robot's clock (from its first boot).
``tests/firmware_protocol/mock/test_firmwares_agree.py`` feeds both firmwares the same units and
asserts equal states, counters and replies. The rules, numbered as in the design of issue 23
(``colony_firmware.h`` has the same list; ``docs/bridge.md`` explains them):

- **Boot**: new ``boot_id`` and ``session`` (independent 16-bit draws), wheels 0, latched
  (STOPPED, latch reason BOOT); the hello is a heartbeat in state BOOT, a Status, an Identity
  and both counter messages (the counters' zero baseline); the stop input is read at once.
- **1 Emergency stop**: any frame with the stop's identity latches (EMERGENCY_STOP) whatever its
  payload: CAN id 0x000, any length; serial kind 0 to robot 0 or this robot whose CRC-16 checks,
  any version and length. ``unknown_stops`` when the payload is not one byte of a StopReason.
  Heartbeat, Status, Identity (and the counters when due) go out at every stop.
- **Latch** (a stop, a STOP command, the watchdog, a motor fault, the stop input): wheels 0 at
  once; ``session`` one more when the robot was released, else only the reason changes. A
  heartbeat (with Status and Identity) goes out at once when the state or reason changes.
- **2 Command**: fresh when no command was taken yet or ``(seq - newest) mod 2**16`` is in
  1..32767, else stale (counted, not obeyed, not answered). A fresh one is taken (the
  heartbeat's ``last_command_seq``), answered by a report (and an odometry every
  ``odometry_every``-th), and obeyed unless latched: STOP latches, no ENABLE idles (wheels 0 at
  once), ENABLE runs at the speeds clamped to ``max_speed_mm_s`` (``speed_clamps``).
- **3 Ramp**: the applied speed moves toward the target by at most ``ramp_mm_s_per_ms`` times
  the whole ms since the last ramp update (at most ``watchdog_ms``); an update is an obeyed
  command, a tick's step, or a brake, an accepted Release included (so the first command after
  a release ramps from there). ``ramp_clamps`` when a command's target is not reached at once.
- **4 Release**: while latched, with the current ``boot_id`` and ``session`` and the stop input
  inactive, frees the robot (FAULT only once the hardware's MOTOR_FAULT is gone; the watchdog
  trip is cleared either way); commands are then taken from ``first_seq`` on. A wrong boot id
  or session is counted stale. Every Release that decodes is answered by a Status (stale ones,
  ones the stop input refuses, ones to a released robot too).
- **5 Watchdog**: RUNNING with no obeyed command for ``watchdog_ms`` latches (WATCHDOG). The
  hardware watchdog is the mock's (:attr:`last_kick_s`: every call that returns kicks it).
- **6 Motor fault** latches in FAULT. **7 Stop input**: read at every tick, command and release
  (after the health): latches (STOP_INPUT), and a heartbeat goes out only when that changes.
- **8 Authentication** (``auth_key``; ``require_auth``): a frame is decoded first (its length,
  then its CRC-8), so a corrupt one is counted as corrupt. SecureCommand / SecureRelease whose
  freshness is above the last taken and whose MAC checks for this boot carry a command or
  release; a robot without a key takes none. With ``require_auth`` a plain Command or Release
  that checks out is ignored. Every refusal here is ``unauthenticated``.
- **9 What it says**: heartbeats every ``heartbeat_s``; with each one while latched a Status and
  an Identity; with every ``status_every``-th heartbeat (every heartbeat counts, the hello's and
  the latches' too) a Status, an Identity, a ReceiveCounters and a SafetyCounters, in that order.

What it counts (:class:`~firmware_protocol.mock.robot_firmware.FirmwareCounters`) is the C
firmware's too: what it refuses on the wire (frames, CRC and length failures, overruns, unknown
stops) is counted by its :class:`~firmware_protocol.mock.firmware_wire.FirmwareWire`, which also
encodes its replies; what the rules refuse or cut (stale commands and releases, clamps, watchdog
trips, unauthenticated frames) here. ``docs/bridge.md`` ("What it counts") has the table.
"""

from __future__ import annotations

import math

import numpy as np

from firmware_protocol.errors import SettingError
from firmware_protocol.mock.firmware_wire import FirmwareWire, StopFrame
from firmware_protocol.mock.robot_firmware import FirmwareCounters, FirmwareSnapshot, WireUnit
from firmware_protocol.mock.settings import FirmwareSettings, firmware_settings
from firmware_protocol.wire import auth
from firmware_protocol.wire.messages import (
    RANGE_BITS, Command, Heartbeat, Identity, Message, Odometry, ReceiveCounters, Release, SafetyCounters,
    SecureCommand, SecureRelease, SensorReport, Status,
)
from firmware_protocol.wire.schema import MAX_ROBOT_ID, RANGE_COUNT, RANGE_MAX_MM, is_robot_id
from firmware_protocol.wire.vocabulary import (
    CommandFlags, HealthFlags, LatchReason, RobotState, SensorStatus,
)

__all__ = ["MockRobotFirmware"]

_HALF = 1 << 15
_NEW_FLAGS = HealthFlags.SENSOR_FAULT | HealthFlags.LOW_BATTERY | HealthFlags.MOTOR_FAULT
_COUNTER_WIDTHS = {"watchdog_trips": 4, "unknown_stops": 8, "bus_off_count": 8}


class MockRobotFirmware:
    """One robot's firmware in Python.

    Args:
        robot_id: the robot's id, 1..31.
        settings: what it is built with (default: :class:`FirmwareSettings`'s defaults).
        seed: seeds its boot ids and sessions; None draws fresh entropy.
        unique_id: what its Identity says its hardware's unique id is (u32).
        wire: "can", "can_fd" or "serial": how it encodes what it sends (classic CAN: a sensor
            report in two halves). ``require_auth`` on classic CAN is refused.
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
        **overrides,
    ):
        owner = type(self).__name__
        if not is_robot_id(robot_id):
            raise SettingError(f"{owner}.robot_id must be an int in 1..{MAX_ROBOT_ID}, got {robot_id!r}")
        if type(unique_id) is not int or not 0 <= unique_id < 1 << 32:
            raise SettingError(f"{owner}.unique_id must be an int in 0..2**32-1, got {unique_id!r}")
        self.settings = firmware_settings(owner, settings, **overrides)
        self.settings.check_wire(owner, wire)
        self.robot_id = robot_id
        self.unique_id = unique_id
        self.wire = wire
        s = self.settings
        self._watchdog_ms, self._heartbeat_ms = s.watchdog_ms, s.heartbeat_ms
        self._rng = np.random.default_rng(seed)
        self.hardware = HealthFlags(0)
        """What the hardware reports now (MOTOR_FAULT, SENSOR_FAULT, LOW_BATTERY, BUS_ERROR); the mock sets it."""
        self.stop_input = False
        """The robot's hardware stop input (a button or stop circuit) is active; the mock sets it."""
        self.state = RobotState.BOOT
        self.errors = HealthFlags(0)
        self.boot_id: int | None = None
        self.session = 0
        self.latch_reason = LatchReason.BOOT
        self.boots = 0
        self.commands_received = 0
        self.last_kick_s = -math.inf
        self._epoch: float | None = None
        self._now_ms = 0
        self._counts = dict.fromkeys(FirmwareCounters.__dataclass_fields__, 0)
        self._wire = FirmwareWire(robot_id, wire, self._counts)
        self._reset_boot_state()

    def _reset_boot_state(self) -> None:
        self._applied = (0, 0)
        self._target = (0, 0)
        self._newest_seq: int | None = None
        self._last_obeyed_ms: int | None = None
        self._last_ramp_ms = 0
        self._next_heartbeat_ms = 0
        self._odometry_countdown = self.settings.odometry_every
        self._status_countdown = 1  # the hello carries everything
        self._last_freshness = 0
        self._bus_error = False
        self._travel_at_boot = np.zeros(2)

    # --- RobotFirmware ----------------------------------------------------------------------

    @property
    def booted(self) -> bool:
        return self.boot_id is not None

    @property
    def latched(self) -> bool:
        """True while STOPPED or in FAULT: wheels held at zero until a fresh Release."""
        return self.state in (RobotState.STOPPED, RobotState.FAULT, RobotState.BOOT)

    @property
    def speed_mm_s(self) -> np.ndarray:
        """(2,) float64 wheel speeds applied now, mm/s (left, right)."""
        return np.array(self._applied, dtype=np.float64)

    @property
    def last_command_seq(self) -> int:
        """The newest command taken (0 before one): what the heartbeat reports."""
        return self._newest_seq if self._newest_seq is not None else 0

    @property
    def counters(self) -> FirmwareCounters:
        return FirmwareCounters(**self._counts)

    def boot(self, now_s: float, travel_mm: np.ndarray) -> list[WireUnit]:
        """Power up or reset: new boot id and session, wheels 0, latched (BOOT); return the hello and what follows it."""
        if self._epoch is None:
            self._epoch = now_s
        self._clock(now_s)
        previous = self.boot_id
        boot_id = int(self._rng.integers(0, 1 << 16))
        while boot_id == previous:
            boot_id = int(self._rng.integers(0, 1 << 16))
        self.boot_id = boot_id
        self.session = int(self._rng.integers(0, 1 << 16))
        self.boots += 1
        self._counts.update(dict.fromkeys(self._counts, 0))  # in place: the wire counts into it too
        self._reset_boot_state()
        self._travel_at_boot = np.array(travel_mm, dtype=np.float64)
        self.commands_received = 0
        self._wire.reset()
        self.state = RobotState.STOPPED
        self.latch_reason = LatchReason.BOOT
        self.errors = HealthFlags(0)
        out: list[Message] = []
        self._heartbeat(out, state=RobotState.BOOT)
        self._check_inputs(out)
        return self._finish(out, now_s)

    def receive(self, unit: WireUnit, now_s: float, ranges_mm: np.ndarray, travel_mm: np.ndarray) -> list[WireUnit]:
        """Take one wire unit from the host's side (any frame, valid or not) after running the timers; return the replies.

        ``ranges_mm`` (7,) are the range readings now, mm (NaN or negative: BLOCKED; above 4093
        or infinite: NO_ECHO); ``travel_mm`` (2,) the world's wheel travel, mm.
        """
        if not self.booted:
            return []
        self._clock(now_s)
        out = self._timers()
        for received in self._wire.receive(unit):  # lazily: each frame counted when the one before is handled
            if isinstance(received, StopFrame):
                self._latch(LatchReason.EMERGENCY_STOP, out, always_tell=True)
            else:
                self._on_message(received, out, ranges_mm, travel_mm)
        return self._finish(out, now_s)

    def tick(self, now_s: float, travel_mm: np.ndarray) -> list[WireUnit]:
        """Run the timers at ``now_s`` (stop input, health, watchdog, ramp, heartbeats); return what they send."""
        if not self.booted:
            return []
        self._clock(now_s)
        return self._finish(self._timers(), now_s)

    def next_event_s(self) -> float:
        """When :meth:`tick` next has something to do, s: 1 ms ahead while ramping."""
        if self._epoch is None or not self.booted:
            return math.inf
        due = self._next_heartbeat_ms
        if self.state is RobotState.RUNNING and self._last_obeyed_ms is not None:
            due = min(due, self._last_obeyed_ms + self._watchdog_ms + 1)
        if self._applied != self._target:
            due = min(due, self._now_ms + 1)
        return self._epoch + due / 1000.0

    def snapshot(self) -> FirmwareSnapshot:
        obeyed = 0.0 if self._last_obeyed_ms is None or self._epoch is None else self._epoch + self._last_obeyed_ms / 1000
        return FirmwareSnapshot(
            self.robot_id, self.state, self.errors, self.boot_id or 0, self.session, self.latch_reason,
            self.last_command_seq, self.speed_mm_s, self.commands_received, obeyed, self.hardware, self.boots,
            self.counters,
        )

    def note_overrun(self, count: int = 1) -> None:
        """The receive queue before the firmware dropped ``count`` frames (the mock's hang queue does)."""
        self._wire.note_overrun(count)

    # --- plumbing ---------------------------------------------------------------------------

    def _clock(self, now_s: float) -> None:
        epoch = self._epoch if self._epoch is not None else now_s
        self._now_ms = max(self._now_ms, math.floor((now_s - epoch) * 1000.0 + 1e-6))

    def _finish(self, out: list[Message], now_s: float) -> list[WireUnit]:
        self.last_kick_s = now_s  # the call returned within its budget: the hardware watchdog is fed
        return [unit for message in out for unit in self._wire.encode(message)]

    # --- rules ------------------------------------------------------------------------------

    def _on_message(self, message: Message, out: list[Message], ranges: np.ndarray, travel: np.ndarray) -> None:
        key = self.settings.auth_key
        taken: Command | Release
        if isinstance(message, (SecureCommand, SecureRelease)):
            if key is None or message.freshness <= self._last_freshness or not auth.verify(message, key, self.boot_id or 0):
                self._counts["unauthenticated"] += 1
                return
            self._last_freshness = message.freshness
            taken = message.command if isinstance(message, SecureCommand) else message.release
        elif self.settings.require_auth:
            self._counts["unauthenticated"] += 1
            return
        elif isinstance(message, (Command, Release)):
            taken = message
        else:  # the wire passes on only these four
            return
        if isinstance(taken, Command):
            self._on_command(taken, out, ranges, travel)
        else:
            self._on_release(taken, out)

    def _on_command(self, command: Command, out: list[Message], ranges: np.ndarray, travel: np.ndarray) -> None:
        seq = command.seq
        if self._newest_seq is not None and not 0 < (seq - self._newest_seq) & 0xFFFF < _HALF:
            self._counts["stale_commands"] += 1
            return
        self._newest_seq = seq
        self.commands_received += 1
        self._check_inputs(out)
        if not self.latched:
            flags = command.flags
            if CommandFlags.STOP in flags:
                self._latch(LatchReason.HOST_STOP, out)
            elif CommandFlags.ENABLE not in flags:
                self.state = RobotState.IDLE
                self._brake()
                self._last_obeyed_ms = self._now_ms
            else:
                self.state = RobotState.RUNNING
                self._last_obeyed_ms = self._now_ms
                limit = self.settings.max_speed_mm_s
                wanted = [int(v) for v in command.speed_mm_s.tolist()]
                target = tuple(max(-limit, min(limit, v)) for v in wanted)
                self._counts["speed_clamps"] += target != tuple(wanted)
                self._target = (target[0], target[1])
                self._ramp(count=True)
        out.append(self._report(seq, ranges))
        self._odometry_countdown -= 1
        if self._odometry_countdown == 0:
            self._odometry_countdown = self.settings.odometry_every
            out.append(Odometry(self.robot_id, seq, np.asarray(travel, dtype=np.float64) - self._travel_at_boot))

    def _on_release(self, release: Release, out: list[Message]) -> None:
        self._check_inputs(out)
        if self.latched and not self.stop_input:
            if release.boot_id != self.boot_id or release.session != self.session:
                self._counts["stale_releases"] += 1
            else:
                self.errors &= ~HealthFlags.WATCHDOG_TRIPPED
                if self.state is not RobotState.FAULT or HealthFlags.MOTOR_FAULT not in self.hardware:
                    self.state = RobotState.IDLE
                    self.latch_reason = LatchReason.NONE
                    self._newest_seq = (release.first_seq - 1) & 0xFFFF
                    self._brake()
        out.append(self._status())

    def _timers(self) -> list[Message]:
        out: list[Message] = []
        self._check_inputs(out)
        now = self._now_ms
        if (
            self.state is RobotState.RUNNING and self._last_obeyed_ms is not None
            and now - self._last_obeyed_ms > self._watchdog_ms
        ):
            self._counts["watchdog_trips"] += 1
            self.errors |= HealthFlags.WATCHDOG_TRIPPED
            self._latch(LatchReason.WATCHDOG, out, always_tell=True)
        if self._applied != self._target:
            self._ramp(count=False)
        if now >= self._next_heartbeat_ms:
            due = self._next_heartbeat_ms + self._heartbeat_ms
            self._heartbeat(out)
            self._next_heartbeat_ms = due if due > now else now + self._heartbeat_ms
        return out

    def _check_inputs(self, out: list[Message]) -> None:
        """Read the hardware's health, then the stop input: FAULT, a heartbeat at once for a new flag, latch."""
        before = self.errors
        if HealthFlags.BUS_ERROR in self.hardware:
            self._bus_error = True
        self.errors = self._current_errors()
        if HealthFlags.MOTOR_FAULT in self.hardware and self.state is not RobotState.FAULT:
            self._latch(LatchReason.MOTOR_FAULT, out)
        elif self.errors & ~before & _NEW_FLAGS:
            self._heartbeat(out)
        if self.stop_input:
            self._latch(LatchReason.STOP_INPUT, out)

    def _latch(self, reason: LatchReason, out: list[Message], *, always_tell: bool = False) -> None:
        state = RobotState.FAULT if reason is LatchReason.MOTOR_FAULT or self.state is RobotState.FAULT else RobotState.STOPPED
        changed = state is not self.state or reason is not self.latch_reason
        if not self.latched:
            self.session = (self.session + 1) & 0xFFFF
        self.state, self.latch_reason = state, reason
        self._brake()
        if changed or always_tell:
            self._heartbeat(out)

    def _brake(self) -> None:
        """Wheels to zero at once: braking is never ramped."""
        self._applied = self._target = (0, 0)
        self._last_ramp_ms = self._now_ms

    def _ramp(self, *, count: bool) -> None:
        elapsed = min(self._now_ms - self._last_ramp_ms, self._watchdog_ms)
        step = self.settings.ramp_mm_s_per_ms * elapsed
        moved = tuple(max(v - step, min(v + step, t)) for v, t in zip(self._applied, self._target))
        if count and moved != self._target:
            self._counts["ramp_clamps"] += 1
        self._applied = (moved[0], moved[1])
        self._last_ramp_ms = self._now_ms

    # --- what it says -------------------------------------------------------------------------

    def _current_errors(self) -> HealthFlags:
        hardware = self.hardware & ~HealthFlags.BUS_ERROR & ~HealthFlags.WATCHDOG_TRIPPED
        latched = self.errors & HealthFlags.WATCHDOG_TRIPPED
        return HealthFlags(latched | hardware | (HealthFlags.BUS_ERROR if self._bus_error else 0))

    def _heartbeat(self, out: list[Message], state: RobotState | None = None) -> None:
        """A heartbeat now (BUS_ERROR then reported), and what goes with it; the next one a period later."""
        self.errors = self._current_errors()
        s = self.settings
        out.append(Heartbeat(
            self.robot_id, state if state is not None else self.state, self.errors, self.last_command_seq,
            self.boot_id or 0, s.protocol_version, s.schema_hash,
        ))
        self._bus_error = False
        self.errors = self._current_errors()
        self._next_heartbeat_ms = self._now_ms + self._heartbeat_ms
        self._status_countdown -= 1
        full = self._status_countdown == 0
        if full:
            self._status_countdown = s.status_every
        if full or self.latched:
            out.append(self._status())
            out.append(Identity(self.robot_id, self.unique_id, s.build_id, s.protocol_version))
        if full:
            c = self._counts
            out.append(ReceiveCounters(
                self.robot_id, *(c[name] & 0xFFFF for name in ("frames", "crc_failures", "length_failures", "overruns"))
            ))
            out.append(SafetyCounters(
                self.robot_id, c["speed_clamps"] & 0xFFFF, c["ramp_clamps"] & 0xFFFF, c["stale_commands"] & 0xFFFF,
                c["stale_releases"] & 0xFF, c["unauthenticated"] & 0xFF,
            ))

    def _status(self) -> Status:
        c = self._counts
        return Status(
            self.robot_id, self.boot_id or 0, self.session, self.latch_reason,
            *(c[name] & ((1 << width) - 1) for name, width in _COUNTER_WIDTHS.items()),
        )

    def _report(self, seq: int, ranges_mm: np.ndarray) -> SensorReport:
        ranges = np.asarray(ranges_mm, dtype=np.float64)
        if ranges.shape != (RANGE_COUNT,):
            raise SettingError(f"ranges_mm must have shape ({RANGE_COUNT},), got {ranges.shape}")
        blocked_mask = np.isnan(ranges) | (ranges < 0.0)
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
