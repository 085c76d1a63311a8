"""Drive the robot colony with a controller and record training data in colony's dataset format.

Examples::

    # real robots on SocketCAN, the paper's rule controller, 30 s at 50 Hz
    python tools/collect_from_robots.py --interface socketcan --channel can0 --bitrate 1000000 \\
        --controller rule --duration 30 --out robots.cds --bus-log robots.asc

    # one serial port per robot
    python tools/collect_from_robots.py --serial /dev/ttyUSB0 --serial /dev/ttyUSB1 ... --duration 30 --out run.cds

    # no hardware: the built-in mock colony (simulated physics) over virtual CAN or a pty
    python tools/collect_from_robots.py --mock can --steps 500 --out mock.cds

Each cycle pairs the sensor vector a robot reported with the wheel speeds the controller chose
from it. Rows are written in checksummed chunks about once a second, so Ctrl-C or SIGTERM
leaves a complete file and SIGKILL or power loss loses at most the last second. A robot whose
reading is missing or stale is commanded to stand still and recorded with NaN readings and
``valid = False``, never as zeros. Motors are stopped on every exit path.
"""

from __future__ import annotations

import argparse
import contextlib
import errno
import os
import signal
import sys
import threading
import time
from dataclasses import asdict
from collections.abc import Iterator, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from colony.cli import integer_at_least, load_controller, positive_number
from colony.control.controllers import Controller
from colony.learning.dataset import DatasetWriter
from colony.errors import ColonyError, ConfigError
from colony.hardware.calibration import Calibration
from colony.sim.robot import RobotSpec
from colony.sim.worldgen import make_world
from firmware_protocol import COLONY_ROBOT_IDS, ProtocolError
from firmware_protocol.host.link import LinkConfig, RobotStatus
from firmware_protocol.mock import FaultPlan

__all__ = ["main", "parse_faults"]

PROG = "collect_from_robots"
_DRIVEN = frozenset({RobotStatus.ENABLED, RobotStatus.STALE})
"""Robots the link is driving; readings of others (stopped by watchdog, reboot, emergency stop, silence) are not
valid rows."""
_HALTED = frozenset({RobotStatus.WATCHDOG, RobotStatus.REBOOTED})
"""Robots stopped until re-enabled; ``--reenable`` re-enables them. An emergency stop (STOPPED) is never
re-enabled here: whoever pressed it decides."""


def _delay(text: str) -> tuple[float, float]:
    """``"0:0.002"`` -> (0.0, 0.002)."""
    low, sep, high = text.partition(":")
    if not sep:
        raise ValueError(text)
    return float(low), float(high)


_FAULT_VALUES = {
    "drop": float, "duplicate": float, "reorder": float, "delay_s": _delay, "corrupt_serial": float,
    "truncate_serial": float, "bus_error_every": int, "seed": int,
}
"""Every FaultPlan field and how its value is written."""
_FAULT_SYNTAX = {float: "a number", int: "a whole number", _delay: "low:high seconds, e.g. 0:0.002"}


def parse_faults(text: str | None) -> dict[str, Any]:
    """``"drop=0.05,delay_s=0:0.002,bus_error_every=50"`` -> keyword arguments of a mock FaultPlan."""
    if not text:
        return {}
    out: dict[str, Any] = {}
    for item in text.split(","):
        name, sep, value = (part.strip() for part in item.partition("="))
        if not sep:
            raise ConfigError(f"--mock-faults item {item!r} must look like name=value (e.g. drop=0.05)")
        convert = _FAULT_VALUES.get(name)
        if convert is None:
            raise ConfigError(f"--mock-faults has no fault {name!r}; the names are {', '.join(_FAULT_VALUES)}")
        try:
            out[name] = convert(value)
        except ValueError:
            raise ConfigError(f"--mock-faults {name}={value!r} must be {_FAULT_SYNTAX[convert]}") from None
    return out


def _fault_plan(args: argparse.Namespace) -> FaultPlan | None:
    """The mock's fault plan from ``--mock-faults`` (None without faults); its seed defaults to ``--seed``."""
    faults = parse_faults(args.mock_faults)
    if not faults:
        return None
    if not args.mock:
        raise ConfigError("--mock-faults breaks the mock colony's traffic; it needs --mock can|serial")
    try:
        return FaultPlan(**{"seed": args.seed, **faults})
    except ValueError as err:
        raise ConfigError(f"--mock-faults: {err}") from None


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog=PROG, description=__doc__.split("\n\n")[0])
    source = parser.add_argument_group("robots (choose one)")
    source.add_argument("--interface", help="python-can interface: socketcan, pcan, slcan, virtual, ...")
    source.add_argument("--channel", help="CAN channel, e.g. can0")
    source.add_argument("--bitrate", type=int, default=1_000_000, help="CAN bitrate (default 1000000)")
    source.add_argument("--serial", action="append", metavar="PORT_OR_URL",
                        help="serial port or pyserial URL; repeat for one port per robot")
    source.add_argument("--baudrate", type=int, default=1_000_000, help="serial baud rate")
    source.add_argument("--mock", choices=("can", "serial"), help="built-in mock colony, no hardware")
    parser.add_argument("--controller", default="rule", help="rule, random, or a trained MLP weights file (.npz)")
    length = parser.add_mutually_exclusive_group()
    length.add_argument("--steps", type=integer_at_least(1), help="control cycles to run")
    length.add_argument("--duration", type=positive_number, help="seconds to run")
    parser.add_argument("--rate", type=positive_number, default=50.0, help="control rate in Hz (default 50)")
    parser.add_argument("--robots", default=None, help="robot ids, e.g. 1-8 or 1,2,5 (default 1-8)")
    parser.add_argument("--out", required=True, help="dataset file to write (.cds)")
    parser.add_argument("--bus-log", help="also log raw CAN frames with python-can (.asc, .log, .blf, .csv)")
    parser.add_argument("--cell-mm", type=positive_number, default=100.0, help="millimetres per simulator cell")
    parser.add_argument("--seed", type=integer_at_least(0), default=0,
                        help="seed of the random controller and the mock")
    parser.add_argument("--mock-world", default="maze", help="world of the mock robots (maze, aggregate, empty)")
    parser.add_argument(
        "--mock-faults", metavar="NAME=VALUE,...",
        help="mock fault plan, e.g. drop=0.05,delay_s=0:0.002: probabilities drop, duplicate, reorder, "
             "corrupt_serial, truncate_serial; delay_s=LOW:HIGH seconds; bus_error_every=N frames; "
             "seed=N (default: --seed)",
    )
    parser.add_argument("--flush-s", type=positive_number, default=1.0,
                        help="seconds between flushed chunks (default 1)")
    parser.add_argument("--reenable", action="store_true",
                        help="re-enable robots stopped by their watchdog or a reboot, never after an emergency stop "
                             "(default: leave them stopped)")
    parser.add_argument("--mock-watchdog-s", type=positive_number, default=0.1,
                        help="command watchdog of the mock robots")
    parser.add_argument("--quiet", action="store_true", help="no progress line")
    return parser


def _robot_ids(text: str | None) -> tuple[int, ...]:
    if text is None:
        return tuple(COLONY_ROBOT_IDS)
    ids: list[int] = []
    try:
        for part in text.split(","):
            low, _, high = part.partition("-")
            ids.extend(range(int(low), int(high or low) + 1))
    except ValueError:
        raise ConfigError(f"--robots {text!r} must list ids like 1-8 or 1,2,5") from None
    if not ids or len(set(ids)) != len(ids):
        raise ConfigError(f"--robots {text!r} must list distinct robot ids")
    return tuple(ids)


class _Signals:
    """SIGINT and SIGTERM raise KeyboardInterrupt, once: from then on, and once :meth:`hold` was
    called, they wait until the block ends, so every exit path runs the whole clean-up."""

    def __init__(self) -> None:
        self.holding = False
        self.pending = False
        self._previous: dict[int, Any] = {}

    def __enter__(self) -> _Signals:
        if threading.current_thread() is threading.main_thread():  # elsewhere: leave signals alone
            for number in (signal.SIGINT, signal.SIGTERM):
                self._previous[number] = signal.signal(number, self._handle)
        return self

    def _handle(self, signum: int, frame: Any) -> None:
        if self.holding:
            self.pending = True
            return
        self.holding = True
        raise KeyboardInterrupt(f"signal {signum}")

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
        if self.pending:
            self.pending, self.holding = False, True
            raise KeyboardInterrupt("signal while a chunk was written")

    def __exit__(self, exc_type: Any, *exc: object) -> None:
        for number, handler in self._previous.items():
            if handler is not None:
                signal.signal(number, handler)
        if self.pending and exc_type is None:
            raise KeyboardInterrupt("signal during clean-up")


def _open_transport(
    args: argparse.Namespace, robot_ids: tuple[int, ...], plan: FaultPlan | None, stack: contextlib.ExitStack
):
    from firmware_protocol.transport import CanTransport, SerialTransport

    listeners = []
    if args.bus_log:
        import can

        try:
            logger = can.Logger(args.bus_log)
        except (ValueError, OSError) as err:
            raise ConfigError(f"cannot write bus log {args.bus_log!r}: {err}") from err
        stack.callback(logger.stop)
        listeners.append(logger)

    if args.mock:
        from colony.hardware.mock import serve, simulated_colony

        mock = simulated_colony(args.mock_world, robot_ids=robot_ids, seed=args.seed, faults=plan,
                                calibration=Calibration(args.cell_mm), watchdog_s=args.mock_watchdog_s)
        stack.callback(mock.stop)
        return serve(mock, args.mock, listeners=tuple(listeners)), mock
    if args.serial:
        return SerialTransport(args.serial, baudrate=args.baudrate, robot_ids=robot_ids), None
    return CanTransport(interface=args.interface, channel=args.channel, bitrate=args.bitrate,
                        robot_ids=robot_ids, listeners=listeners), None


def _check_source(args: argparse.Namespace, robot_ids: tuple[int, ...]) -> None:
    """Refuse a missing or ambiguous choice of robots before anything is opened."""
    can_options = args.interface or args.channel
    if args.mock and (args.serial or can_options):
        raise ConfigError("--mock runs without robots; drop --serial/--interface/--channel, or drop --mock")
    if args.serial and can_options:
        raise ConfigError("choose one wire: --serial, or --interface/--channel for CAN, not both")
    if not (args.mock or args.serial or can_options):
        raise ConfigError("say where the robots are: --interface/--channel, --serial PORT, or --mock can|serial")
    if can_options and not (args.interface and args.channel):
        raise ConfigError("CAN needs both --interface and --channel (e.g. --interface socketcan --channel can0)")
    if args.serial and len(args.serial) not in (1, len(robot_ids)):
        raise ConfigError(
            f"give one --serial port for all robots or one per robot: {len(args.serial)} ports for "
            f"{len(robot_ids)} robots {list(robot_ids)}"
        )
    if args.bus_log and (args.serial or args.mock == "serial"):
        raise ConfigError("--bus-log records CAN frames; it needs a CAN interface or --mock can")


class _Progress:
    """A live status line on stderr, refreshed at most every half second."""

    def __init__(self, enabled: bool) -> None:
        self.enabled = enabled and (sys.stderr.isatty() or os.environ.get("COLONY_PROGRESS") == "1")
        self.start = time.perf_counter()
        self.last = 0.0

    def update(self, cycles: int, link: Any, force: bool = False) -> None:
        now = time.perf_counter()
        if not self.enabled or (not force and now - self.last < 0.5):
            return
        self.last = now
        counters = link.counters
        statuses = list(link.status.values())
        rate = cycles / max(now - self.start, 1e-9)
        sys.stderr.write(
            f"\rcycles {cycles:>7}  rate {rate:6.1f} Hz  missing {counters.reports_missing:>5}  "
            f"dropped frames {counters.dropped_total:>5}  stale {statuses.count(RobotStatus.STALE):>2}  "
            f"offline {statuses.count(RobotStatus.OFFLINE):>2}  stopped "
            f"{sum(s in _HALTED or s is RobotStatus.STOPPED for s in statuses):>2}   "
        )
        sys.stderr.flush()


class _Rows:
    """Rows gathered between flushes, written as one checksummed chunk."""

    def __init__(self, num_robots: int) -> None:
        self.ids = np.arange(num_robots)
        self.parts: list[tuple[np.ndarray, np.ndarray, int, np.ndarray]] = []

    def add(self, observations: np.ndarray, actions: np.ndarray, step: int, valid: np.ndarray) -> None:
        self.parts.append((observations, actions, step, valid))

    def flush(self, writer: DatasetWriter) -> None:
        # Take the rows first: an interrupt after the write must not write them twice.
        parts, self.parts = self.parts, []
        if not parts:
            return
        n = len(self.ids)
        writer.append(
            np.concatenate([p[0] for p in parts]),
            np.concatenate([p[1] for p in parts]),
            np.tile(self.ids, len(parts)),
            np.repeat([p[2] for p in parts], n),
            np.concatenate([p[3] for p in parts]),
        )


def _act(result: Any, controller: Controller, calibration: Calibration, spec: RobotSpec):
    """(observations, actions, valid) of one cycle: only fresh readings of driven robots go to the
    controller; the others are NaN rows with zero actions (those robots are told to stand still)."""
    driven = np.array([status in _DRIVEN for status in result.status])
    valid = np.asarray(result.fresh, dtype=bool) & driven
    observations = calibration.ranges_from_mm(result.ranges_mm, spec)
    observations[~valid] = np.nan
    actions = np.zeros((len(valid), 2), dtype=np.float32)
    if valid.any():
        limit = spec.max_wheel_speed
        actions[valid] = np.clip(controller.act(observations[valid]), -limit, limit)
    return observations, actions, valid


def collect(args: argparse.Namespace) -> int:
    """Run the collection described by parsed arguments; returns the exit status."""
    from firmware_protocol.host.link import Link

    # Everything is checked before any port, bus or file is opened.
    if args.steps is None and args.duration is None:
        raise ConfigError("say how long to run: --steps N or --duration SECONDS")
    robot_ids = _robot_ids(args.robots)
    _check_source(args, robot_ids)
    plan = _fault_plan(args)
    serial = bool(args.serial) or args.mock == "serial"
    link_config = LinkConfig(robot_ids=robot_ids, period_s=1.0 / args.rate, bitrate=args.bitrate,
                             serial_baudrate=args.baudrate if serial else None,
                             serial_per_robot=serial and len(args.serial or ()) > 1)
    calibration = Calibration(args.cell_mm)
    spec = RobotSpec()
    calibration.check_top_speed(spec, "--cell-mm")
    world_seed, controller_seed = np.random.SeedSequence(args.seed).spawn(2)
    controller: Controller = load_controller(
        args.controller, world=make_world("maze", seed=np.random.default_rng(world_seed)), spec=spec,
        rng=np.random.default_rng(controller_seed),
    )
    n = len(robot_ids)
    meta = {
        "source": "hardware",
        "transport": "mock-" + args.mock if args.mock else ("serial" if args.serial else f"can:{args.interface}"),
        "robot_ids": list(robot_ids),
        "rate_hz": args.rate,
        "cell_mm": args.cell_mm,
        "seed": args.seed,
        "world": f"mock:{args.mock_world}" if args.mock else "physical",
        "controller": type(controller).__name__ if args.controller in ("rule", "random") else str(args.controller),
        "controller_params": controller.params() if hasattr(controller, "params") else {},
        "robot": asdict(spec),
        "num_sensors": spec.num_sensors,
        "num_actions": 2,
        "units": "observations in cells (cell_mm millimetres each), actions in cells/s",
        "valid": "a fresh reading of this cycle from a robot the link was driving",
    }
    progress = _Progress(not args.quiet)
    cycles = reenabled = 0
    link = writer = None
    rows = _Rows(n)
    try:
        with _Signals() as signals, contextlib.ExitStack() as stack:
            try:
                transport, _mock = _open_transport(args, robot_ids, plan, stack)
                stack.callback(transport.close)
                link = Link(transport, link_config)
                link.start()  # the robots answered and speak our protocol: only now is --out written
                writer = stack.enter_context(DatasetWriter(args.out, meta, fsync=True))
                speeds = np.zeros((n, 2))
                deadline = None if args.duration is None else time.monotonic() + args.duration
                last_flush = time.monotonic()
                while (args.steps is None or cycles < args.steps) and (deadline is None or time.monotonic() < deadline):
                    result = link.cycle(calibration.speeds_to_mm_s(speeds))
                    observations, speeds, valid = _act(result, controller, calibration, spec)
                    rows.add(observations, speeds, cycles, valid)
                    cycles += 1
                    halted = [robot for robot, status in zip(robot_ids, result.status) if status in _HALTED]
                    if halted and args.reenable:
                        link.enable(halted)
                        reenabled += len(halted)
                    if time.monotonic() - last_flush >= args.flush_s:
                        with signals.deferred():  # a chunk is written whole or not at all
                            rows.flush(writer)
                        last_flush = time.monotonic()
                    progress.update(cycles, link)
            finally:
                signals.hold()  # from here on every signal waits until the clean-up is done
                if link is not None:
                    link.stop()  # the robots first, then the file
                if writer is not None:
                    rows.flush(writer)
                if link is not None:
                    progress.update(cycles, link, force=True)
                if progress.enabled:
                    sys.stderr.write("\n")
    except KeyboardInterrupt:
        kept = f"{args.out} closed" if writer is not None else f"{args.out} not written"
        print(f"{PROG}: interrupted; robots stopped, {kept}", file=sys.stderr)
        return 130
    counters = link.counters
    print(f"{PROG}: {cycles} cycles, {writer.rows} rows written to {args.out} "
          f"({counters.reports_missing} readings missing, {counters.watchdog_trips} watchdog trips, "
          f"{counters.reboots} reboots, {reenabled} re-enables)")
    return 0


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point; returns 0 on success, 2 on a usage or hardware error, 130 when interrupted."""
    args = _parser().parse_args(argv)
    try:
        return collect(args)
    except KeyboardInterrupt:
        print(f"{PROG}: interrupted before any robot was driven; {args.out} not written", file=sys.stderr)
        return 130
    except (ColonyError, ProtocolError, ValueError, OSError) as err:
        print(f"{PROG}: error: {err}{_permission_hint(err)}", file=sys.stderr)
        return 2


def _permission_hint(err: BaseException) -> str:
    """A hint when the error was, at its root, the OS refusing access to a device or file."""
    cause: BaseException | None = err
    while cause is not None:
        if isinstance(cause, PermissionError) or getattr(cause, "errno", None) in (errno.EACCES, errno.EPERM):
            return ("; permission denied: add your user to the device's group (serial ports: usually "
                    "'dialout'), or check the file's permissions")
        cause = cause.__cause__ or cause.__context__
    return ""


if __name__ == "__main__":
    raise SystemExit(main())
