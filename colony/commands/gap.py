"""``colony gap``: how far the simulator's prediction is from the robots, as numbers.

Runs one controller for the same time from the same start poses in the same world: in the ideal
simulator (at the controller's period), in the calibrated simulator (``--model``, a file of
``colony calibrate``, at the robots' control period with the controller's speeds held between its
decisions) and on the robots (``--mock can|serial`` with a hidden ``--robot-model`` in CI; real
robots with ``--interface/--channel`` or ``--serial``, placed at the printed start poses), and
reports mean distance, cells visited and time stuck for each, with each simulator's prediction
error (:mod:`colony.hardware.gap`). On the mock, poses are the mock's own; on real robots they
are dead-reckoned from odometry with the model's wheel base.
"""

from __future__ import annotations

import argparse
import json
import math
from typing import Any, cast

import numpy as np

from colony.commands.arguments import check_new_output, count, natural, positive_number
from colony.errors import ConfigError, HardwareError

__all__ = ["add_parser", "run"]

PROG = "colony gap"


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("gap", help="a controller in the ideal simulator, a calibrated one and on the robots: distance, "
                                   "cells, stuck time and each simulator's prediction error")
    p.add_argument("--controller", default="rule", help="rule, or a weights file (.npz) (default: rule)")
    p.add_argument("--model", default=None,
                   help="the calibrated robot model (NAME.control.toml from colony calibrate; the calibrated "
                        "simulator runs at --rate, and a file stating another period has its latency converted) "
                        "(default: none, no calibrated run)")
    robots = p.add_argument_group("the robots (choose one)")
    robots.add_argument("--mock", choices=("can", "serial"), help="mock robots over virtual CAN or a pty")
    robots.add_argument("--interface", help="python-can interface of the real robots (socketcan, pcan, ...)")
    robots.add_argument("--channel", help="CAN channel of the real robots, e.g. can0")
    robots.add_argument("--bitrate", type=int, default=1_000_000, help="CAN bit rate, bit/s (default 1000000)")
    robots.add_argument("--serial", action="append", metavar="PORT",
                        help="serial port of the real robots; repeat for one per robot (default: none)")
    p.add_argument("--robot-model", default=None, metavar="PRESET|FILE[,...]",
                   help="with --mock: the mock robots' hidden model (default: none, the ideal robot)")
    p.add_argument("--robot-model-vary", action="store_true",
                   help="with --mock: each mock robot draws its model from its standard errors (default: off)")
    p.add_argument("--robots", default=None, help="robot ids, e.g. 1-8 (default: 1-8)")
    p.add_argument("--world", default="maze", help="maze, aggregate, empty or a text map file (default: maze)")
    p.add_argument("--seed", type=natural, default=0, help="seed of the world, the start poses and the mock (default 0)")
    p.add_argument("--seconds", type=positive_number, default=60.0, help="how long each run lasts, s (default 60)")
    p.add_argument("--rate", type=positive_number, default=50.0, help="the robots' control rate, Hz (default 50)")
    p.add_argument("--cell-mm", type=positive_number, default=100.0, help="millimetres per cell, mm (default 100)")
    p.add_argument("--watchdog-s", type=positive_number, default=0.1,
                   help="the robots' command watchdog, s; the mock robots get it (default 0.1)")
    p.add_argument("--sim-runs", type=count, default=5,
                   help="runs of each simulator averaged (noise drawn anew each run) (default 5)")
    p.add_argument("--out", default=None, help="also write the figures as JSON here (default: none)")
    p.add_argument("--force", action="store_true", help="replace an existing --out (default: refuse it)")
    p.set_defaults(run=run)


def _world(args: argparse.Namespace, rng: np.random.Generator):
    from pathlib import Path

    from colony.sim.world import World
    from colony.sim.worldgen import make_world

    if Path(args.world).exists():
        return World.load(args.world)
    return make_world(args.world, seed=rng)


def _controller(name: str):
    from colony.commands.arguments import load_controller

    if name == "random":
        raise ConfigError("colony gap compares a deterministic controller: give rule or a weights file (.npz)")
    return load_controller(name)


def _transport(args: argparse.Namespace, ids: tuple[int, ...], world: Any, poses: np.ndarray, stack: Any):
    """The transport to the robots, and a reader of their true poses (None: dead-reckon them)."""
    from colony.hardware.calibration import Calibration
    from firmware_protocol.transport import CanTransport, SerialTransport

    if args.mock:
        from colony.hardware.mock import serve, simulated_colony
        from colony.hardware.mock_models import resolve_models
        from colony.hardware.physics import SimPhysics

        model = None
        if args.robot_model is not None:
            model = resolve_models(args.robot_model, len(ids), seed=args.seed, vary=args.robot_model_vary)
        mock = simulated_colony(world, robot_ids=ids, seed=args.seed, poses=poses, robot_model=model,
                                calibration=Calibration(args.cell_mm), watchdog_s=args.watchdog_s)
        stack.callback(mock.stop)
        physics = mock.physics
        physics = cast(SimPhysics, physics)  # simulated_colony builds its own
        return serve(mock, args.mock), physics.poses
    if args.robot_model is not None or args.robot_model_vary:
        raise ConfigError("--robot-model gives the mock robots a hidden model; it needs --mock can|serial")
    if args.serial:
        return SerialTransport(args.serial, robot_ids=ids), None
    if not (args.interface and args.channel):
        raise ConfigError("say where the robots are: --mock can|serial, --interface and --channel, or --serial PORT")
    return CanTransport(interface=args.interface, channel=args.channel, bitrate=args.bitrate, robot_ids=ids), None


def _link_config(args: argparse.Namespace, ids: tuple[int, ...]) -> Any:
    """The robots' link at ``--rate``, refused before any run when its line (``--bitrate``, or the serial
    ports: one shared, or one per robot) cannot carry that many robots that often."""
    from firmware_protocol.errors import SettingError
    from firmware_protocol.host.link import LinkConfig

    try:
        return LinkConfig(robot_ids=ids, period_s=1.0 / args.rate, bitrate=args.bitrate, hello_timeout_s=5.0,
                          serial_baudrate=1_000_000 if (args.serial or args.mock == "serial") else None,
                          serial_per_robot=bool(args.serial) and len(args.serial) > 1)
    except SettingError as err:
        raise ConfigError(f"the robots' link: {err}") from err


def _on_robots(args: argparse.Namespace, controller: Any, decision_s: float, world: Any, poses: np.ndarray,
               ids: tuple[int, ...], wheel_base: float, config: Any):
    """The controller on the robots for ``--seconds``: its decisions every ``decision_s``, held between."""
    from firmware_protocol import ProtocolError

    try:
        return _drive(args, controller, decision_s, world, poses, ids, wheel_base, config)
    except ProtocolError as err:  # the robots' link, translated once here
        raise HardwareError(f"the robots' link failed: {err}") from err


def _drive(args: argparse.Namespace, controller: Any, decision_s: float, world: Any, poses: np.ndarray,
           ids: tuple[int, ...], wheel_base: float, config: Any):
    import contextlib

    from colony.hardware.calibration import Calibration
    from colony.hardware.env import HardwareEnv
    from colony.hardware.gap import metrics
    from colony.sim.robot import RobotSpec
    from firmware_protocol.host.link import Link

    decisions = int(round(args.seconds / decision_s))
    spec = RobotSpec(dt=decision_s)
    calibration = Calibration(args.cell_mm)
    with contextlib.ExitStack() as stack:
        transport, truth = _transport(args, ids, world, poses, stack)
        link = Link(transport, config)
        env = HardwareEnv(link, max_cycles=decisions, robot=spec, calibration=calibration, resample="hold")
        stack.callback(env.close)
        observations, infos = env.reset()
        agents = list(env.possible_agents)
        sampled = np.empty((decisions + 1, len(ids), 3))
        sampled[0] = poses
        start = np.array([infos[a]["odometry_mm"] for a in agents])
        reckoned = poses.copy()
        previous = start.copy()
        distance = np.zeros(len(ids))
        for t in range(decisions):
            readings = np.nan_to_num(np.array([observations[a] for a in agents]), nan=spec.max_range)
            actions = np.asarray(controller.act(readings), dtype=np.float32)
            observations, rewards, _, _, infos = env.step(dict(zip(agents, actions)))
            distance += np.array([rewards[a] for a in agents])
            if truth is not None:
                sampled[t + 1] = truth()
            else:  # dead reckoning from odometry, with the model's wheel base
                travel = np.array([infos[a]["odometry_mm"] for a in agents])
                step = np.nan_to_num(travel - previous) / args.cell_mm
                previous = np.where(np.isfinite(travel), travel, previous)
                forward, turn = step.sum(axis=1) / 2, (step[:, 1] - step[:, 0]) / wheel_base
                middle = reckoned[:, 2] + turn / 2
                reckoned[:, 0] += forward * np.cos(middle)
                reckoned[:, 1] += forward * np.sin(middle)
                reckoned[:, 2] += turn
                sampled[t + 1] = reckoned
        counters = link.counters
    return metrics(sampled, distance, decision_s, world.cell_size), counters


def _cycles(count: int) -> str:
    return f"{count} cycle{'' if count == 1 else 's'}"


def _averaged(runs: list[Any]) -> dict[str, float]:
    means = [r.means() for r in runs]
    return {key: float(np.mean([m[key] for m in means])) for key in means[0]}


def run(args: argparse.Namespace) -> int:
    from colony.hardware.gap import prediction_error, simulate
    from colony.sim.robot import RobotSpec
    from colony.sim.robot_model import RobotModelDistribution
    from colony.sim.swarm import random_poses
    from colony.validate import id_list
    from firmware_protocol import COLONY_ROBOT_IDS

    if args.out is not None:
        check_new_output(args.out, force=args.force)
    if args.robot_model_vary and args.robot_model is None:
        raise ConfigError("--robot-model-vary draws each robot from a --robot-model; give one")
    ids = tuple(COLONY_ROBOT_IDS) if args.robots is None else id_list(args.robots, "--robots", low=1, high=31)
    controller = _controller(args.controller)
    decision_s = float(getattr(controller, "period_s", RobotSpec().dt))
    control_s = 1.0 / args.rate
    if abs(decision_s / control_s - round(decision_s / control_s)) > 1e-6:
        raise ConfigError(f"the controller's period {decision_s:g} s is not a whole number of --rate periods "
                          f"({control_s:g} s); choose --rate {round(decision_s / control_s) or 1}/{decision_s:g} Hz")
    link_config = _link_config(args, ids)
    stated = RobotModelDistribution.load(args.model).mean if args.model is not None else None
    model = stated.at_step(control_s) if stated is not None else None  # its latency in the robots' cycles
    world_seed, pose_seed, *sim_seeds = np.random.SeedSequence(args.seed).spawn(2 + 2 * args.sim_runs)
    world = _world(args, np.random.default_rng(world_seed))
    poses = random_poses(world, len(ids), np.random.default_rng(pose_seed))
    print(f"{PROG}: {args.controller} ({decision_s:g} s period), {len(ids)} robots, world {args.world} "
          f"(seed {args.seed}), {args.seconds:g} s each run; robots at {args.rate:g} Hz")
    if stated is not None and model is not None and model is not stated and stated.period_s is not None:
        print(f"{PROG}: {args.model}'s latency, {_cycles(stated.latency_cycles)} of {stated.period_s:g} s, runs as "
              f"{_cycles(model.latency_cycles)} of the robots' {control_s:g} s")
    for robot, pose in zip(ids, poses):
        print(f"{PROG}: robot {robot} starts at x {pose[0]:.2f}, y {pose[1]:.2f} cells, heading "
              f"{math.degrees(pose[2]):.0f} deg")
    rows: dict[str, dict[str, float]] = {}
    rows["ideal simulator"] = _averaged([
        simulate(world, controller, poses, args.seconds, decision_s=decision_s, step_s=decision_s,
                 rng=np.random.default_rng(seed)) for seed in sim_seeds[: args.sim_runs]])
    if model is not None:
        rows["calibrated simulator"] = _averaged([
            simulate(world, controller, poses, args.seconds, decision_s=decision_s, step_s=control_s,
                     robot_model=model, rng=np.random.default_rng(seed)) for seed in sim_seeds[args.sim_runs:]])
    wheel_base = model.wheel_base_wu if model is not None and model.wheel_base_wu else RobotSpec().wheel_base
    measured, counters = _on_robots(args, controller, decision_s, world, poses, ids, wheel_base, link_config)
    rows["robots"] = measured.means()
    errors = {name: prediction_error(values, rows["robots"]) for name, values in rows.items() if name != "robots"}
    print(f"{'':>22} {'distance':>10} {'cells':>8} {'stuck s':>8}   prediction error (distance, cells, stuck)")
    for name, values in rows.items():
        error = errors.get(name)
        told = "" if error is None else "   " + ", ".join(
            "n/a" if math.isnan(error[k]) else f"{100 * error[k]:+.1f}%" for k in ("distance", "cells", "stuck_s"))
        print(f"{name:>22} {values['distance']:>10.2f} {values['cells']:>8.1f} {values['stuck_s']:>8.1f}{told}")
    share = counters.reports_missing / max(1, counters.cycles * len(ids))
    print(f"{PROG}: robots' link: {counters.reports_missing} readings missing ({100 * share:.1f}% of robot-cycles, "
          f"each a cycle the robot stood still), {counters.watchdog_trips} watchdog trips")
    if args.out is not None:
        from colony.files import write_text

        write_text(args.out, json.dumps({"controller": args.controller, "period_s": decision_s, "rate_hz": args.rate,
                                         "seconds": args.seconds, "robots": list(ids), "world": args.world,
                                         "seed": args.seed, "model": args.model, "mock_robot_model": args.robot_model,
                                         "means": rows, "prediction_error": errors, "missing_share": share,
                                         "per_robot": {"distance": measured.distance.tolist(),
                                                       "cells": measured.cells.tolist(),
                                                       "stuck_s": measured.stuck_s.tolist()}}, indent=2) + "\n")
    return 0
