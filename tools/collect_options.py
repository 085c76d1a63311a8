"""The collection tool's flags, and every check made before a port, bus or file is opened: the
mock's fault plan, the robots, the wire (python-can's own configuration when no --interface is
given), the timing against the robots' watchdog, the outputs."""

from __future__ import annotations

import argparse
import os
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from colony import validate
from colony.commands.arguments import check_new_output, check_output_file, integer_at_least, positive_number
from colony.commands.live_flags import add_live_flags
from colony.errors import ConfigError
from colony.files import Staged
from colony.hardware.calibration import Calibration
from colony.hardware.routine import ROUTINES
from colony.sim.robot import RobotSpec
from colony.study.controllers import untrained
from firmware_protocol import COLONY_ROBOT_IDS
from firmware_protocol.mock import FIRMWARES, FaultPlan
from firmware_protocol.mock.faults import HARDWARE_HEALTH
from firmware_protocol.wire.vocabulary import HealthFlags
from firmware_protocol.wire.messages import MessageKind
from firmware_protocol.wire.schema import MAX_ROBOT_ID, layout

__all__ = ["Output", "check_outputs", "check_source", "check_timing", "fault_plan", "parse_faults", "parser",
           "parse_robot_ids", "DEFAULT_BITRATE"]

DEFAULT_BITRATE = 1_000_000
"""The CAN bit rate unless --bitrate or python-can's configuration says otherwise, bit/s."""

_DEFAULT_WATCHDOG_S = 0.1
"""The robots' command watchdog unless --watchdog-s says otherwise: the firmware's default, s."""
_RANGE_STEP_MM = layout(MessageKind.SENSOR_LOW).field("range_0_mm").scale
_RANGE_STEPS = 100
"""A cell must be large enough that the sensors' reach spans this many range steps (1 mm each)."""


def _delay(text: str) -> tuple[float, float]:
    """``"0:0.002"`` -> (0.0, 0.002)."""
    low, sep, high = text.partition(":")
    if not sep:
        raise ValueError(text)
    return float(low), float(high)


def _unplug(text: str) -> tuple[int, float, float]:
    """``"3:1:0.5"`` -> (3, 1.0, 0.5): robot 3 off the wire 1 s after the mock started, for 0.5 s."""
    robot, at_s, duration_s = text.split(":")
    return int(robot), float(at_s), float(duration_s)


_HEALTH_NAMES = {str(flag.name).lower(): flag for flag in HARDWARE_HEALTH}


def _health(text: str) -> tuple[int, float, HealthFlags]:
    """``"3:1:motor_fault"`` -> (3, 1.0, MOTOR_FAULT): robot 3's hardware reports it from 1 s after start;
    flags joined by ``+``, ``none`` clears them."""
    robot, at_s, names = text.split(":")
    flags = HealthFlags(0)
    for name in names.lower().split("+"):
        if name != "none":
            flags |= _HEALTH_NAMES[name]  # KeyError: not a flag
    return int(robot), float(at_s), flags


_FAULT_VALUES = {
    "drop": float, "duplicate": float, "reorder": float, "delay_s": _delay, "corrupt_serial": float,
    "truncate_serial": float, "bus_error_every": int, "unplug": _unplug, "health": _health, "seed": int,
}
"""Every FaultPlan field and how its value is written; ``unplug`` and ``health`` may be repeated."""
_FAULT_SYNTAX = {float: "a number", int: "a whole number", _delay: "low:high seconds, e.g. 0:0.002",
                 _unplug: "ROBOT:AT:DURATION (robot id, seconds after start, seconds), e.g. 3:1:0.5",
                 _health: f"ROBOT:AT:FLAGS (robot id, seconds after start, {'+'.join(_HEALTH_NAMES)} or none), "
                          "e.g. 3:1:motor_fault"}
_REPEATED = (_unplug, _health)


def parse_faults(text: str | None) -> dict[str, Any]:
    """``"drop=0.05,delay_s=0:0.002,unplug=3:1:0.5"`` -> keyword arguments of a mock FaultPlan."""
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
            parsed = convert(value)
        except (ValueError, KeyError):
            raise ConfigError(f"--mock-faults {name}={value!r} must be {_FAULT_SYNTAX[convert]}") from None
        out[name] = (*out.get(name, ()), parsed) if convert in _REPEATED else parsed
    return out


def fault_plan(args: argparse.Namespace) -> FaultPlan | None:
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


def parser(prog: str, description: str) -> argparse.ArgumentParser:
    """Every flag of the tool, each with its unit and default."""
    parser = argparse.ArgumentParser(prog=prog, description=description)
    source = parser.add_argument_group("robots (choose one)")
    source.add_argument("--interface", help="python-can interface: socketcan, pcan, slcan, virtual, ... "
                                            "(default: python-can's configuration, ~/.canrc or CAN_INTERFACE)")
    source.add_argument("--channel", help="CAN channel, e.g. can0 (default: python-can's configuration, "
                                          "~/.canrc or CAN_CHANNEL)")
    source.add_argument("--bitrate", type=int, default=None,
                        help=f"CAN bit rate, bit/s (default: python-can's configuration, else {DEFAULT_BITRATE})")
    source.add_argument("--serial", action="append", metavar="PORT_OR_URL",
                        help="serial port or pyserial URL; repeat for one port per robot (default: none)")
    source.add_argument("--baudrate", type=int, default=1_000_000, help="serial baud rate, baud (default 1000000)")
    source.add_argument("--mock", choices=("can", "serial"),
                        help="built-in mock colony over virtual CAN or a pty, no hardware (default: none)")
    source.add_argument("--mock-firmware", choices=FIRMWARES, default="python",
                        help="with --mock: the mock robots run the Python firmware or the robots' C firmware, "
                             "compiled with the system C compiler (default python)")
    parser.add_argument("--controller", default="rule",
                        help=f"{', '.join(untrained())}, or a controller file (.npz): a trained network "
                             "(MLPController.save) or a deep policy such as PPO's (PolicyController.save) (default rule)")
    length = parser.add_mutually_exclusive_group()
    length.add_argument("--steps", type=integer_at_least(1), help="control cycles to run (default: give this "
                                                                   "or --duration)")
    length.add_argument("--duration", type=positive_number, help="seconds to run, s (default: give this or --steps)")
    parser.add_argument("--rate", type=positive_number, default=50.0,
                        help="control rate, Hz; the period must be at most half the robots' watchdog (default 50)")
    parser.add_argument("--robots", default=None, help="robot ids, e.g. 1-8 or 1,2,5 (default 1-8)")
    parser.add_argument("--out", help="dataset file to write (.cds) (default: none, drive the robots without "
                                      "recording)")
    parser.add_argument("--bus-log", help="also log raw CAN frames with python-can (.asc, .log, .blf, .csv) "
                                          "(default: no log)")
    parser.add_argument("--force", action="store_true",
                        help="replace an existing --out or --bus-log once the run is done (default: refuse them)")
    parser.add_argument("--cell-mm", type=positive_number, default=100.0,
                        help="millimetres per simulator cell, mm (default 100)")
    parser.add_argument("--seed", type=integer_at_least(0), default=0,
                        help="seed of the random controller and the mock (default 0)")
    parser.add_argument("--mock-world", default="maze", help="world of the mock robots: maze, aggregate, empty "
                                                             "(default maze)")
    parser.add_argument(
        "--mock-faults", metavar="NAME=VALUE,...",
        help="mock fault plan, e.g. drop=0.05,delay_s=0:0.002: probabilities drop, duplicate, reorder, "
             "corrupt_serial, truncate_serial; delay_s=LOW:HIGH seconds; bus_error_every=N frames; "
             "unplug=ROBOT:AT:DURATION seconds, repeatable; health=ROBOT:AT:FLAGS, the robot's hardware reports "
             "motor_fault, sensor_fault, low_battery, bus_error (joined by +, none clears) from AT s, repeatable; "
             "seed=N (default: no faults, seed --seed)",
    )
    parser.add_argument("--flush-s", type=positive_number, default=1.0,
                        help="seconds between flushed chunks, s: what SIGKILL can lose (default 1)")
    parser.add_argument("--reenable", action="store_true",
                        help="re-enable robots stopped by their watchdog, a reboot or a rejoin, never after an "
                             "emergency stop (default: leave them stopped)")
    parser.add_argument("--watchdog-s", "--mock-watchdog-s", type=positive_number, default=None,
                        help="the robots' command watchdog, s; with --mock, the mock robots get it "
                             f"(default {_DEFAULT_WATCHDOG_S:g}, the firmware's)")
    parser.add_argument("--quiet", action="store_true", help="no progress line (default: a line on a terminal)")
    add_live_flags(parser, simulated=False)
    calibrate = parser.add_argument_group("calibration and robot models")
    calibrate.add_argument("--routine", choices=ROUTINES, default=None,
                           help="drive a scripted routine instead of a controller: calibrate (an approach to the wall "
                                "and back, spins both ways, speed steps on each wheel) from the start of --map; its "
                                "length is the routine's unless --steps cuts it (default: none, the controller)")
    calibrate.add_argument("--map", default=None, metavar="ARENA",
                           help="the calibration arena: a built-in name (bench) or an arena file (.toml); with --mock "
                                "the robots start there (default: bench with --routine, else none)")
    from colony.hardware import mock_models

    mock_models.add_flags(calibrate, when="with --mock: ")
    calibrate.add_argument("--resample", choices=("hold",), default=None,
                           help="run a controller trained at another period than --rate's: hold evaluates it once every "
                                "period/(1/rate) cycles and holds its speeds in between (the ratio must be whole) "
                                "(default: refuse a mismatch)")
    return parser


def controller_cycles(controller_period_s: float | None, link_period_s: float, resample: str | None) -> int:
    """Link cycles per controller decision: 1 when the controller has no period or the periods agree,
    the whole ratio with ``--resample hold``; a mismatch without it is refused."""
    if controller_period_s is None or abs(controller_period_s - link_period_s) <= 1e-9 * link_period_s:
        return 1
    ratio = controller_period_s / link_period_s
    whole = round(ratio)
    if resample is None:
        hint = (f"--resample hold to evaluate it every {whole} cycles" if whole >= 1 and abs(ratio - whole) < 1e-6
                else f"--rate {1 / controller_period_s:g}")
        raise ConfigError(
            f"the controller was trained at a {controller_period_s:g} s period but --rate {1 / link_period_s:g} Hz "
            f"runs a {link_period_s:g} s one; give {hint} (or retrain it at this period)")
    if whole < 1 or abs(ratio - whole) > 1e-6:
        raise ConfigError(
            f"--resample hold needs the controller's period ({controller_period_s:g} s) to be a whole number of "
            f"--rate periods ({link_period_s:g} s), got {ratio:.4g}; choose --rate {whole or 1}/{controller_period_s:g} Hz")
    return whole


def parse_robot_ids(text: str | None) -> tuple[int, ...]:
    """``"1-3,5"`` -> (1, 2, 3, 5); each id is checked before a range is expanded."""
    if text is None:
        return tuple(COLONY_ROBOT_IDS)
    return validate.id_list(text, "--robots", low=1, high=MAX_ROBOT_ID)


def _python_can_config() -> dict[str, Any]:
    """python-can's own configuration (CAN_INTERFACE / CAN_CHANNEL / CAN_BITRATE / CAN_CONFIG, then
    ~/can.conf, /etc/can.conf, ~/.can, ~/.canrc), as ``can.Bus()`` reads it; {} when it names no interface."""
    import can

    try:
        return dict(can.util.load_config())
    except can.CanInterfaceNotImplementedError as err:
        if 'interface type "None"' in str(err):
            return {}
        raise ConfigError(f"python-can's configuration names an interface it does not know: {err}") from None
    except (ValueError, KeyError, OSError) as err:  # a malformed CAN_CONFIG or config file
        raise ConfigError(f"cannot read python-can's configuration (CAN_CONFIG, ~/.canrc, ...): {err}") from None


def check_source(args: argparse.Namespace, robot_ids: tuple[int, ...]) -> None:
    """Refuse a missing or ambiguous choice of robots before anything is opened.

    Without --serial or --mock the robots are on CAN: ``args.interface``, ``args.channel`` and
    ``args.bitrate`` are completed from python-can's configuration where not given.
    """
    can_options = args.interface or args.channel
    if args.mock and (args.serial or can_options):
        raise ConfigError("--mock runs without robots; drop --serial/--interface/--channel, or drop --mock")
    if args.serial and can_options:
        raise ConfigError("choose one wire: --serial, or --interface/--channel for CAN, not both")
    if args.mock_firmware != "python" and not args.mock:
        raise ConfigError("--mock-firmware chooses the mock robots' firmware; it needs --mock can|serial")
    if not (args.mock or args.serial):
        config = {} if args.interface and args.channel else _python_can_config()
        args.interface = args.interface or config.get("interface")
        args.channel = args.channel or config.get("channel")
        if args.bitrate is None and config.get("bitrate") is not None:
            args.bitrate = int(config["bitrate"])
        if not args.interface:
            raise ConfigError(
                "say where the robots are: --interface/--channel, --serial PORT, or --mock can|serial "
                "(or name a CAN interface in python-can's configuration: CAN_INTERFACE and CAN_CHANNEL, or ~/.canrc)"
            )
        if not args.channel:
            raise ConfigError(
                f"CAN interface {args.interface!r} needs a channel: --channel (e.g. can0), or CAN_CHANNEL or "
                "~/.canrc in python-can's configuration"
            )
    if args.bitrate is None:
        args.bitrate = DEFAULT_BITRATE
    if args.serial and len(args.serial) not in (1, len(robot_ids)):
        raise ConfigError(
            f"give one --serial port for all robots or one per robot: {len(args.serial)} ports for "
            f"{len(robot_ids)} robots {list(robot_ids)}"
        )
    if args.bus_log and (args.serial or args.mock == "serial"):
        raise ConfigError("--bus-log records CAN frames; it needs a CAN interface or --mock can")


def check_outputs(args: argparse.Namespace) -> tuple[Output | None, Output | None]:
    """The outputs, claimed by this run and checked: new (or --force), writable, none of them an input or the other.

    Without --out the run only drives the robots (``None``). Each stays this run's until it is
    committed, discarded or released.
    """
    inputs = [*(args.serial or ()), *([args.controller] if args.controller not in untrained() else [])]
    out = None
    if args.out is not None:
        out = Output("--out", args.out)
        out.check(args.force, inputs)
    if not args.bus_log:
        return out, None
    log = Output("--bus-log", args.bus_log)
    try:
        if out is not None and log.path.resolve() == out.path.resolve():
            raise ConfigError(f"--bus-log {args.bus_log!r} is also the --out file; give each its own name")
        log.check(args.force, [*inputs, *([args.out] if args.out is not None else [])])
    except BaseException:
        if out is not None:
            out.release()
        raise
    return out, log


def check_timing(args: argparse.Namespace, calibration: Calibration, spec: RobotSpec) -> float:
    """Refuse a period the robots' watchdog would trip on, and cells the range sensors cannot resolve."""
    watchdog_s = args.watchdog_s or _DEFAULT_WATCHDOG_S
    period_s = 1.0 / args.rate
    if period_s > watchdog_s / 2:
        hint = "" if args.mock else " (give the robots' own with --watchdog-s)"
        raise ConfigError(
            f"--rate {args.rate:g} Hz gives a {period_s * 1000:.4g} ms period, too long for the robots' "
            f"{watchdog_s * 1000:.4g} ms command watchdog: use --rate {2 / watchdog_s:.3g} Hz or more, so one late "
            f"cycle does not trip it{hint}"
        )
    smallest = _RANGE_STEPS * _RANGE_STEP_MM / spec.max_range
    if calibration.cell_mm < smallest:
        raise ConfigError(
            f"--cell-mm {calibration.cell_mm:g} mm is below the {smallest:g} mm the range sensors resolve: their "
            f"{spec.max_range:g}-cell reach must span {_RANGE_STEPS} steps of {_RANGE_STEP_MM:g} mm"
        )
    calibration.check_top_speed(spec, "--cell-mm")
    return watchdog_s


class Output(Staged):
    """A :class:`colony.files.Staged` file of this run: ``run.partial-<pid>.cds`` beside ``path``.

    An interrupted run keeps its complete file, and a failed or killed one leaves its rows
    under a name that says whose they are.
    """

    option: str

    def __init__(self, option: str, path: str) -> None:
        target = Path(path)
        keep = target.suffixes[-2:] if target.suffix.lower() == ".gz" else target.suffixes[-1:]
        suffix = "".join(keep)  # kept last: python-can picks the log format by it
        base = target.name[: len(target.name) - len(suffix)]
        super().__init__(target, target.with_name(f"{base}.partial-{os.getpid()}{suffix}"))
        object.__setattr__(self, "option", option)

    def check(self, force: bool, inputs: Sequence[str]) -> None:
        """Claim the output for this run, then refuse one that exists (unless ``force``), is an input, is a
        folder, or cannot be written; another run writing it is refused naming that run's process."""
        check_output_file(str(self.path), self.option)  # its folder exists: the claim's lock file goes there
        self.claim(self.option)
        try:
            check_new_output(self.path, force=force, inputs=inputs, flag=self.option)
            if self.partial.exists():
                raise ConfigError(f"{self.option} {str(self.path)!r}: {str(self.partial)!r} is in the way (an "
                                  "earlier run's?); move it")
        except BaseException:
            self.release()
            raise


