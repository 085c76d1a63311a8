"""``colony record``: sensor/actuator data of a simulated run, in the dataset format (``.cds``)."""

from __future__ import annotations

import argparse

import numpy as np

from colony.commands.arguments import add_episode_flags, add_threads_flag, check_new_output, count, load_controller

__all__ = ["add_parser", "run"]


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("record", help="record sensor/actuator data of a simulated run")
    add_episode_flags(p)
    p.add_argument("--steps", type=count, default=50, help="steps of dt to record; rows = robots x steps (default: 50)")
    p.add_argument("--out", required=True, help="dataset file to write (.cds); required")
    p.add_argument("--force", action="store_true", help="replace an existing --out (default: refuse it)")
    add_threads_flag(p)
    p.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    from colony.control.rollout import run as run_swarm
    from colony.learning.recording import recording_metadata
    from colony.learning.dataset import DatasetWriter
    from colony.sim.worldgen import resolve_world
    from colony.sim.robot import RobotSpec
    from colony.sim.swarm import random_poses

    check_new_output(args.out, force=args.force, inputs=(args.world, args.controller))
    spec = RobotSpec()
    world_seed, pose_seed, controller_seed = np.random.SeedSequence(args.seed).spawn(3)
    world = resolve_world(args.world, size=args.size, seed=np.random.default_rng(world_seed))
    controller = load_controller(args.controller, world=world, spec=spec, rng=np.random.default_rng(controller_seed))
    poses = random_poses(world, args.robots, np.random.default_rng(pose_seed))
    meta = recording_metadata(world, controller, spec, seed=args.seed)
    # Staged: the rows go to <out>.part, renamed to --out when the run ends (Ctrl-C included);
    # a run that fails or is killed leaves --out as it was and its rows in the .part file.
    with DatasetWriter(args.out, meta, staged=True) as writer:
        run_swarm(world, controller, poses, args.steps, spec, writer=writer)
    print(f"recorded {writer.rows} rows ({args.robots} robots x {args.steps} steps) to {args.out}")
    return 0
