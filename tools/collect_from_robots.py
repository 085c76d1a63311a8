"""Drive the robot colony with a controller and record training data in colony's dataset format.

Examples::

    # real robots on SocketCAN, the paper's rule controller, 30 s at 50 Hz
    python tools/collect_from_robots.py --interface socketcan --channel can0 --bitrate 1000000 \\
        --controller rule --duration 30 --out robots.cds --bus-log robots.asc

    # one serial port per robot
    python tools/collect_from_robots.py --serial /dev/ttyUSB0 --serial /dev/ttyUSB1 ... --duration 30 --out run.cds

    # no hardware: the built-in mock colony (simulated physics) over virtual CAN or a pty
    python tools/collect_from_robots.py --mock can --steps 500 --out mock.cds

    # watch it in Foxglove while it runs (ws://127.0.0.1:8765), and keep what was shown as MCAP
    python tools/collect_from_robots.py --mock can --duration 60 --live --live-mcap mock.mcap

    # the calibration routine in the bench arena, on mock robots with worn motors (then: colony calibrate)
    python tools/collect_from_robots.py --mock can --robot-model worn --routine calibrate --map bench --out cal.cds

    # the robots' C firmware in the mock, and a drive-only run (no --out: nothing recorded)
    python tools/collect_from_robots.py --mock can --mock-firmware c --controller net.npz --duration 30

    # a deep policy trained in simulation (PolicyController.save, e.g. the PPO learner's) on the mock robots
    python tools/collect_from_robots.py --mock can --controller ppo.npz --steps 500 --out ppo.cds

    # CAN from python-can's own configuration (~/.canrc, or CAN_INTERFACE and CAN_CHANNEL)
    CAN_INTERFACE=socketcan CAN_CHANNEL=can0 python tools/collect_from_robots.py --duration 30 --out robots.cds

Each cycle pairs the sensor vector a robot reported with the wheel speeds the controller chose
from it. An existing ``--out`` or ``--bus-log`` is refused unless ``--force`` is given, and one
another run is writing is refused naming that run's process. Both are
written under a temporary name beside them (``run.partial-<pid>.cds``) and renamed when the run
ends, also by Ctrl-C or SIGTERM (exit 130 or 143); a run that fails midway leaves them there,
and so does SIGKILL or power loss, losing at most the last ``--flush-s`` of rows: rows are
written in checksummed chunks. A robot that answers late (a loaded host) is waited for, up to
three periods (until it would count as stale; at most half its watchdog less a period), and its
row is valid: ``time`` says when its cycle's commands went out. A
robot whose reading is missing or stale is commanded to stand still and recorded with NaN
readings and ``valid = False``, never as zeros. A robot in FAULT (its
hardware reports MOTOR_FAULT) is never driven again in the run. Without ``--out`` the robots are
driven and nothing is recorded. Motors are stopped on every exit path, and the run ends saying how
many rows are valid and when and why robots stopped (a fault by its flags).
"""

from __future__ import annotations

import signal

_STARTING: list[int] = []
"""Signals that came while the modules below loaded (a second or more)."""


def _while_loading(signum, frame):
    # Only noted: an exception raised inside an import may surface as another (a C extension's
    # import_array() turns any error into ImportError), so the run ends once the imports are done.
    _STARTING.append(signum)


if __name__ == "__main__":  # first of all, so that no module loads before it
    for _number in (signal.SIGINT, signal.SIGTERM):
        signal.signal(_number, _while_loading)

import argparse
import contextlib
import errno
import os
import sys
import time
from collections.abc import Sequence
from dataclasses import asdict, replace
from typing import Any, cast

import numpy as np

from colony.commands.arguments import load_controller
from colony.commands.live_flags import open_live
from colony.control.controllers import Controller
from colony.errors import ColonyError, ConfigError
from colony.hardware.calibration import Calibration
from colony.hardware.arena import Arena, load_arena
from colony.hardware.drive import HALTED, Drive
from colony.hardware.routine import Routine, calibration_routine
from colony.learning.dataset import DatasetWriter
from colony.learning.recording import hardware_columns
from colony.logs.live import RobotsLive, robots_scene
from colony.sim.robot import RobotSpec
from colony.sim.world import World
from colony.sim.worldgen import make_world
from colony.study.controllers import untrained
from firmware_protocol import ProtocolError
from firmware_protocol.host.link import LinkConfig
from firmware_protocol.mock import FaultPlan

PROG = "collect_from_robots"

if __package__:  # imported as tools.collect_from_robots
    from .collect_options import Output, check_outputs, check_source, check_timing, fault_plan, parse_faults
    from .collect_options import controller_cycles, parse_robot_ids, parser
    from .collect_run import Progress, Run, Signals, print_summary
else:  # run as a script: its folder is on sys.path
    from collect_options import Output, check_outputs, check_source, check_timing, fault_plan, parse_faults
    from collect_options import controller_cycles, parse_robot_ids, parser
    from collect_run import Progress, Run, Signals, print_summary

__all__ = ["main", "parse_faults"]


def _open_transport(args: argparse.Namespace, robot_ids: tuple[int, ...], plan: FaultPlan | None,
                    log: Output | None, watchdog_s: float, stack: contextlib.ExitStack,
                    world: World | None = None, start_poses: np.ndarray | None = None):
    """The transport to the robots (and the mock, if any); the transport owns and stops the bus logger."""
    from firmware_protocol.transport import CanTransport, SerialTransport

    listeners = []
    if log is not None:
        import can

        try:
            listeners.append(can.Logger(str(log.partial)))
        except (ValueError, OSError) as err:
            raise ConfigError(f"cannot write bus log {args.bus_log!r}: {err}") from err
    try:
        if args.mock:
            from colony.hardware.mock import serve, simulated_colony
            from colony.hardware.mock_models import resolve_models

            model = None
            if args.robot_model is not None:
                model = resolve_models(args.robot_model, len(robot_ids), seed=args.seed, vary=args.robot_model_vary)
            mock = simulated_colony(world if world is not None else args.mock_world, robot_ids=robot_ids,
                                    seed=args.seed, faults=plan, calibration=Calibration(args.cell_mm),
                                    watchdog_s=watchdog_s, firmware=args.mock_firmware,
                                    poses=start_poses,
                                    robot_model=model)
            stack.callback(mock.stop)
            return serve(mock, args.mock, listeners=tuple(listeners))
        if args.serial:
            return SerialTransport(args.serial, baudrate=args.baudrate, robot_ids=robot_ids)
        return CanTransport(interface=args.interface, channel=args.channel, bitrate=args.bitrate,
                            robot_ids=robot_ids, listeners=listeners)
    except BaseException:
        for listener in listeners:  # no transport took it over
            listener.stop()
        raise


def collect(args: argparse.Namespace, signals: Signals) -> int:
    """Run the collection described by parsed arguments; returns the exit status."""
    from firmware_protocol.host.link import Link

    # Everything is checked before any port, bus or file is opened.
    arena, routine = _routine(args)
    if args.steps is None and args.duration is None:
        if routine is None:
            raise ConfigError("say how long to run: --steps N or --duration SECONDS")
        args.steps = len(routine.speeds()) + 1  # and one cycle more, to read the last command's effect
    robot_ids = parse_robot_ids(args.robots)
    check_source(args, robot_ids)
    plan = fault_plan(args)
    serial = bool(args.serial) or args.mock == "serial"
    link_config = LinkConfig(robot_ids=robot_ids, period_s=1.0 / args.rate, bitrate=args.bitrate,
                             serial_baudrate=args.baudrate if serial else None,
                             serial_per_robot=serial and len(args.serial or ()) > 1)
    calibration = Calibration(args.cell_mm)
    # The recording's robot steps at the period the link actually runs (docs/bridge.md, one control period).
    spec = RobotSpec(dt=link_config.period_s)
    watchdog_s = check_timing(args, calibration, spec)
    # A robot that answers late (a loaded host) is waited for until it would count as stale, and at most
    # until half its watchdog less one period has passed since its last command (which went out a period
    # before this cycle's): a report lost with its odometry leaves the next command half the watchdog.
    period_s = 1.0 / args.rate
    wait_limit_s = max(cast(float, link_config.deadline_s),
                       min(link_config.stale_after * period_s, watchdog_s / 2 - period_s))
    link_config = replace(link_config, wait_limit_s=wait_limit_s)
    world_seed, controller_seed = np.random.SeedSequence(args.seed).spawn(2)
    controller: Controller = load_controller(
        args.controller, world=make_world("maze", seed=np.random.default_rng(world_seed)), spec=RobotSpec(),
        rng=np.random.default_rng(controller_seed),
    )
    world = start_poses = None  # the mock robots' map and start, kept in the recording (real robots' are not known)
    if args.mock:
        from colony.hardware.mock import mock_start_poses, mock_world

        world = mock_world(arena.world if arena is not None else args.mock_world, args.seed)
        start_poses = arena.poses(len(robot_ids)) if arena is not None else mock_start_poses(world, len(robot_ids),
                                                                                               args.seed)
    controller_period_s = getattr(controller, "period_s", None) if routine is None else None
    every = controller_cycles(controller_period_s, link_config.period_s, args.resample)
    script = routine.speeds() if routine is not None else None
    meta = {
        "source": "hardware",
        "transport": "mock-" + args.mock if args.mock else ("serial" if args.serial else f"can:{args.interface}"),
        "mock_firmware": args.mock_firmware if args.mock else None,
        "robot_ids": list(robot_ids),
        "rate_hz": args.rate,
        "cell_mm": args.cell_mm,
        "seed": args.seed,
        "world": (f"arena:{arena.name}" if arena is not None else
                  f"mock:{args.mock_world}" if args.mock else "physical"),
        "controller": ("routine:" + routine.name if routine is not None
                       else type(controller).__name__ if args.controller in untrained() else str(args.controller)),
        "controller_params": controller.params() if hasattr(controller, "params") else {},
        "robot": asdict(spec),
        "num_sensors": spec.num_sensors,
        "num_actions": 2,
        **hardware_columns(),
        "units": "observations in cells (cell_mm millimetres each), actions in cells/s; robot holds robot ids; "
                 "odometry: (left, right) wheel travel since the robot's boot, mm, NaN before the first; "
                 "time: host clock when the cycle's commands went out, s since the Unix epoch; "
                 "link: the link's view after the cycle (link_fields; status indexes link_statuses); "
                 "start_poses (mock robots): where each robot (by id) was placed, x, y in cells, heading in radians",
        "valid": "a fresh reading of this cycle from a robot the link was driving",
        "control_period_s": link_config.period_s * every,
        "resample": args.resample if every > 1 else None,
        **({"routine": routine.to_json(), "arena": arena.to_json()} if routine is not None and arena is not None else {}),
        **({"world_map": world.to_text(), "cell_size": world.cell_size} if world is not None else {}),
        **({"start_poses": {str(robot): [float(v) for v in pose] for robot, pose in zip(robot_ids, start_poses)}}
           if start_poses is not None else {}),
        **({"mock_robot_model": args.robot_model, "mock_robot_model_vary": args.robot_model_vary}
           if args.mock and args.robot_model is not None else {}),
    }
    out, log = check_outputs(args)  # claimed from here on: committed, discarded or released below
    progress = Progress(not args.quiet)
    run = Run(robot_ids, link_config.period_s)
    link = writer = None
    started = False  # the robots answered: from here on what the run did is worth keeping
    outputs = [output for output in (out, log) if output is not None]
    try:
        with contextlib.ExitStack() as stack:
            try:
                view = open_live(args, robots_scene(robot_ids, spec, args.cell_mm, world, start_poses), prog=PROG)
                live = RobotsLive(view, cell_mm=args.cell_mm, clock=run.clock) if view is not None else None
                if view is not None:
                    stack.callback(view.close)
                transport = _open_transport(args, robot_ids, plan, log, watchdog_s, stack, world, start_poses)
                stack.callback(transport.close)
                link = Link(transport, link_config)
                link.start()  # the robots answered and speak our protocol: only now is --out written
                started = True
                if out is not None:
                    writer = stack.enter_context(DatasetWriter(out.partial, meta, fsync=True))
                speeds = np.zeros((len(robot_ids), 2))
                deadline = None if args.duration is None else time.monotonic() + args.duration
                last_flush = time.monotonic()
                progress.begin()
                while (args.steps is None or run.cycles < args.steps) and (
                    deadline is None or time.monotonic() < deadline
                ):
                    result = link.cycle(calibration.speeds_to_mm_s(speeds))
                    drive = Drive.of(result, calibration, spec)  # docs/bridge.md: who is driven, with what
                    if script is not None:
                        wanted = script[run.cycles] if run.cycles < len(script) else np.zeros(2, dtype=np.float32)
                        speeds = drive.speeds(np.tile(wanted, (len(robot_ids), 1)), spec)
                    elif run.cycles % every == 0:
                        speeds = drive.act(controller, spec)
                    else:  # --resample hold: the controller's last speeds, for robots still driven
                        speeds = drive.speeds(speeds, spec)
                    run.add(result, drive.readings, speeds, drive.valid, drive.driven, link.counters)
                    if live is not None:
                        live.log_cycle(result, drive.readings, speeds, link.counters)
                    halted = [robot for robot, status in zip(robot_ids, result.status) if status in HALTED]
                    if halted and args.reenable:
                        link.enable(halted)
                        run.reenables += len(halted)
                    if time.monotonic() - last_flush >= args.flush_s:
                        with signals.deferred():  # a chunk is written whole or not at all
                            run.flush(writer)
                        last_flush = time.monotonic()
                    progress.update(run.cycles, link)
            finally:
                signals.hold()  # from here on every signal waits until the clean-up is done
                progress.end_loop()
                if link is not None:
                    link.stop()  # the robots first, then the file
                if writer is not None:
                    run.flush(writer)
                if link is not None:
                    progress.update(run.cycles, link, force=True)
                progress.end()
        if signals.first is not None:  # it came during the clean-up, and waited for it
            raise KeyboardInterrupt
    except KeyboardInterrupt:
        if not started:
            for output in outputs:
                output.discard()
            print(f"{PROG}: interrupted; robots stopped, {_written(args, None)}", file=sys.stderr)
        else:
            for output in outputs:
                output.commit()
            print_summary(PROG, args.out, run, link, _rows(writer), args.reenable)
            print(f"{PROG}: interrupted; robots stopped, {_written(args, writer)}", file=sys.stderr)
        return signals.status
    except BaseException:
        for output in outputs:
            if not started:
                output.discard()  # no robot answered: nothing was recorded
            elif output.partial.exists():
                print(f"{PROG}: the run failed; what it recorded is in {output.partial}", file=sys.stderr)
            output.release()
        raise
    for output in outputs:
        output.commit()
    print_summary(PROG, args.out, run, link, _rows(writer), args.reenable)
    return 0


def _routine(args: argparse.Namespace) -> tuple[Arena | None, Routine | None]:
    """The arena and the scripted routine of ``--routine``/``--map``, checked with the flags they exclude."""
    if args.robot_model is not None and not args.mock:
        raise ConfigError("--robot-model gives the mock robots a model of their own; it needs --mock can|serial "
                          "(real robots have theirs: measure it with --routine calibrate and colony calibrate)")
    if args.robot_model_vary and args.robot_model is None:
        raise ConfigError("--robot-model-vary draws each robot from a --robot-model; give one (e.g. --robot-model worn)")
    if args.routine is None:
        if args.map is not None and not args.mock:
            raise ConfigError("--map names the arena of --routine calibrate (or the mock robots' start); give --routine "
                              "calibrate, or --mock to start the mock robots there")
        return (load_arena(args.map) if args.map is not None else None), None
    if args.controller != "rule":
        raise ConfigError(f"--routine {args.routine} drives the robots itself; drop --controller {args.controller}")
    if args.resample is not None:
        raise ConfigError("--resample is for a controller trained at another period; --routine runs at --rate")
    arena = load_arena(args.map if args.map is not None else "bench")
    return arena, calibration_routine(1.0 / args.rate, wall_cells=arena.wall_ahead, radius=RobotSpec().radius)


def _rows(writer: DatasetWriter | None) -> int | None:
    """Rows written, or None for a drive-only run."""
    return None if writer is None else writer.rows


def _written(args: argparse.Namespace, writer: DatasetWriter | None) -> str:
    if args.out is None:
        return "nothing recorded (no --out)"
    return f"{args.out} not written" if writer is None else f"{args.out} written ({writer.rows} rows)"


def _parser():
    """The tool's argument parser (its flags live in collect_options)."""
    return parser(PROG, __doc__.split("\n\n")[0])


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point; returns 0 on success, 2 on a usage or hardware error, 128 + the signal when interrupted."""
    with Signals() as signals:
        if _STARTING:  # it came while the modules loaded; from here on Signals handles them
            print(f"{PROG}: interrupted while starting; no robot driven, nothing written", file=sys.stderr)
            return 128 + _STARTING[0]
        args = _parser().parse_args(argv)
        try:
            return collect(args, signals)
        except KeyboardInterrupt:
            print(f"{PROG}: interrupted before any robot was driven; {_written(args, None)}", file=sys.stderr)
            return signals.status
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
    status = main()
    # Everything is stopped, closed and renamed. The interpreter's own teardown (a second or so of
    # unloading numba and the rest) is skipped: during it a second Ctrl-C printed a traceback and a
    # second SIGTERM killed the process, changing the exit status the run had earned.
    sys.stdout.flush()
    sys.stderr.flush()
    os._exit(status)
