"""Seeded fault injection on the mock colony's traffic to the host, counting exactly what it did.

:class:`FaultPlan` says what to inject; :class:`FaultInjector` applies it to the frames the mock
robots send (never to the host's frames) and keeps :class:`FaultCounters`, so a test can compare
what the link counted with what was done. Per frame, in this order: drop; on serial, corrupt one
byte (never into 0x00, so the frame stays one frame) or else truncate it (its delimiter kept, so
the next frame survives); duplicate an intact frame; then, per batch of frames sent together,
swap neighbours (reorder); delay each frame by a uniform draw from ``delay_s``; and after every
``bus_error_every``-th frame put out a bus error (CAN: an error frame; serial: a burst of line
noise ending in a delimiter). Each corrupted, truncated or noise frame is exactly one frame the
host's decoder drops. Apart from the per-frame faults, ``unplug`` takes robots off the wire
for a while (as a pulled connector would): an unplugged robot neither hears the host nor sends
anything, while its firmware runs on (its watchdog trips, its heartbeats go nowhere).
"""

from __future__ import annotations

import heapq
import math
from collections.abc import Callable, Hashable, Sequence
from dataclasses import dataclass, fields
from typing import Any

import numpy as np

from firmware_protocol.errors import SettingError
from firmware_protocol.wire.messages import Command, Message, SecureCommand, SensorHigh, SensorLow, SensorReport
from firmware_protocol.wire.vocabulary import HealthFlags

__all__ = ["FaultPlan", "FaultCounters", "FaultInjector", "OutgoingFrame"]

_SENSOR_TYPES = (SensorLow, SensorHigh, SensorReport)


def _timed(field: str, value: object, third: str) -> list[tuple[int, float, object]]:
    """Check ``FaultPlan.<field>``: (robot_id, at_s, <third>) triples, robot ids >= 1, times finite and >= 0."""
    try:
        items = tuple(tuple(item) for item in value)  # type: ignore[attr-defined]
    except TypeError:
        raise SettingError(f"FaultPlan.{field} must be (robot_id, at_s, {third}) triples, got {value!r}") from None
    out = []
    for item in items:
        if len(item) != 3:
            raise SettingError(f"FaultPlan.{field} entries are (robot_id, at_s, {third}), got {item!r}")
        robot_id, at_s, other = item
        if type(robot_id) is not int or robot_id < 1:
            raise SettingError(f"FaultPlan.{field} robot id must be an int >= 1, got {robot_id!r} in {item!r}")
        seconds = _seconds(at_s)
        if seconds is None or seconds < 0:
            raise SettingError(f"FaultPlan.{field} at_s must be a finite number >= 0 of seconds, got {item!r}")
        out.append((robot_id, seconds, other))
    return out


def _seconds(value: object) -> float | None:
    """``value`` as a float if it is a finite int or float (not a bool), else None."""
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        return None
    return float(value)


def _unplugs(value: object) -> tuple[tuple[int, float, float], ...]:
    """Check ``FaultPlan.unplug``: (robot_id, at_s, duration_s) triples, durations finite and > 0."""
    out = []
    for robot_id, at_s, duration_s in _timed("unplug", value, "duration_s"):
        seconds = _seconds(duration_s)
        if seconds is None or seconds <= 0:
            raise SettingError(
                f"FaultPlan.unplug duration_s must be a finite number > 0 of seconds, got {(robot_id, at_s, duration_s)!r}"
            )
        out.append((robot_id, at_s, seconds))
    return tuple(out)


HARDWARE_HEALTH = HealthFlags.MOTOR_FAULT | HealthFlags.SENSOR_FAULT | HealthFlags.LOW_BATTERY | HealthFlags.BUS_ERROR
"""The health flags a robot's hardware reports (and the mock can inject); WATCHDOG_TRIPPED is the firmware's."""


def _health(value: object) -> tuple[tuple[int, float, HealthFlags], ...]:
    """Check ``FaultPlan.health``: (robot_id, at_s, flags) triples, flags within HARDWARE_HEALTH."""
    out = []
    for robot_id, at_s, flags in _timed("health", value, "flags"):
        if isinstance(flags, bool) or not isinstance(flags, int) or flags < 0 or flags & ~int(HARDWARE_HEALTH):
            raise SettingError(
                f"FaultPlan.health flags must be HealthFlags of {HARDWARE_HEALTH!r}, got {(robot_id, at_s, flags)!r}"
            )
        out.append((robot_id, at_s, HealthFlags(flags)))
    return tuple(out)


def _probability(name: str, value: object) -> None:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not 0 <= value <= 1:
        raise SettingError(f"FaultPlan.{name} must be a probability in 0..1, got {value!r}")


@dataclass(frozen=True, slots=True)
class FaultPlan:
    """What to inject into mock-to-host traffic, with which probability per frame.

    Attributes:
        drop: probability a frame is lost.
        duplicate: probability an intact frame is sent twice.
        reorder: probability a frame swaps places with the next one of the same batch.
        delay_s: (low, high) extra latency per frame, drawn uniformly, s.
        corrupt_serial: probability one byte of a serial frame is altered.
        truncate_serial: probability a serial frame loses its tail.
        bus_error_every: put out a bus error after every this many frames (None: never).
        unplug: (robot_id, at_s, duration_s) triples: that robot is off the wire (hears and sends
            nothing) from ``at_s`` after the colony started, for ``duration_s``, s.
        health: (robot_id, at_s, flags) triples: from ``at_s`` after the colony started that
            robot's hardware reports ``flags`` (HealthFlags; 0 clears), as ``MockColony.inject_health``.
        seed: seeds the generator; the same seed and traffic give the same faults.
    """

    drop: float = 0.0
    duplicate: float = 0.0
    reorder: float = 0.0
    delay_s: tuple[float, float] = (0.0, 0.0)
    corrupt_serial: float = 0.0
    truncate_serial: float = 0.0
    bus_error_every: int | None = None
    unplug: tuple[tuple[int, float, float], ...] = ()
    health: tuple[tuple[int, float, HealthFlags], ...] = ()
    seed: int = 0

    def __post_init__(self) -> None:
        for name in ("drop", "duplicate", "reorder", "corrupt_serial", "truncate_serial"):
            _probability(name, getattr(self, name))
        try:
            low, high = (float(v) for v in self.delay_s)
        except (TypeError, ValueError):
            raise SettingError(f"FaultPlan.delay_s must be (low, high) seconds, got {self.delay_s!r}") from None
        if not (math.isfinite(low) and math.isfinite(high) and 0 <= low <= high):
            raise SettingError(f"FaultPlan.delay_s must satisfy 0 <= low <= high, finite; got {self.delay_s!r}")
        object.__setattr__(self, "delay_s", (low, high))
        every = self.bus_error_every
        if every is not None and (type(every) is not int or every < 1):
            raise SettingError(f"FaultPlan.bus_error_every must be None or an int >= 1, got {every!r}")
        object.__setattr__(self, "unplug", _unplugs(self.unplug))
        object.__setattr__(self, "health", _health(self.health))
        if type(self.seed) is not int or self.seed < 0:
            raise SettingError(f"FaultPlan.seed must be an int >= 0, got {self.seed!r}")


@dataclass(frozen=True, slots=True)
class FaultCounters:
    """What the mock colony injected (a snapshot).

    Attributes:
        frames: frames the robots offered for sending.
        dropped: frames lost.
        duplicated: extra copies sent.
        reordered: neighbour swaps.
        delayed: frames sent with extra latency.
        corrupted: serial frames with one byte altered.
        truncated: serial frames cut short.
        bus_errors: error frames (CAN) or noise bursts (serial) put out.
        damaged_reports: distinct (robot, seq) sensor reports of which a frame was dropped,
            corrupted or truncated, or that an unplugged robot never sent (it did not hear the
            command, or could not answer), so the host cannot have received them whole.
        duplicated_sensor_frames: extra copies of sensor frames (halves or whole reports).
        reboots: robot reboots made by ``MockColony.reboot``.
        silenced: messages a silenced robot did not send.
        unplugs: times a robot was unplugged (by the plan or ``MockColony.unplug``).
        unplugged_commands: host commands an unplugged robot did not hear.
        unplugged_messages: messages an unplugged robot did not send.
        health: ``MockColony.inject_health`` calls that set flags (not the ones clearing them).
    """

    frames: int = 0
    dropped: int = 0
    duplicated: int = 0
    reordered: int = 0
    delayed: int = 0
    corrupted: int = 0
    truncated: int = 0
    bus_errors: int = 0
    damaged_reports: int = 0
    duplicated_sensor_frames: int = 0
    reboots: int = 0
    silenced: int = 0
    unplugs: int = 0
    unplugged_commands: int = 0
    unplugged_messages: int = 0
    health: int = 0

    def __post_init__(self) -> None:
        for item in fields(self):
            value = getattr(self, item.name)
            if type(value) is not int or value < 0:
                raise SettingError(f"FaultCounters.{item.name} must be an int >= 0, got {value!r}")


@dataclass(frozen=True, slots=True)
class OutgoingFrame:
    """One frame a mock robot sends: the message, its encoded form and the port it leaves by."""

    message: Message
    wire: Any
    port: int = 0


class FaultInjector:
    """Applies a :class:`FaultPlan` to batches of outgoing frames and schedules their release.

    Args:
        plan: what to inject.
        serial: the wire units are serial frames (``bytes`` ending in 0x00) rather than CAN frames.
        bus_error: returns the wire unit of one bus error.
    """

    def __init__(self, plan: FaultPlan, *, serial: bool, bus_error: Callable[[], Any]):
        self.plan = plan
        self.serial = serial
        self._bus_error = bus_error
        self._rng = np.random.default_rng(plan.seed)
        self._queue: list[tuple[float, int, int, Any]] = []
        self._order = 0
        self._emitted = 0
        self._damaged: set[Hashable] = set()
        self._count = {item.name: 0 for item in fields(FaultCounters)}
        self._delay = plan.delay_s[1] > 0
        self._unplugged: dict[int, float] = {}  # robot id -> monotonic time it is plugged back in, s
        self._scheduled: list[tuple[float, int, float]] = []  # (at, robot id, duration s), from start()

    def start(self, now_s: float) -> None:
        """Anchor the plan's unplug times at ``now_s``, the moment the colony started."""
        self._scheduled = sorted((now_s + at_s, robot, duration_s) for robot, at_s, duration_s in self.plan.unplug)

    def unplug(self, robot_id: int, now_s: float, duration_s: float) -> None:
        """Take ``robot_id`` off the wire from ``now_s`` for ``duration_s`` s (longer if it already is)."""
        self._unplugged[robot_id] = max(self._unplugged.get(robot_id, now_s), now_s + duration_s)
        self._count["unplugs"] += 1

    def unplugged(self, robot_id: int, now_s: float) -> bool:
        """True while ``robot_id`` is off the wire at ``now_s`` (the plan's unplugs start when due)."""
        while self._scheduled and self._scheduled[0][0] <= now_s:
            at_s, robot, duration_s = self._scheduled.pop(0)
            self.unplug(robot, at_s, duration_s)
        until = self._unplugged.get(robot_id)
        if until is None:
            return False
        if now_s < until:
            return True
        del self._unplugged[robot_id]
        return False

    def lose_incoming(self, message: Message) -> None:
        """Count a host message an unplugged robot did not hear; a command's report will never come."""
        if isinstance(message, (Command, SecureCommand)):
            self._count["unplugged_commands"] += 1
            self._damaged.add((message.robot_id, message.seq))

    def lose_outgoing(self, message: Message) -> None:
        """Count a message an unplugged robot could not send."""
        self._count["unplugged_messages"] += 1
        self._damage(message)

    @property
    def counters(self) -> FaultCounters:
        """Snapshot of what was injected (``reboots`` and ``silenced`` are the colony's to add)."""
        return FaultCounters(**{**self._count, "damaged_reports": len(self._damaged)})

    def submit(self, frames: Sequence[OutgoingFrame], now_s: float) -> None:
        """Take one batch of frames sent together at ``now_s``; they become :meth:`due` later."""
        plan, rng = self.plan, self._rng
        batch: list[tuple[int, Any]] = []
        for frame in frames:
            self._count["frames"] += 1
            if plan.drop and rng.random() < plan.drop:
                self._count["dropped"] += 1
                self._damage(frame.message)
                continue
            wire = frame.wire
            if self.serial and plan.corrupt_serial and rng.random() < plan.corrupt_serial:
                wire = self._corrupt(wire)
                self._count["corrupted"] += 1
                self._damage(frame.message)
            elif self.serial and plan.truncate_serial and rng.random() < plan.truncate_serial:
                wire = self._truncate(wire)
                self._count["truncated"] += 1
                self._damage(frame.message)
            elif plan.duplicate and rng.random() < plan.duplicate:
                batch.append((frame.port, wire))
                self._count["duplicated"] += 1
                if isinstance(frame.message, _SENSOR_TYPES):
                    self._count["duplicated_sensor_frames"] += 1
            batch.append((frame.port, wire))
        if plan.reorder:
            index = 0
            while index < len(batch) - 1:
                if rng.random() < plan.reorder:
                    batch[index], batch[index + 1] = batch[index + 1], batch[index]
                    self._count["reordered"] += 1
                    index += 2
                else:
                    index += 1
        for port, wire in batch:
            due = now_s
            if self._delay:
                extra = float(rng.uniform(*plan.delay_s))
                due += extra
                self._count["delayed"] += extra > 0
            self._push(due, port, wire)
            self._emitted += 1
            if plan.bus_error_every is not None and self._emitted % plan.bus_error_every == 0:
                self._push(due, port, self._bus_error())
                self._count["bus_errors"] += 1

    def due(self, now_s: float) -> list[tuple[int, Any]]:
        """Return the (port, wire unit) pairs whose time has come, in sending order."""
        out = []
        queue = self._queue
        while queue and queue[0][0] <= now_s:
            _, _, port, wire = heapq.heappop(queue)
            out.append((port, wire))
        return out

    def next_due_s(self) -> float:
        """When the next held frame or unplug is due, s (infinity when none is)."""
        due = self._queue[0][0] if self._queue else math.inf
        return min(due, self._scheduled[0][0]) if self._scheduled else due

    def _push(self, due: float, port: int, wire: Any) -> None:
        heapq.heappush(self._queue, (due, self._order, port, wire))
        self._order += 1

    def _damage(self, message: Message) -> None:
        if isinstance(message, _SENSOR_TYPES):
            self._damaged.add((message.robot_id, message.seq))

    def _corrupt(self, wire: bytes) -> bytes:
        data = bytearray(wire)
        index = int(self._rng.integers(0, len(data) - 1))
        mask = int(self._rng.integers(1, 256))
        if mask == data[index]:
            mask = mask % 255 + 1
        data[index] ^= mask
        return bytes(data)

    def _truncate(self, wire: bytes) -> bytes:
        keep = int(self._rng.integers(1, len(wire) - 1))
        return wire[:keep] + wire[-1:]
