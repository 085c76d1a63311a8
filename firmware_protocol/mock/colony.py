"""A loopback colony: mock firmware for every robot, a plugged-in physics, served on a bus or ptys.

Each robot runs the Python firmware (:class:`MockRobotFirmware`) or, with ``firmware="c"``, the
robots' C firmware itself (:class:`~firmware_protocol.mock.c_firmware.CRobotFirmware`), which then
reads the host's frames and writes its own as wire bytes.

Two threads run while it is started: the physics thread advances the world every ``dt_s`` with
each robot's applied wheel speeds, and the I/O thread reads the host's frames, runs every
robot's firmware (commands, watchdog, heartbeats) and writes the robots' frames through the
fault injector. The host side is exactly the code that runs on hardware::

    mock = MockColony(physics, faults=FaultPlan(drop=0.05))
    mock.serve_can("test-channel-17")
    with mock, Link(CanTransport(interface="virtual", channel="test-channel-17")) as link:
        link.start()
"""

from __future__ import annotations

import threading
import time
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, replace
from typing import Any, cast

import numpy as np
import numpy.typing as npt

from firmware_protocol.errors import SettingError, SettingTypeError, UsageError
from firmware_protocol.host.link_config import positive_number
from firmware_protocol.wire.messages import Message
from firmware_protocol.mock.physics import Physics
from firmware_protocol.wire.schema import COLONY_ROBOT_IDS, SCHEMA_HASH
from firmware_protocol.wire.vocabulary import HealthFlags, RobotState
from firmware_protocol.mock.c_firmware import CRobotFirmware, SentFrame
from firmware_protocol.mock.faults import HARDWARE_HEALTH, FaultCounters, FaultInjector, FaultPlan, OutgoingFrame
from firmware_protocol.mock.firmware import MockRobotFirmware
from firmware_protocol.mock.media import CanBusMedium, Medium, PtySerialMedium

__all__ = ["MockColony", "RobotSnapshot", "FIRMWARES"]

FIRMWARES = ("python", "c")
"""The firmwares a mock robot can run: the Python state machine, or the robots' C code."""

_IO_POLL_S = 0.005
_JOIN_TIMEOUT_S = 2.0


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


class MockColony:
    """Mock robots around a physics, answering the host as the protocol says.

    Args:
        physics: the world; ``physics.num_robots`` must equal ``len(robot_ids)``.
        robot_ids: the robots' ids, rows of the physics in this order.
        faults: what to inject into mock-to-host traffic (None: nothing).
        watchdog_s: every robot's command watchdog time, s. The default 0.1 s is the firmware's:
            five periods at 50 Hz, so four lost commands in a row are tolerated while a robot at
            its top speed (200 mm/s) travels about 20 mm at most once its host is gone. A host
            that stalls for 100 ms therefore stops every robot, as it must; tests that are not
            about the watchdog pass a longer one (see docs/bridge.md).
        heartbeat_s: every robot's heartbeat period, s.
        odometry_every: each robot sends an Odometry after every this many commands.
        seed: seeds the robots' boot ids.
        schema_hashes: robot id to the schema hash its firmware claims, to emulate robots
            flashed from another schema (default: this host's).
        firmware: "python" (:class:`MockRobotFirmware`) or "c" (the robots' C firmware, built
            with the system C compiler on first use; see ``firmware_protocol.mock.c_library``).
    """

    def __init__(
        self,
        physics: Physics,
        *,
        robot_ids: Iterable[int] = COLONY_ROBOT_IDS,
        faults: FaultPlan | None = None,
        watchdog_s: float = 0.1,
        heartbeat_s: float = 0.1,
        odometry_every: int = 1,
        seed: int = 0,
        schema_hashes: Mapping[int, int] | None = None,
        firmware: str = "python",
    ):
        if firmware not in FIRMWARES:
            raise SettingError(f"firmware must be one of {FIRMWARES}, got {firmware!r}")
        ids = tuple(robot_ids)
        hashes = dict(schema_hashes or {})
        if not set(hashes) <= set(ids):
            raise SettingError(f"schema_hashes names robots {sorted(set(hashes) - set(ids))} not in {ids}")
        if not ids or len(set(ids)) != len(ids):
            raise SettingError(f"robot_ids must be distinct, at least one; got {ids!r}")
        if faults is not None and isinstance(faults, FaultPlan):
            strangers = sorted({robot for robot, _, _ in faults.health} - set(ids))
            if strangers:
                raise SettingError(f"FaultPlan.health names robots {strangers} not in {ids}")
        if physics.num_robots != len(ids):
            raise SettingError(f"the physics has {physics.num_robots} robots, robot_ids names {len(ids)}: {ids}")
        positive_number("physics", "dt_s", physics.dt_s)
        if faults is not None and not isinstance(faults, FaultPlan):
            raise SettingTypeError(f"faults must be a FaultPlan or None, got {type(faults).__name__}")
        self.physics = physics
        self.robot_ids = ids
        self.faults = faults if faults is not None else FaultPlan()
        seeds = np.random.SeedSequence(seed).spawn(len(ids))
        self.firmware = firmware
        kind = CRobotFirmware if firmware == "c" else MockRobotFirmware
        self._firmware: list[MockRobotFirmware | CRobotFirmware] = [
            kind(
                robot_id, watchdog_s=watchdog_s, heartbeat_s=heartbeat_s, odometry_every=odometry_every,
                seed=seeds[row], schema_hash=hashes.get(robot_id, SCHEMA_HASH),
            )
            for row, robot_id in enumerate(ids)
        ]
        self._row = {robot_id: row for row, robot_id in enumerate(ids)}
        self._lock = threading.Lock()
        self._stopping = threading.Event()
        self._threads: list[threading.Thread] = []
        self._medium: Medium | None = None
        self._injector: FaultInjector | None = None
        self._silent: set[int] = set()
        self._outbox: list[Message | SentFrame] = []
        self._reboots = 0
        self._silenced = 0
        self._health_injections = 0
        self._health_due: list[tuple[float, int, HealthFlags]] = []  # (monotonic s, row, flags) of the plan
        self._hang_up = False
        self._started = False
        self._stopped = False
        self.failure: BaseException | None = None
        """The exception that ended the I/O or physics thread, if one did."""
        self._ranges = np.array(physics.ranges_mm(), dtype=np.float32)
        self._travel = np.array(physics.wheel_travel_mm(), dtype=np.float64)
        self._moving: npt.NDArray[np.bool_] = np.zeros(len(ids), bool)
        self._moved_until_s = np.zeros(len(ids))  # end of each robot's last tick with its wheels turning, s
        self._wheels_stopped_s: dict[int, float] = {}

    # --- serving --------------------------------------------------------------------------

    def serve_can(self, channel: str, *, fd: bool = False, interface: str = "virtual", **bus_options: Any) -> None:
        """Serve the robots on a python-can bus: ``virtual`` (this process; ``channel`` unique per
        test) or ``udp_multicast`` (other processes too; ``channel`` a multicast group, and a
        ``port`` among ``bus_options``).

        With ``fd`` robots send whole SensorReport frames (CAN FD), else two halves.
        """
        self._attach(CanBusMedium(self.robot_ids, channel, fd=fd, interface=interface, **bus_options))

    def serve_serial(self, shared: bool = True) -> list[str]:
        """Serve the robots on pseudo-terminals; return the host-side device paths for ``SerialTransport``.

        One path when ``shared``, else one per robot in ``robot_ids`` order.
        """
        medium = PtySerialMedium(self.robot_ids, shared=shared)
        self._attach(medium)
        return list(medium.paths)

    def _attach(self, medium: Medium) -> None:
        if self._medium is not None:
            medium.close()
            raise UsageError("this MockColony already serves a bus or terminals; make another")
        if self._stopped:
            medium.close()
            raise UsageError("this MockColony is stopped; make another")
        self._medium = medium
        self._injector = FaultInjector(self.faults, serial=medium.serial, bus_error=medium.bus_error)
        wire = "serial" if medium.serial else "can_fd" if getattr(medium, "fd", False) else "can"
        for firmware in self._firmware:
            if isinstance(firmware, CRobotFirmware):
                firmware.use_wire(wire)

    # --- life cycle -----------------------------------------------------------------------

    def __enter__(self) -> MockColony:
        if not self._started:
            self.start()
        return self

    def __exit__(self, *exc_info: object) -> None:
        self.stop()

    def start(self) -> None:
        """Boot every robot (each sends its BOOT heartbeat) and start the physics and I/O threads."""
        if self._medium is None:
            raise UsageError("call serve_can() or serve_serial() before start()")
        if self._started or self._stopped:
            raise UsageError("a MockColony starts once")
        self._started = True
        now = time.monotonic()
        with self._lock:
            if self._injector is not None:  # attached with the medium
                self._injector.start(now)
            self._health_due = sorted((now + at_s, self._row[robot], flags) for robot, at_s, flags in self.faults.health)
            for row, firmware in enumerate(self._firmware):
                self._outbox.extend(firmware.boot(now, self._travel[row]))
        self._threads = [
            threading.Thread(target=self._guard, args=(self._physics_loop,), name="mock-colony-physics", daemon=True),
            threading.Thread(target=self._guard, args=(self._io_loop,), name="mock-colony-io", daemon=True),
        ]
        for thread in self._threads:
            thread.start()

    def stop(self) -> None:
        """Stop the threads and release the bus or terminals; idempotent."""
        if self._stopped:
            return
        self._stopped = True
        self._stopping.set()
        for thread in self._threads:
            thread.join(_JOIN_TIMEOUT_S)
        if self._medium is not None:
            self._medium.close()

    # --- inspection and faults ------------------------------------------------------------

    def applied_speeds_mm_s(self) -> np.ndarray:
        """Return the (R, 2) float64 wheel speeds the robots apply now, mm/s."""
        with self._lock:
            return np.array([firmware.speed_mm_s for firmware in self._firmware], dtype=np.float64)

    def robot_state(self, robot_id: int) -> RobotSnapshot:
        """Return a snapshot of one robot's firmware."""
        firmware = self._firmware[self._index(robot_id)]
        with self._lock:
            return RobotSnapshot(
                robot_id, firmware.state, firmware.errors, firmware.boot_id or 0, firmware.last_command_seq,
                firmware.speed_mm_s.copy(), robot_id in self._silent, firmware.commands_received,
                firmware.last_obeyed_s, self._wheels_stopped_s.get(robot_id), bool(self._moving[self._row[robot_id]]),
                firmware.hardware,
            )

    def reboot(self, robot_id: int) -> None:
        """Reset one robot now: new boot id, motors off and latched until CLEAR_FAULTS, BOOT heartbeat sent."""
        row = self._index(robot_id)
        with self._lock:
            self._outbox.extend(self._firmware[row].reboot(time.monotonic(), self._travel[row]))
            self._reboots += 1

    def inject_health(self, robot_id: int, flags: HealthFlags) -> None:
        """Make one robot's hardware report ``flags`` from now on (``HealthFlags(0)`` clears them).

        MOTOR_FAULT puts the robot in FAULT until a CLEAR_FAULTS command finds it cleared;
        SENSOR_FAULT, LOW_BATTERY and BUS_ERROR are reported in its heartbeats (a heartbeat goes
        out at once when a flag appears) and SENSOR_FAULT in its sensor reports.
        """
        row = self._index(robot_id)
        if not isinstance(flags, HealthFlags) or flags & ~HARDWARE_HEALTH:
            raise SettingError(f"inject_health takes HealthFlags of {HARDWARE_HEALTH!r}, got {flags!r}")
        with self._lock:
            self._set_health(row, flags, time.monotonic())

    def _set_health(self, row: int, flags: HealthFlags, now_s: float) -> None:
        """With the lock held: the robot's hardware reports ``flags`` from ``now_s``; its firmware reads them at once."""
        firmware = self._firmware[row]
        firmware.hardware = flags
        self._health_injections += flags != 0
        if firmware.booted:
            self._outbox.extend(firmware.poll(now_s, self._travel[row]))

    def silence(self, robot_id: int, silent: bool = True) -> None:
        """Make one robot send nothing (it still hears and obeys), or speak again."""
        self._index(robot_id)
        with self._lock:
            if silent:
                self._silent.add(robot_id)
            else:
                self._silent.discard(robot_id)

    def unplug(self, robot_id: int, duration_s: float) -> None:
        """Take one robot off the wire for ``duration_s`` s from now: it hears and sends nothing, its
        firmware runs on (so its watchdog trips if it was driven), and then it is plugged back in."""
        self._index(robot_id)
        duration = positive_number("MockColony.unplug", "duration_s", duration_s)
        if self._injector is None:
            raise UsageError("call serve_can() or serve_serial() before unplug()")
        with self._lock:
            self._injector.unplug(robot_id, time.monotonic(), duration)

    def bus_off(self) -> None:
        """Fail the wire hard: a bus-off error frame on CAN, the terminals hung up on serial."""
        self._hang_up = True

    @property
    def injected(self) -> FaultCounters:
        """What was injected so far: the fault plan's counts, reboots and silenced frames."""
        with self._lock:
            base = self._injector.counters if self._injector is not None else FaultCounters()
            return replace(base, reboots=self._reboots, silenced=self._silenced, health=self._health_injections)

    @property
    def overruns(self) -> int:
        """Writes cut short because the host did not read (serial); not injected faults."""
        return self._medium.overruns if self._medium is not None else 0

    def _index(self, robot_id: int) -> int:
        try:
            return self._row[robot_id]
        except KeyError:
            raise SettingError(f"robot {robot_id!r} is not in this colony {self.robot_ids}") from None

    # --- threads --------------------------------------------------------------------------

    def _guard(self, loop) -> None:
        try:
            loop()
        except BaseException as err:  # noqa: BLE001 - kept for the test to inspect
            if not self._stopping.is_set():
                self.failure = err
                self._stopping.set()

    def _physics_loop(self) -> None:
        dt = float(self.physics.dt_s)
        start = time.monotonic()
        tick = 0
        while True:
            tick += 1
            wait = start + tick * dt - time.monotonic()
            if wait < -dt:
                tick = int((time.monotonic() - start) // dt) + 1
                wait = start + tick * dt - time.monotonic()
            if self._stopping.wait(max(0.0, wait)):
                return
            # One tick is atomic for the firmware: a command is handled wholly before it (the tick
            # drives with its speeds) or after it (its report sees the tick's world), never while
            # a tick with the old speeds is under way that its report would not show.
            # The firmware's timers run at the tick's time too, as a robot's timer interrupt would:
            # no tick drives a robot whose watchdog expired, however late the I/O thread is.
            tick_s = start + tick * dt
            with self._lock:
                for row, firmware in enumerate(self._firmware):
                    if firmware.next_event_s() <= tick_s:
                        self._outbox.extend(firmware.poll(tick_s, self._travel[row]))
                speeds = np.array([firmware.speed_mm_s for firmware in self._firmware], dtype=np.float64)
                moving = cast("npt.NDArray[np.bool_]", speeds.any(axis=1))  # (R,) from (R, 2)
                # A robot that came to rest did so when its last driven tick ended.
                for row in np.flatnonzero(self._moving & ~moving).tolist():
                    self._wheels_stopped_s[self.robot_ids[row]] = float(self._moved_until_s[row])
                self._moving = moving
                self._moved_until_s[moving] = tick_s + dt
                self.physics.advance(speeds)
                self._ranges = np.array(self.physics.ranges_mm(), dtype=np.float32)
                self._travel = np.array(self.physics.wheel_travel_mm(), dtype=np.float64)

    def _io_loop(self) -> None:
        # The loop starts only after _attach has set both.
        medium, injector = cast(Medium, self._medium), cast(FaultInjector, self._injector)
        firmware = self._firmware
        while not self._stopping.is_set():
            if self._hang_up:
                self._hang_up = False
                medium.hang_up()
            with self._lock:
                wake = min(min(fw.next_event_s() for fw in firmware), injector.next_due_s())
                if self._health_due:
                    wake = min(wake, self._health_due[0][0])
                has_outbox = bool(self._outbox)
            wait = 0.0 if has_outbox else min(_IO_POLL_S, max(0.0, wake - time.monotonic()))
            incoming = medium.receive(wait)
            now = time.monotonic()
            frames: list[OutgoingFrame] = []
            with self._lock:
                while self._health_due and self._health_due[0][0] <= now:
                    _, row, flags = self._health_due.pop(0)
                    self._set_health(row, flags, now)
                ranges, travel = self._ranges, self._travel
                out: list[Message | SentFrame] = self._outbox
                self._outbox = []
                for port, message, wire in incoming:
                    for robot_id in medium.recipients(port, message):
                        if injector.unplugged(robot_id, now):
                            injector.lose_incoming(message)
                            continue
                        row = self._row[robot_id]
                        robot = firmware[row]
                        if isinstance(robot, CRobotFirmware):
                            out.extend(robot.receive_wire(wire, now, ranges[row], travel[row]))
                        else:
                            out.extend(robot.receive(message, now, ranges[row], travel[row]))
                for row, fw in enumerate(firmware):
                    if fw.next_event_s() <= now:
                        out.extend(fw.poll(now, travel[row]))
                for item in out:
                    message = item.message if isinstance(item, SentFrame) else item
                    if injector.unplugged(message.robot_id, now):
                        injector.lose_outgoing(message)
                        continue
                    if message.robot_id in self._silent:
                        self._silenced += 1
                        continue
                    if isinstance(item, SentFrame):
                        frames.append(medium.frame(item.message, item.wire))
                    else:
                        frames.extend(medium.encode(item))
                injector.submit(frames, now)
                due = injector.due(now)
            if due:
                medium.write(due)
