"""``colony record``: sensor/actuator data of a simulated run, in the dataset format (``.cds``)."""

from __future__ import annotations

import argparse

import numpy as np

from colony.commands.arguments import add_episode_flags, add_threads_flag, integer_at_least, load_controller, new_output
from colony.commands.live_flags import add_live_flags, live_speed, open_live

__all__ = ["add_parser", "run", "MAX_STEPS"]

MAX_STEPS = 2**32 - 1
"""Most steps a recording holds: a row stores its step as an unsigned 32-bit integer."""
_BYTES_PER_ROBOT_STEP = 40
"""What a simulated run keeps per robot and step: its pose, distance and wheel speeds (colony.control.rollout.run)."""


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("record", help="record sensor/actuator data of a simulated run")
    add_episode_flags(p)
    p.add_argument("--steps", type=integer_at_least(1, MAX_STEPS), default=50,
                   help="steps of dt to record; rows = robots x steps (default: 50)")
    p.add_argument("--out", required=True, help="dataset file to write (.cds); required")
    p.add_argument("--force", action="store_true", help="replace an existing --out (default: refuse it)")
    add_threads_flag(p)
    add_live_flags(p, simulated=True)
    p.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    from colony.control.rollout import run as run_swarm
    from colony.memory import check_memory
    from colony.learning.recording import recording_metadata
    from colony.learning.dataset import DatasetWriter, row_dtype
    from colony.logs.live import LiveRecorder, SimulatorLive, simulator_scene
    from colony.sim.worldgen import resolve_world
    from colony.sim.robot import RobotSpec
    from colony.sim.swarm import random_poses, robot_memory

    with new_output(args.out, force=args.force, inputs=(args.world, args.controller)):
        spec = RobotSpec()
        # Checked before the first allocation: the rollout's arrays and one step's chunk of rows (packed, then its bytes).
        check_memory((_BYTES_PER_ROBOT_STEP * (args.steps + 1) + 2 * row_dtype(spec.num_sensors, 2, ("reward", "pose")).itemsize
                      + robot_memory(1, spec.num_sensors)) * args.robots, f"--steps {args.steps} of --robots {args.robots}")
        world_seed, pose_seed, controller_seed = np.random.SeedSequence(args.seed).spawn(3)
        world = resolve_world(args.world, size=args.size, seed=np.random.default_rng(world_seed))
        controller = load_controller(args.controller, world=world, spec=spec,
                                     rng=np.random.default_rng(controller_seed))
        poses = random_poses(world, args.robots, np.random.default_rng(pose_seed))
        meta = recording_metadata(world, controller, spec, seed=args.seed)
        # Staged: the rows go to <out>.part, renamed to --out when the run ends (Ctrl-C included);
        # a run that fails or is killed leaves --out as it was and its rows in the .part file.
        view = open_live(args, simulator_scene(world, args.robots, spec), prog="colony record")
        try:
            with DatasetWriter(args.out, meta, staged=True) as writer:
                recorder = writer if view is None else LiveRecorder(SimulatorLive(view, speed=live_speed(args)), writer)
                run_swarm(world, controller, poses, args.steps, spec, writer=recorder)
        finally:
            if view is not None:
                view.close()
    print(f"recorded {writer.rows} rows ({args.robots} robots x {args.steps} steps) to {args.out}")
    return 0
