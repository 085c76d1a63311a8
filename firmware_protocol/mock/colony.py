"""A loopback colony: mock firmware for every robot, a plugged-in physics, served on a bus or ptys.

Each robot runs a :class:`~firmware_protocol.mock.robot_firmware.RobotFirmware` made by the
firmware table (:mod:`firmware_protocol.mock.firmwares`: the Python firmware, or with
``firmware="c"`` the robots' C firmware itself). Every wire unit the host puts on the wire, corrupt
ones too, reaches the firmware of every robot that hears it, which decodes it itself; what a
firmware sends goes on the wire as it sent it.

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
from dataclasses import replace
from typing import Any, cast

import numpy as np
import numpy.typing as npt

from firmware_protocol.errors import SettingError, SettingTypeError, UsageError
from firmware_protocol.host.link_config import positive_number
from firmware_protocol.mock.faults import HARDWARE_HEALTH, FaultCounters, FaultInjector, FaultPlan, OutgoingFrame
from firmware_protocol.mock.firmwares import FIRMWARES, firmware_kind
from firmware_protocol.mock.hardware_watchdog import HardwareWatchdogs
from firmware_protocol.mock.media import CanBusMedium, Medium, PtySerialMedium
from firmware_protocol.mock.physics import Physics
from firmware_protocol.mock.robot_firmware import RobotFirmware, WireUnit
from firmware_protocol.mock.robot_snapshot import RobotSnapshot
from firmware_protocol.mock.settings import firmware_settings, robot_settings
from firmware_protocol.wire.schema import COLONY_ROBOT_IDS
from firmware_protocol.wire.vocabulary import HealthFlags

__all__ = ["MockColony", "RobotSnapshot", "FIRMWARES"]

_IO_POLL_S = 0.005
_JOIN_TIMEOUT_S = 2.0


class MockColony:
    """Mock robots around a physics, answering the host as the protocol says.

    Args:
        physics: the world; ``physics.num_robots`` must equal ``len(robot_ids)``.
        robot_ids: the robots' ids, rows of the physics in this order.
        faults: what to inject into mock-to-host traffic (None: nothing).
        watchdog_s: every robot's command watchdog time, s. The default 0.1 s is the firmware's:
            five periods at 50 Hz, so four lost commands in a row are tolerated while a robot at
            its top speed travels about 30 mm at most once its host is gone. A host that stalls
            for 100 ms therefore stops every robot, as it must; tests that are not about the
            watchdog pass a longer one (see docs/bridge.md).
        heartbeat_s: every robot's heartbeat period, s.
        odometry_every: each robot sends an Odometry after every this many commands.
        seed: seeds the robots' boot ids, sessions and (by default) unique ids.
        schema_hashes: robot id to the schema hash its firmware claims, to emulate robots
            flashed from another schema (default: this host's).
        firmware: "python" or "c" (:data:`~firmware_protocol.mock.firmwares.FIRMWARES`).
        max_speed_mm_s, ramp_mm_s_per_ms, status_every, build_id, auth_key, require_auth: the
            firmware's build settings (:class:`~firmware_protocol.mock.settings.FirmwareSettings`).
        hardware_watchdog_s: each robot's hardware watchdog, s: a firmware that has not kicked
            it for this long is reset (see :meth:`hang`); None: no hardware watchdog.
        unique_ids: robot id to the u32 unique id its Identity reports (give two robots one id
            to emulate a duplicate); default distinct ids drawn from ``seed``.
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
        max_speed_mm_s: int = 300,
        ramp_mm_s_per_ms: int = 20,
        status_every: int = 10,
        hardware_watchdog_s: float | None = 0.05,
        unique_ids: Mapping[int, int] | None = None,
        build_id: int = 0,
        auth_key: bytes | None = None,
        require_auth: bool = False,
    ):
        self._kind = firmware_kind(firmware)
        ids = tuple(robot_ids)
        if not ids or len(set(ids)) != len(ids):
            raise SettingError(f"robot_ids must be distinct, at least one; got {ids!r}")
        if faults is not None and not isinstance(faults, FaultPlan):
            raise SettingTypeError(f"faults must be a FaultPlan or None, got {type(faults).__name__}")
        if faults is not None:
            strangers = sorted({robot for robot, _, _ in faults.health} - set(ids))
            if strangers:
                raise SettingError(f"FaultPlan.health names robots {strangers} not in {ids}")
        if physics.num_robots != len(ids):
            raise SettingError(f"the physics has {physics.num_robots} robots, robot_ids names {len(ids)}: {ids}")
        positive_number("physics", "dt_s", physics.dt_s)
        if hardware_watchdog_s is not None:
            hardware_watchdog_s = positive_number("MockColony", "hardware_watchdog_s", hardware_watchdog_s)
        self.settings = firmware_settings(
            "MockColony", watchdog_s=watchdog_s, heartbeat_s=heartbeat_s, odometry_every=odometry_every,
            max_speed_mm_s=max_speed_mm_s, ramp_mm_s_per_ms=ramp_mm_s_per_ms, status_every=status_every,
            build_id=build_id, auth_key=auth_key, require_auth=require_auth,
        )
        self._kind.prepare()
        self.physics = physics
        self.robot_ids = ids
        self.firmware = self._kind.name
        self.faults = faults if faults is not None else FaultPlan()
        self._seeds = np.random.SeedSequence(seed).spawn(len(ids) + 1)
        self._robot_settings = robot_settings(self.settings, ids, self._seeds[-1], unique_ids, schema_hashes)
        self.unique_ids = {robot: unique for robot, (_, unique) in self._robot_settings.items()}
        self._firmware: list[RobotFirmware] = []
        self._row = {robot_id: row for row, robot_id in enumerate(ids)}
        self._lock = threading.Lock()
        self._stopping = threading.Event()
        self._threads: list[threading.Thread] = []
        self._medium: Medium | None = None
        self._injector: FaultInjector | None = None
        self._watchdogs = HardwareWatchdogs(len(ids), hardware_watchdog_s)
        self._silent: set[int] = set()
        self._outbox: list[tuple[int, WireUnit]] = []  # (row, unit) sent outside the I/O loop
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
        self.settings.check_wire("MockColony.serve_can", "can_fd" if fd else "can")
        self._attach(CanBusMedium(self.robot_ids, channel, fd=fd, interface=interface, **bus_options))

    def serve_serial(self, shared: bool = True) -> list[str]:
        """Serve the robots on pseudo-terminals; return the host-side device paths for ``SerialTransport``.

        One path when ``shared``, else one per robot in ``robot_ids`` order.
        """
        medium = PtySerialMedium(self.robot_ids, shared=shared)
        self._attach(medium)
        return list(medium.paths)

    def _attach(self, medium: Medium) -> None:
        if self._medium is not None or self._stopped:
            medium.close()
            raise UsageError(f"this MockColony {'is stopped' if self._stopped else 'already serves a wire'}; make another")
        try:
            self._firmware = [
                self._kind.make(
                    robot_id, self._robot_settings[robot_id][0], seed=self._seeds[row],
                    unique_id=self.unique_ids[robot_id], wire=medium.wire,
                )
                for row, robot_id in enumerate(self.robot_ids)
            ]
        except BaseException:
            medium.close()
            raise
        self._medium = medium
        self._injector = FaultInjector(self.faults, serial=medium.serial, bus_error=medium.bus_error)

    # --- life cycle -----------------------------------------------------------------------

    def __enter__(self) -> MockColony:
        if not self._started:
            self.start()
        return self

    def __exit__(self, *exc_info: object) -> None:
        self.stop()

    def start(self) -> None:
        """Boot every robot (each sends its hello) and start the physics and I/O threads."""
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
                self._send(row, firmware.boot(now, self._travel[row]))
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
        """Return the (R, 2) float64 wheel speeds the robots' motors get now, mm/s (0 while reset)."""
        with self._lock:
            return self._speeds()

    def robot_state(self, robot_id: int) -> RobotSnapshot:
        """Return a snapshot of one robot's firmware."""
        row = self._index(robot_id)
        firmware = self._running(row)
        with self._lock:
            snap = firmware.snapshot()
            return RobotSnapshot(
                robot_id, snap.state, snap.errors, snap.boot_id, snap.last_command_seq, self._speeds()[row],
                robot_id in self._silent, snap.commands_received, snap.last_obeyed_s,
                self._wheels_stopped_s.get(robot_id), bool(self._moving[row]), snap.hardware, snap.session,
                snap.latch_reason, snap.counters, self._watchdogs.resets[row], self._watchdogs.hung(row),
            )

    def reboot(self, robot_id: int) -> None:
        """Reset one robot now: new boot id and session, wheels 0, latched until a fresh Release."""
        row = self._index(robot_id)
        firmware = self._running(row)
        with self._lock:
            self._send(row, firmware.boot(time.monotonic(), self._travel[row]))
            self._reboots += 1

    def hang(self, robot_id: int, duration_s: float) -> None:
        """Hang one robot's firmware for ``duration_s`` from now, as a HAL call that does not return.

        The physics goes on with the speeds it last applied until its hardware watchdog resets it
        (:mod:`~firmware_protocol.mock.hardware_watchdog`); without one they turn until the hang ends.
        """
        row = self._index(robot_id)
        self._running(row)
        duration = positive_number("MockColony.hang", "duration_s", duration_s)
        with self._lock:
            self._watchdogs.hang(row, time.monotonic(), duration)

    def press_stop(self, robot_id: int, pressed: bool = True) -> None:
        """Make one robot's hardware stop input active (it latches, STOP_INPUT) or release it."""
        row = self._index(robot_id)
        firmware = self._running(row)
        with self._lock:
            firmware.stop_input = bool(pressed)
            self._poll(row, time.monotonic())

    def inject_health(self, robot_id: int, flags: HealthFlags) -> None:
        """Make one robot's hardware report ``flags`` from now on (``HealthFlags(0)`` clears them): MOTOR_FAULT
        latches it in FAULT; the others are reported in its heartbeats (and SENSOR_FAULT in its reports)."""
        row = self._index(robot_id)
        if not isinstance(flags, HealthFlags) or flags & ~HARDWARE_HEALTH:
            raise SettingError(f"inject_health takes HealthFlags of {HARDWARE_HEALTH!r}, got {flags!r}")
        self._running(row)
        with self._lock:
            self._set_health(row, flags, time.monotonic())

    def _set_health(self, row: int, flags: HealthFlags, now_s: float) -> None:
        """With the lock held: the robot's hardware reports ``flags`` from ``now_s``; its firmware reads them at once."""
        self._firmware[row].hardware = flags
        self._health_injections += flags != 0
        self._poll(row, now_s)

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
        except (KeyError, TypeError):
            raise SettingError(f"robot {robot_id!r} is not in this colony {self.robot_ids}") from None

    def _running(self, row: int) -> RobotFirmware:
        if not self._firmware:
            raise UsageError("the robots' firmware exists once the colony serves: call serve_can() or serve_serial()")
        return self._firmware[row]

    # --- with the lock held -----------------------------------------------------------------

    def _speeds(self) -> np.ndarray:
        """(R, 2) float64 speeds the motors get: the firmware's, 0 for a robot held in reset."""
        speeds = np.array([firmware.speed_mm_s for firmware in self._firmware], dtype=np.float64)
        for row in range(len(self._firmware)):
            if self._watchdogs.wheels_off(row):
                speeds[row] = 0.0
        return speeds

    def _send(self, row: int, units: list[WireUnit]) -> None:
        self._outbox.extend((row, unit) for unit in units)

    def _poll(self, row: int, now_s: float) -> None:
        """Run one robot's timers now, unless it hangs."""
        firmware = self._firmware[row]
        if firmware.booted and not self._watchdogs.hung(row):
            self._send(row, firmware.tick(now_s, self._travel[row]))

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
            # A tick is atomic for the firmware (a command is handled wholly before or after it), and
            # its timers run at the tick's time: no tick drives a robot whose watchdog expired.
            tick_s = start + tick * dt
            with self._lock:
                for row, firmware in enumerate(self._firmware):
                    self._send(row, self._watchdogs.step(row, firmware, tick_s, self._ranges[row], self._travel[row]))
                speeds = self._speeds()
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
        firmware, watchdogs = self._firmware, self._watchdogs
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
                for port, unit in incoming:
                    for robot_id in medium.recipients(port):
                        row = self._row[robot_id]
                        if injector.unplugged(robot_id, now):
                            for message in medium.host_messages(unit):
                                if message.robot_id == robot_id:  # on a shared wire, others' commands are not its loss
                                    injector.lose_incoming(message)
                        elif watchdogs.hung(row):
                            watchdogs.hold(row, unit)
                        else:
                            self._send(row, firmware[row].receive(unit, now, ranges[row], travel[row]))
                for row, fw in enumerate(firmware):
                    if fw.next_event_s() <= now:
                        self._poll(row, now)
                out, self._outbox = self._outbox, []
                for row, unit in out:
                    robot_id = self.robot_ids[row]
                    frame = medium.frame(robot_id, unit)
                    if injector.unplugged(robot_id, now):
                        injector.lose_outgoing(frame.message)
                    elif robot_id in self._silent:
                        self._silenced += 1
                    else:
                        frames.append(frame)
                injector.submit(frames, now)
                due = injector.due(now)
            if due:
                medium.write(due)
