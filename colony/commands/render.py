"""``colony render``: a world and a short episode as PNG and, optionally, an animated GIF."""

from __future__ import annotations

import argparse
import contextlib

import numpy as np
from numpy.typing import NDArray

from colony.commands.arguments import (
    add_episode_flags, add_threads_flag, atomic_output, count, load_controller, natural, new_output, output_dir,
)
from colony.commands.live_flags import add_live_flags, live_speed, open_live
from colony.errors import ConfigError

__all__ = ["add_parser", "run"]


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("render", help="render a world and a short episode to PNG (its last frame) and GIF")
    add_episode_flags(p)
    p.add_argument("--steps", type=natural, default=100, help="episode length, in steps of dt (default: 100)")
    p.add_argument("--every", type=count, default=2, help="keep every k-th step as a GIF frame (default: 2)")
    p.add_argument("--gif", action="store_true", help="also write an animated GIF (default: PNG only)")
    p.add_argument("--out", default="renders", help="output folder, created if missing (default: renders)")
    p.add_argument("--force", action="store_true", help="replace existing pictures in --out (default: refuse them)")
    add_threads_flag(p)
    add_live_flags(p, simulated=True)
    p.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    from colony.logs.live import SimulatorLive, simulator_scene
    from colony.memory import check_memory
    from colony.sim import render
    from colony.sim.env import parallel_env

    env = parallel_env(world=args.world, num_robots=args.robots, world_size=args.size,
                       max_cycles=max(1, args.steps), render_mode="rgb_array")
    env_seed, controller_seed = np.random.SeedSequence(args.seed).spawn(2)
    observations, _ = env.reset(seed=int(env_seed.generate_state(1)[0]))
    controller = load_controller(args.controller, world=env.world, spec=env.robot,
                                 rng=np.random.default_rng(controller_seed))
    world = env.swarm.world
    kept = args.steps // args.every + 2
    # Checked before the first frame is drawn: the kept frames, one being drawn, and a GIF's copy of them.
    check_memory(render.frame_bytes(world) * ((2 if args.gif else 1) * kept + 4),
                 f"--steps {args.steps} --every {args.every}{' --gif' if args.gif else ''}: {kept} frames of "
                 f"{world.cols * render.PIXELS_PER_CELL}x{world.rows * render.PIXELS_PER_CELL} pixels")
    out = output_dir(args.out)
    name = world.name
    inputs = (args.world, args.controller)
    with contextlib.ExitStack() as claims:
        png_path = claims.enter_context(new_output(out / f"{name}.png", force=args.force, inputs=inputs))
        gif_path = claims.enter_context(new_output(out / f"{name}.gif", force=args.force, inputs=inputs)) \
            if args.gif else None
        view = open_live(args, simulator_scene(world, args.robots, env.robot), prog="colony render")
        live = None
        if view is not None:
            claims.callback(view.close)
            live = SimulatorLive(view, speed=live_speed(args))

        def frame() -> NDArray[np.uint8]:
            image = env.render()
            if image is None:  # unreachable: the env was made with render_mode="rgb_array"
                raise ConfigError("the environment rendered no frame")
            return image

        frames = [frame()]
        for step in range(1, args.steps + 1):
            readings = np.stack([observations[a] for a in env.agents])
            actions = controller.act(readings)
            if live is not None:  # the readings, the speeds chosen from them, the poses they were sensed at
                live.log_step(step - 1, readings, actions, env.swarm.poses)
            observations, *_ = env.step(dict(zip(env.agents, actions)))
            if step % max(1, args.every) == 0 or step == args.steps:
                frames.append(frame())
        with atomic_output(png_path) as temporary:
            render.save_png(frames[-1], temporary)
        print(f"wrote {png_path} (the last frame: step {env.cycle} of {args.steps}, {args.robots} robots "
              f"with ids, trails of {render.TRAIL_STEPS} steps and the step in its corner)")
        if gif_path is not None:
            with atomic_output(gif_path) as temporary:
                render.save_gif(frames, temporary)
            print(f"wrote {gif_path} ({len(frames)} frames: steps 0 to {env.cycle}, every {args.every})")
    return 0
