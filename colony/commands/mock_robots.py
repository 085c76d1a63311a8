"""``colony mock-robots``: the mock colony as a process of its own, to be driven like hardware.

Start the robots in one terminal and the host (``tools/collect_from_robots.py``, or any program
using ``firmware_protocol.Link``) in another, exactly as with real robots: over pseudo-terminals
(``--serial``, the paths are printed) or over python-can's ``udp_multicast`` interface (``--can``),
which every process on this machine can open. The robots live in a simulated world; their
firmware is the mock's Python firmware, or with ``--firmware c`` the robots' own C firmware
compiled for this machine (``docs/bridge.md``), watchdog included, so a host that dies leaves
them stopped. Each watchdog trip is printed with how long after the robot's last command its wheels
came to rest.
"""

from __future__ import annotations

import argparse
import signal
import threading
import time
from typing import Any

from colony import validate
from colony.commands.arguments import natural, positive_number
from colony.errors import ConfigError

__all__ = ["add_parser", "run"]

PROG = "colony mock-robots"
DEFAULT_GROUP = "239.74.163.2"
"""python-can's default IPv4 multicast group for ``udp_multicast``."""
DEFAULT_PORT = 43113
"""python-can's default UDP port for ``udp_multicast``."""
_MONITOR_S = 0.02


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("mock-robots", help="run the mock robots as their own process, to drive like hardware")
    wire = p.add_mutually_exclusive_group(required=True)
    wire.add_argument("--serial", action="store_true",
                      help="serve on pseudo-terminals and print their paths (default: one shared by all robots)")
    wire.add_argument("--can", action="store_true",
                      help="serve over python-can's udp_multicast interface, open to other processes (default: off)")
    p.add_argument("--per-robot", action="store_true",
                   help="with --serial: one pseudo-terminal per robot, as one USB adapter each (default: one shared)")
    p.add_argument("--channel", default=DEFAULT_GROUP,
                   help=f"with --can: the multicast group, an IP address (default: {DEFAULT_GROUP}, python-can's)")
    p.add_argument("--port", type=_udp_port, default=DEFAULT_PORT,
                   help=f"with --can: the UDP port (default: {DEFAULT_PORT}, python-can's)")
    p.add_argument("--fd", action="store_true",
                   help="with --can: CAN FD, a sensor report in one frame (default: classic CAN, two halves)")
    p.add_argument("--robots", type=_robot_ids, default=None, help="robot ids, e.g. 1-8 or 1,2,5 (default: 1-8)")
    p.add_argument("--world", default="maze", help="world the robots live in: maze, aggregate or empty (default: maze)")
    p.add_argument("--seed", type=natural, default=0,
                   help="seed of the world, the poses, the boot ids and the robot models' variation (default: 0)")
    from colony.hardware import mock_models

    mock_models.add_flags(p)
    p.add_argument("--map", default=None, metavar="ARENA",
                   help="put every robot at the start of a calibration arena (a built-in name such as bench, or an "
                        "arena file) instead of --world (default: none)")
    p.add_argument("--cell-mm", type=positive_number, default=100.0,
                   help="millimetres per simulator cell (default: 100 mm)")
    p.add_argument("--watchdog-s", type=positive_number, default=0.1,
                   help="each robot's command watchdog, s (default: 0.1 s, the firmware's)")
    p.add_argument("--heartbeat-s", type=positive_number, default=0.1,
                   help="each robot's heartbeat period, s (default: 0.1 s)")
    p.add_argument("--max-speed-mm-s", type=_firmware_setting("max_speed_mm_s"), default=300,
                   help="the firmware's wheel speed limit, mm/s, an integer 1..32767: every command is clamped to "
                        "it (default: 300)")
    p.add_argument("--ramp-mm-s-per-ms", type=_firmware_setting("ramp_mm_s_per_ms"), default=20,
                   help="the firmware's ramp, the largest change of a wheel's speed per ms, mm/s, an integer 1..32767 "
                        "(default: 20, 400 mm/s per 20 ms control period)")
    p.add_argument("--hardware-watchdog-s", type=_hardware_watchdog, default=0.05,
                   help="each robot's hardware watchdog, s, 0.001..60, or off: a robot whose firmware has not kicked "
                        "it for this long is reset, wheels stopped (default: 0.05 s)")
    p.add_argument("--firmware", choices=("python", "c"), default="python",
                   help="the robots' firmware: the mock's Python state machine, or the robots' C firmware "
                        "(firmware_protocol/c, built with the system C compiler) (default: python)")
    p.add_argument("--duration", type=positive_number, default=None,
                   help="stop after this many seconds (default: run until Ctrl-C or SIGTERM)")
    p.set_defaults(run=run)


def _udp_port(text: str) -> int:
    try:
        port = int(text)
    except ValueError:
        port = 0
    if not 1 <= port <= 65535:
        raise argparse.ArgumentTypeError(f"must be a UDP port 1..65535, got {text!r}")
    return port


def _firmware_setting(name: str):
    """An argparse type: an integer within the bounds the firmware settings table gives ``name``."""

    def convert(text: str) -> int:
        from firmware_protocol.mock.settings import SETTING_BOUNDS  # the one table both firmwares check

        low, high = SETTING_BOUNDS[name]
        return validate.command_line(validate.integer, int, low=low, high=high)(text)

    convert.__name__ = "integer"
    return convert


_HARDWARE_WATCHDOG_MAX_S = 60.0
"""Longer than any MCU's independent watchdog reaches (an STM32's IWDG: about 32 s)."""


def _hardware_watchdog(text: str) -> float | None:
    """An argparse type: seconds 0.001..60, or "off" (no hardware watchdog)."""
    if text.strip().lower() in ("off", "none"):
        return None
    try:
        return validate.command_line(validate.real, float, low=0.001, high=_HARDWARE_WATCHDOG_MAX_S)(text)
    except argparse.ArgumentTypeError as err:
        raise argparse.ArgumentTypeError(f"{err} (or off, for no hardware watchdog)") from None


def _robot_ids(text: str) -> tuple[int, ...]:
    """``"1-8"`` or ``"1,2,5"`` -> ids, each checked against 1..31 before any range is expanded."""
    from firmware_protocol.wire.schema import MAX_ROBOT_ID

    return validate.command_line(validate.id_list, low=1, high=MAX_ROBOT_ID)(text)


def _id_text(ids: tuple[int, ...]) -> str:
    return f"{ids[0]}-{ids[-1]}" if ids == tuple(range(ids[0], ids[-1] + 1)) else ",".join(map(str, ids))


def _serve(mock: Any, args: argparse.Namespace, ids: tuple[int, ...]) -> list[str]:
    """Attach the mock to its wire; return the lines that tell a host how to reach it."""
    watchdog = f"--watchdog-s {args.watchdog_s:g}"
    if args.serial:
        paths = mock.serve_serial(shared=not args.per_robot)
        if args.per_robot:
            lines = [f"serial robot {robot_id}: {path}" for robot_id, path in zip(ids, paths)]
        else:
            lines = [f"serial: {paths[0]}"]
        ports = " ".join(f"--serial {path}" for path in paths)
        return [*lines, f"try: python tools/collect_from_robots.py {ports} {watchdog} --duration 30 --out robots.cds"]
    import can

    try:
        mock.serve_can(args.channel, fd=args.fd, interface="udp_multicast", port=args.port)
    except (can.CanError, ValueError) as err:
        raise ConfigError(f"cannot serve on udp_multicast group {args.channel!r} port {args.port}: {err}") from err
    return [
        f"can: --interface udp_multicast --channel {args.channel} (UDP port {args.port}"
        f"{', CAN FD' if args.fd else ''})",
        f"try: python tools/collect_from_robots.py --interface udp_multicast --channel {args.channel} {watchdog} "
        "--duration 30 --out robots.cds",
    ]


class _TripReporter:
    """Prints when each robot is first driven, and each watchdog trip once its wheels are at rest,
    with the time since its last command."""

    def __init__(self, mock: Any, ids: tuple[int, ...]) -> None:
        self.mock = mock
        self.ids = ids
        self._reported: dict[int, float] = {}  # robot -> last_command_s of the trip already printed
        self._driving: set[int] = set()

    def poll(self) -> None:
        for robot_id in self.ids:
            state = self.mock.robot_state(robot_id)
            if robot_id not in self._driving and state.speed_mm_s.any():
                self._driving.add(robot_id)
                print(f"robot {robot_id}: driven by a host", flush=True)
            if not state.watchdog_tripped or self._reported.get(robot_id) == state.last_command_s:
                continue
            if state.moving:
                continue  # latched, but the physics has not ticked since
            stopped = state.wheels_stopped_s
            if stopped is None or stopped < state.last_command_s:
                print(f"robot {robot_id}: watchdog tripped; its wheels were already at rest", flush=True)
            else:
                print(f"robot {robot_id}: watchdog tripped; wheels at zero {stopped - state.last_command_s:.3f} s "
                      "after its last command", flush=True)
            self._reported[robot_id] = state.last_command_s
            self._driving.discard(robot_id)


def mock_world(args: argparse.Namespace, ids: tuple[int, ...]) -> tuple[Any, Any, Any]:
    """The mock's world (a name or an arena's map), poses (None: random) and robot models (None: ideal) from
    ``--world``/``--map``, ``--robot-model``, ``--robot-model-vary`` and ``--seed``."""
    from colony.hardware.arena import load_arena
    from colony.hardware.mock_models import resolve_models

    world, poses = args.world, None
    if args.map is not None:
        arena = load_arena(args.map)
        world, poses = arena.world, arena.poses(len(ids))
    model = None
    if args.robot_model is not None:
        model = resolve_models(args.robot_model, len(ids), seed=args.seed, vary=args.robot_model_vary)
    elif args.robot_model_vary:
        raise ConfigError("--robot-model-vary draws each robot from a --robot-model; give one (e.g. --robot-model worn)")
    return world, poses, model


def run(args: argparse.Namespace) -> int:
    from colony.hardware.calibration import Calibration
    from colony.hardware.mock_models import describe
    from colony.hardware.mock import simulated_colony
    from firmware_protocol import COLONY_ROBOT_IDS

    if args.per_robot and not args.serial:
        raise ConfigError("--per-robot is for --serial (one pseudo-terminal per robot)")
    if args.serial and (args.fd or args.channel != DEFAULT_GROUP or args.port != DEFAULT_PORT):
        raise ConfigError("--channel, --port and --fd are for --can")
    ids = args.robots if args.robots is not None else tuple(COLONY_ROBOT_IDS)
    from firmware_protocol.errors import FirmwareBuildError

    world, poses, model = mock_world(args, ids)
    try:
        mock = simulated_colony(world, robot_ids=ids, seed=args.seed, calibration=Calibration(args.cell_mm),
                                poses=poses, robot_model=model,
                                watchdog_s=args.watchdog_s, heartbeat_s=args.heartbeat_s, firmware=args.firmware,
                                max_speed_mm_s=args.max_speed_mm_s, ramp_mm_s_per_ms=args.ramp_mm_s_per_ms,
                                hardware_watchdog_s=args.hardware_watchdog_s)
    except (FirmwareBuildError, ValueError) as err:
        raise ConfigError(f"cannot start the mock robots: {err}") from err
    ending = threading.Event()
    previous = {}
    if threading.current_thread() is threading.main_thread():
        for number in (signal.SIGINT, signal.SIGTERM):
            previous[number] = signal.signal(number, lambda signum, frame: ending.set())
    try:
        lines = _serve(mock, args, ids)
        with mock:
            hardware = "off" if args.hardware_watchdog_s is None else f"{args.hardware_watchdog_s:g} s"
            where = f"arena {args.map}" if args.map is not None else f"world {args.world}"
            robots = "" if args.robot_model is None else f", robot model {describe(args.robot_model, args.robot_model_vary)}"
            print(f"{PROG}: robots {_id_text(ids)}, {where} (seed {args.seed}){robots}, {args.firmware} firmware, "
                  f"watchdog {args.watchdog_s:g} s, heartbeat {args.heartbeat_s:g} s, speed limit "
                  f"{args.max_speed_mm_s} mm/s, ramp {args.ramp_mm_s_per_ms} mm/s per ms, hardware watchdog {hardware}",
                  flush=True)
            for line in lines:
                print(line, flush=True)
            print("Ctrl-C or SIGTERM stops the robots.", flush=True)
            reporter = _TripReporter(mock, ids)
            started = time.monotonic()
            while not ending.wait(_MONITOR_S):
                if mock.failure is not None:
                    raise ConfigError(f"the mock robots failed: {type(mock.failure).__name__}: {mock.failure}")
                reporter.poll()
                if args.duration is not None and time.monotonic() - started >= args.duration:
                    break
            reporter.poll()
    finally:
        mock.stop()
        for number, handler in previous.items():
            signal.signal(number, handler)
    print(f"{PROG}: stopped", flush=True)
    return 0
