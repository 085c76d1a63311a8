"""What a collection run keeps track of: signals, the progress line, the rows between flushes, and
when and why robots stopped, told in the closing summary."""

from __future__ import annotations

import contextlib
import os
import signal
import sys
import threading
import time
from collections.abc import Iterator, Sequence
from typing import Any

import numpy as np

from colony.hardware.drive import DRIVEN, HALTED
from colony.learning.dataset import DatasetWriter
from colony.logs.link_view import HostClock, link_rows
from firmware_protocol.host.counters import REPORTED_HEALTH
from firmware_protocol.host.link import RobotStatus
from firmware_protocol.wire.vocabulary import HealthFlags

__all__ = ["Progress", "Run", "Signals", "robots_text", "print_summary", "stop_lines", "robot_line"]
WHY = {
    RobotStatus.WATCHDOG: "their watchdog tripped (no command reached them in time: a host stall or lost commands)",
    RobotStatus.REBOOTED: "they rebooted",
    RobotStatus.STOPPED: "an emergency stop or their motors went off (never re-enabled by this tool)",
    RobotStatus.OFFLINE: "they went silent (offline)",
    RobotStatus.INCOMPATIBLE: "rejoined speaking another protocol (never driven again)",
    RobotStatus.FAULT: "they reported a hardware fault (never driven again in this run; mend it, then re-enable)",
}


def health_text(flags: int) -> str:
    """HealthFlags bits as names: 0x0A -> "MOTOR_FAULT, LOW_BATTERY"; "" for none."""
    return ", ".join(str(flag.name) for flag in (HealthFlags.WATCHDOG_TRIPPED, *REPORTED_HEALTH) if flags & flag)


class Signals:
    """SIGINT and SIGTERM end the run: the first raises KeyboardInterrupt, or once :meth:`hold` was
    called waits until the block ends; later ones are ignored, so every exit path runs the whole
    clean-up. :attr:`status` is the exit status, 128 + the first signal."""

    def __init__(self) -> None:
        self.holding = False
        self.first: int | None = None
        self.raised = False
        self._previous: dict[int, Any] = {}

    def __enter__(self) -> Signals:
        if threading.current_thread() is threading.main_thread():  # elsewhere: leave signals alone
            for number in (signal.SIGINT, signal.SIGTERM):
                self._previous[number] = signal.signal(number, self._handle)
        return self

    def _handle(self, signum: int, frame: Any) -> None:
        if self.first is not None:
            return  # the run is ending already: let the clean-up finish
        self.first = signum
        if not self.holding:
            self._raise()

    def _raise(self) -> None:
        self.raised = True
        raise KeyboardInterrupt(f"signal {self.first}")

    @property
    def status(self) -> int:
        """The exit status of an interrupted run: 128 + the first signal (130 for Ctrl-C, 143 for SIGTERM)."""
        return 128 + (self.first or signal.SIGINT)

    def hold(self) -> None:
        """From now on signals wait until the block ends."""
        self.holding = True

    @contextlib.contextmanager
    def deferred(self) -> Iterator[None]:
        """Signals wait while the block runs (a chunk being written); one that came is raised after it."""
        if self.holding:
            yield
            return
        self.holding = True
        try:
            yield
        finally:
            self.holding = False
        if self.first is not None and not self.raised:
            self.holding = True
            self._raise()

    def __exit__(self, *exc: object) -> None:
        for number, handler in self._previous.items():
            if handler is not None:
                signal.signal(number, handler)


class Progress:
    """A live status line on stderr, refreshed at most every half second; its rate is the control loop's."""

    def __init__(self, enabled: bool) -> None:
        self.enabled = enabled and (sys.stderr.isatty() or os.environ.get("COLONY_PROGRESS") == "1")
        self.start: float | None = None
        self.stop: float | None = None
        self.last = 0.0

    def begin(self) -> None:
        """The control loop starts now: start-up (robots answering, files opening) is not in the rate."""
        self.start = time.perf_counter()

    def end_loop(self) -> None:
        """The control loop ended: the shutdown that follows is not in the rate either."""
        if self.start is not None and self.stop is None:
            self.stop = time.perf_counter()

    def update(self, cycles: int, link: Any, force: bool = False) -> None:
        now = time.perf_counter()
        if not self.enabled or self.start is None or (not force and now - self.last < 0.5):
            return
        self.last = now
        counters = link.counters
        statuses = list(link.status.values())
        rate = cycles / max((self.stop or now) - self.start, 1e-9)
        sys.stderr.write(
            f"\rcycles {cycles:>7}  rate {rate:6.1f} Hz  missing {counters.reports_missing:>5}  "
            f"dropped frames {counters.dropped_total:>5}  stale {statuses.count(RobotStatus.STALE):>2}  "
            f"offline {statuses.count(RobotStatus.OFFLINE):>2}  stopped "
            f"{sum(s not in DRIVEN and s is not RobotStatus.OFFLINE for s in statuses):>2}   "
        )
        sys.stderr.flush()

    def end(self) -> None:
        if self.enabled and self.start is not None:
            sys.stderr.write("\n")


class Run:
    """Rows gathered between flushes (written as one checksummed chunk), and what the run saw happen."""

    def __init__(self, robot_ids: tuple[int, ...], period_s: float) -> None:
        self.ids = np.array(robot_ids, dtype=np.int64)
        self.period_s = period_s
        self.parts: list[tuple[np.ndarray, np.ndarray, int, np.ndarray, np.ndarray, float, np.ndarray]] = []
        self.clock = HostClock()
        self.cycles = self.skipped = self.valid = self.reenables = 0
        self.driven = np.ones(len(robot_ids), dtype=bool)
        self.events: list[tuple[int, float, float, RobotStatus, int, int]] = []
        """(step, s into the run, s the cycle was late, status, robot id, health flags) each time a driven
        robot stopped being driven."""
        self.health = np.zeros(len(robot_ids), dtype=np.uint8)
        """The health flags each robot's heartbeats carried at some point of the run (or-ed together)."""
        self.start_s: float | None = None

    def add(self, result: Any, observations: np.ndarray, actions: np.ndarray, valid: np.ndarray,
            driven: np.ndarray, counters: Any) -> None:
        """One cycle's rows; ``counters`` are the link's after it (for the ``link`` column)."""
        step = self.cycles
        self.parts.append((observations, actions, step, valid, np.array(result.travel_mm, dtype=np.float64),
                           self.clock(result.started_s), link_rows(result, counters)))
        self.cycles += 1
        self.valid += int(valid.sum())
        if self.start_s is None:
            self.start_s = result.started_s
        if result.late_s > self.period_s:  # the schedule skipped the slots it missed
            self.skipped += int(result.late_s // self.period_s)
        self.health |= result.health
        for row in np.flatnonzero(self.driven & ~driven):
            self.events.append((step, result.started_s - self.start_s, result.late_s, result.status[row],
                                int(self.ids[row]), int(result.health[row])))
        self.driven = driven

    def flush(self, writer: DatasetWriter | None) -> None:
        """Write the rows gathered since the last flush as one chunk (a drive-only run, no writer, drops them)."""
        # Take the rows first: an interrupt after the write must not write them twice.
        parts, self.parts = self.parts, []
        if not parts or writer is None:
            return
        n = len(self.ids)
        writer.append(
            np.concatenate([p[0] for p in parts]),
            np.concatenate([p[1] for p in parts]),
            np.tile(self.ids, len(parts)),
            np.repeat([p[2] for p in parts], n),
            np.concatenate([p[3] for p in parts]),
            odometry=np.concatenate([p[4] for p in parts]),
            time=np.repeat([p[5] for p in parts], n),
            link=np.concatenate([p[6] for p in parts]),
        )

    def stops(self, final: Sequence[RobotStatus], reenable: bool) -> list[str]:
        """When and why robots stopped being driven, and which are stopped still, in plain words."""
        lines: list[str] = []
        groups: dict[tuple[int, RobotStatus, int], tuple[float, float, list[int]]] = {}
        for step, at_s, late_s, status, robot, health in self.events:
            flags = health if status is RobotStatus.FAULT else 0
            groups.setdefault((step, status, flags), (at_s, late_s, []))[2].append(robot)
        for (step, status, flags), (at_s, late_s, robots) in list(groups.items())[:10]:
            late = f"; this cycle started {late_s:.2f} s late" if late_s > self.period_s else ""
            why = WHY.get(status, status.value)
            if status is RobotStatus.FAULT:
                why = f"{why}: {health_text(flags) or 'state FAULT'}"
            lines.append(f"{robots_text(robots)} stopped at step {step} ({at_s:.2f} s into the run{late}): {why}")
        if len(groups) > 10:
            lines.append(f"... and {len(groups) - 10} more stops")
        halted = [int(robot) for robot, status in zip(self.ids, final) if status in HALTED]
        if halted and not reenable:
            lines.append(f"{robots_text(halted)} were still stopped when the run ended; --reenable would have "
                         "resumed them")
        faulty = [int(robot) for robot, status in zip(self.ids, final) if status is RobotStatus.FAULT]
        if faulty:
            lines.append(f"{robots_text(faulty)} in FAULT when the run ended: not driven since; mend the hardware "
                         "and re-enable")
        for row, robot in enumerate(self.ids.tolist()):
            warnings = int(self.health[row]) & ~int(HealthFlags.MOTOR_FAULT | HealthFlags.WATCHDOG_TRIPPED)
            if warnings:
                lines.append(f"robot {robot} reported {health_text(warnings)}")
        return lines


def robots_text(ids: Sequence[int]) -> str:
    """[1, 2, 3, 5] -> "robots 1-3, 5"; [4] -> "robot 4"."""
    ids = sorted(ids)
    if len(ids) == 1:
        return f"robot {ids[0]}"
    spans, first = [], ids[0]
    for previous, current in zip(ids, [*ids[1:], None]):
        if current != previous + 1:
            spans.append(f"{first}-{previous}" if previous > first else f"{first}")
            first = current
    return "robots " + ", ".join(spans)


def print_summary(prog: str, out: str | None, run: Run, link: Any, rows: int | None, reenable: bool) -> None:
    """The run's closing lines on stdout: rows and how many are valid (or a drive-only run's cycles),
    the link's counts, the stops."""
    counters = link.counters
    if rows is None:
        total = run.cycles * len(run.ids)
        print(f"{prog}: {run.cycles} cycles, {run.skipped} slots skipped, drive only (no --out, nothing recorded); "
              f"{run.valid} of {total} robot-cycles driven on a fresh reading")
    else:
        share = f" ({100 * run.valid / rows:.0f}%)" if rows else ""
        print(f"{prog}: {run.cycles} cycles, {run.skipped} slots skipped, {rows} rows written to {out}; "
              f"{run.valid} of {rows} rows valid{share}")
    print(f"{prog}: {counters.reports_missing} readings missing ({counters.late_reports} late), "
          f"{counters.overtime_reports} came after their deadline and were waited for, "
          f"{counters.watchdog_trips} watchdog trips, {counters.reboots} reboots, {counters.rejoins} rejoins, "
          f"{counters.faults} faults, {run.reenables} re-enables")
    print(f"{prog}: {counters.speed_limited} commands cut to the speed limit or ramp, "
          f"{counters.replayed_heartbeats + counters.junk_heartbeats} heartbeats and {counters.replayed_statuses} "
          f"statuses ignored as replayed or junk, {counters.duplicate_ids} identities of a second robot on an id")
    for line in run.stops([link.status[robot] for robot in run.ids.tolist()], reenable):
        print(f"{prog}: {line}")
    for line in stop_lines(getattr(link, "stop_result", None)):
        print(f"{prog}: {line}")
    for robot_id in run.ids.tolist():
        diagnostics = counters.robots.get(robot_id)
        if diagnostics is not None:
            print(f"{prog}: {robot_line(diagnostics)}")


def stop_lines(result: Any) -> list[str]:
    """What the closing emergency stop says: which robots confirmed they latched, which did not."""
    if result is None:
        return []
    lines = []
    if result.confirmed:
        lines.append(f"emergency stop confirmed by {robots_text(list(result.confirmed))}")
    if result.unconfirmed:
        lines.append(f"emergency stop NOT confirmed by {robots_text(list(result.unconfirmed))}: check that they stand still")
    return lines


def robot_line(diagnostics: Any) -> str:
    """One robot as it describes itself (a RobotDiagnostics): who it is, why it is latched, what it counted."""
    def shown(value: Any, form: str) -> str:
        return "?" if value is None else format(value, form)

    latch = "?" if diagnostics.latch_reason is None else diagnostics.latch_reason.name.lower()
    counts = ", ".join(
        f"{name.replace('_', ' ')} {getattr(diagnostics, name)}" for name in _ROBOT_COUNTS if getattr(diagnostics, name)
    )
    others = "".join(f", ALSO unique id {unique:#010x} on this id" for unique in diagnostics.other_unique_ids)
    return (f"robot {diagnostics.robot_id}: unique id {shown(diagnostics.unique_id, '#010x')}, build "
            f"{shown(diagnostics.build_id, '#08x')}, protocol {shown(diagnostics.protocol_version, 'd')}, latch {latch}"
            f"{others}; {counts or 'no faults counted'}")


_ROBOT_COUNTS = (
    "crc_failures", "length_failures", "overruns", "watchdog_trips", "unknown_stops", "bus_off_count",
    "speed_clamps", "ramp_clamps", "stale_commands", "stale_releases", "unauthenticated",
)
