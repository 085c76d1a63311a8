"""The ``colony`` command: reproduce the paper, render worlds, record data, train controllers."""

from __future__ import annotations

import argparse
import math
import os
import sys
import time
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from colony.errors import ColonyError, ConfigError

__all__ = ["main", "load_controller", "integer_at_least", "positive_number"]


def load_controller(name: str, *, world=None, spec=None, rng: np.random.Generator | None = None):
    """``rule``, ``random`` (mean/spread measured from the rule controller in ``world``) or a weights file."""
    from colony.control.controllers import RandomController, RuleController
    from colony.control.mlp import MLPController
    from colony.control.rollout import rule_speed_stats

    if name == "rule":
        return RuleController()
    if name == "random":
        if world is None or rng is None:
            raise ConfigError("the random controller needs a world to measure the rule controller's speed in")
        mean, spread = rule_speed_stats(world, RuleController(), spec, rng=rng)
        return RandomController(mean, spread, rng)
    path = Path(name)
    if not path.exists():
        raise ConfigError(f"controller {name!r} is neither 'rule', 'random' nor an existing weights file (.npz)")
    return MLPController.load(path)


def _output_dir(path: str) -> Path:
    """Create the output folder ``path`` (and its parents), or say why it cannot be one."""
    out = Path(path)
    if out.exists() and not out.is_dir():
        raise ConfigError(f"--out {path!r} is a file; give a folder for the outputs")
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as err:
        raise ConfigError(f"cannot use {path!r} as the output folder: {err.strerror or err}") from err
    return out


def _check_output_file(path: str) -> None:
    """Refuse an output file that cannot be written, before any work goes into it."""
    target = Path(path)
    if target.is_dir():
        raise ConfigError(f"--out {path!r} is a folder; give a file name")
    if not target.parent.is_dir():
        raise ConfigError(f"--out {path!r}: the folder {str(target.parent)!r} does not exist")
    if not os.access(target.parent, os.W_OK) or (target.exists() and not os.access(target, os.W_OK)):
        raise ConfigError(f"--out {path!r} is not writable")


def _reproduce(args: argparse.Namespace) -> int:
    from colony.learning.experiment import (
        ExperimentConfig, check_findings, format_table, rule2_examples, run_experiment, write_outputs,
    )
    from colony.learning.training import TrainingConfig

    start = time.perf_counter()
    training = TrainingConfig(max_trials=args.trials)
    config = ExperimentConfig(seed=args.seed, training=training)
    _output_dir(args.out)
    result = run_experiment(config, workdir=args.out, progress=not args.quiet)
    paths = write_outputs(result, args.out)
    print(format_table(result.distance))
    failed = check_findings(result.distance)
    print()
    if failed:
        print("Findings of the paper NOT reproduced by this run:")
        for claim in failed:
            print(f"  - {claim}")
    else:
        print("All findings of the paper checked here are reproduced.")
    print(f"Training: {result.training.trials:,} trials, error {result.training.base_error:.3g} -> "
          f"{result.training.train_error:.3g} in {result.training.elapsed:.1f} s")
    corners = rule2_examples(result)
    print(f"Training set: {len(result.dataset)} examples, {corners} of them with Rule 2 (corner escape) firing")
    if corners < 3:
        print("  Too few corner escapes were recorded for the network to learn them; expect neural robots "
              "to get stuck (try another --seed).")
    print(f"Wrote {', '.join(p.name for p in paths.values())} to {args.out} in {time.perf_counter() - start:.1f} s")
    return 0


def _render(args: argparse.Namespace) -> int:
    from colony.sim import render
    from colony.sim.env import parallel_env

    env = parallel_env(world=args.world, num_robots=args.robots, world_size=args.size,
                       max_cycles=max(1, args.steps), render_mode="rgb_array")
    env_seed, controller_seed = np.random.SeedSequence(args.seed).spawn(2)
    observations, _ = env.reset(seed=int(env_seed.generate_state(1)[0]))
    controller = load_controller(args.controller, world=env.world, spec=env.robot,
                                 rng=np.random.default_rng(controller_seed))
    out = _output_dir(args.out)
    frames = [env.render()]
    for step in range(1, args.steps + 1):
        actions = controller.act(np.stack([observations[a] for a in env.agents]))
        observations, *_ = env.step(dict(zip(env.agents, actions)))
        if step % max(1, args.every) == 0 or step == args.steps:
            frames.append(env.render())
    png = render.save_png(frames[-1], out / f"{env.world.name}.png")
    print(f"wrote {png}")
    if args.gif:
        gif = render.save_gif(frames, out / f"{env.world.name}.gif")
        print(f"wrote {gif} ({len(frames)} frames)")
    return 0


def _record(args: argparse.Namespace) -> int:
    from colony.learning.dataset import DatasetWriter
    from colony.sim.env import resolve_world
    from colony.sim.robot import RobotSpec
    from colony.control.rollout import recording_metadata, run
    from colony.sim.swarm import random_poses

    _check_output_file(args.out)
    spec = RobotSpec()
    world_seed, pose_seed, controller_seed = np.random.SeedSequence(args.seed).spawn(3)
    world = resolve_world(args.world, size=args.size, seed=np.random.default_rng(world_seed))
    controller = load_controller(args.controller, world=world, spec=spec, rng=np.random.default_rng(controller_seed))
    poses = random_poses(world, args.robots, np.random.default_rng(pose_seed))
    meta = recording_metadata(world, controller, spec, seed=args.seed)
    with DatasetWriter(args.out, meta) as writer:
        run(world, controller, poses, args.steps, spec, writer=writer)
    print(f"recorded {writer.rows} rows ({args.robots} robots x {args.steps} steps) to {args.out}")
    return 0


def _train(args: argparse.Namespace) -> int:
    from colony.learning.dataset import load_dataset
    from colony.sim.robot import RobotSpec
    from colony.learning.training import TrainingConfig, train

    _check_output_file(args.out)
    dataset = load_dataset(args.datasets)
    x, y = dataset.training_arrays()
    spec = recorded_robot(dataset.metadata)
    config = TrainingConfig(n_hidden=args.hidden, max_trials=args.trials, seed=args.seed,
                            max_seconds=args.seconds)
    result = train(x, y, config, input_scale=1.0 / spec.max_range, output_scale=spec.max_wheel_speed,
                   progress=not args.quiet)
    result.controller.save(args.out)
    print(f"trained on {len(x)} rows: error {result.base_error:.3g} -> {result.train_error:.3g} "
          f"({result.trials:,} trials, {result.stop_reason}); weights in {args.out}")
    return 0


def recorded_robot(metadata: dict) -> "RobotSpec":
    """The robot a recording was made with (its scales set the network's), default if unrecorded."""
    from colony.sim.robot import RobotSpec

    parts = metadata.get("parts", [metadata])
    specs = {tuple(sorted(p["robot"].items())) for p in parts if isinstance(p.get("robot"), dict)}
    if len(specs) > 1:
        raise ConfigError("the recordings were made with different robots (sensor range or speed); train on one kind")
    if not specs:
        return RobotSpec()
    try:
        return RobotSpec(**dict(specs.pop()))
    except TypeError as err:
        raise ConfigError(f"the recording's robot parameters are not understood: {err}") from err


def integer_at_least(minimum: int):
    """An argparse type: an integer >= ``minimum``, refused with a message that says so."""

    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            value = None
        if value is None or value < minimum:
            raise argparse.ArgumentTypeError(f"must be an integer >= {minimum}, got {text!r}")
        return value

    return parse


def positive_number(text: str) -> float:
    """An argparse type: a finite number > 0."""
    try:
        value = float(text)
    except ValueError:
        value = math.nan
    if not (math.isfinite(value) and value > 0):
        raise argparse.ArgumentTypeError(f"must be a finite number > 0, got {text!r}")
    return value


_count = integer_at_least(1)
_natural = integer_at_least(0)


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="colony", description=__doc__)
    sub = parser.add_subparsers(dest="command", required=True)

    p = sub.add_parser("reproduce", help="run the paper's whole experiment (Figure 4) and write its outputs")
    p.add_argument("--out", default="results", help="results folder (default: results)")
    p.add_argument("--seed", type=_natural, default=0, help="root seed of the whole study (default: 0)")
    p.add_argument("--trials", type=_count, default=1_000_000, help="genetic training trial budget")
    p.add_argument("--quiet", action="store_true", help="no progress bars")
    p.set_defaults(run=_reproduce)

    p = sub.add_parser("render", help="render a world and a short episode to PNG (and GIF)")
    p.add_argument("--world", default="maze", help="maze, aggregate, empty or a map file")
    p.add_argument("--robots", type=_count, default=10)
    p.add_argument("--size", type=_count, default=40, help="world side in cells")
    p.add_argument("--steps", type=_natural, default=100)
    p.add_argument("--every", type=_count, default=2, help="keep every k-th frame in the GIF")
    p.add_argument("--controller", default="rule", help="rule, random or a weights file")
    p.add_argument("--seed", type=_natural, default=0)
    p.add_argument("--gif", action="store_true", help="also write an animated GIF")
    p.add_argument("--out", default="renders")
    p.set_defaults(run=_render)

    p = sub.add_parser("record", help="record sensor/actuator data of a simulated run")
    p.add_argument("--world", default="maze")
    p.add_argument("--robots", type=_count, default=10)
    p.add_argument("--size", type=_count, default=40)
    p.add_argument("--steps", type=_count, default=50)
    p.add_argument("--controller", default="rule", help="rule, random or a weights file")
    p.add_argument("--seed", type=_natural, default=0)
    p.add_argument("--out", required=True, help="dataset file to write (.cds)")
    p.set_defaults(run=_record)

    p = sub.add_parser("train", help="train an MLP controller on recorded data with the paper's GA")
    p.add_argument("datasets", nargs="+", help="one or more .cds recordings (sim or hardware)")
    p.add_argument("--out", required=True, help="weights file to write (.npz)")
    p.add_argument("--hidden", type=_count, default=10)
    p.add_argument("--trials", type=_count, default=1_000_000)
    p.add_argument("--seconds", type=float, default=None, help="wall-time budget")
    p.add_argument("--seed", type=_natural, default=0)
    p.add_argument("--quiet", action="store_true")
    p.set_defaults(run=_train)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``colony`` console script; returns the exit status."""
    args = _parser().parse_args(argv)
    try:
        return args.run(args)
    except ColonyError as err:
        print(f"colony {args.command}: error: {err}", file=sys.stderr)
        return 2
    except OSError as err:  # a disk that filled up or a file that vanished mid-run
        print(f"colony {args.command}: error: {err}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"colony {args.command}: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    raise SystemExit(main())
