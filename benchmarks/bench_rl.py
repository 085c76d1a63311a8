"""Reinforcement-learning speed: the vector env beside the SuperSuit path, and PPO's collection rate.

Prints, in one run, quiet and beside CPU-bound neighbours (``load.py``), agent-steps/s at 1,000
robots of: the README's SuperSuit recipe (``pettingzoo_env_to_vec_env_v1`` + ``concat_vec_envs_v1``)
over 100 copies of 10 robots and over one env of 1,000; ``colony.vector_env`` with 100 worlds of
10 robots and one world of 1,000; and the ratio of the best vector-env figure to the best
SuperSuit one (target: at least 10x). Then Stable-Baselines3 PPO's rollout collection
(``collect_rollouts``: policy forward pass, env step, buffer) in agent-steps/s on
``colony.sb3_vec_env`` and on the SuperSuit path, and PPO's whole ``learn`` (collection and
updates) on ``colony.sb3_vec_env``. Actions are random wheel speeds; worlds are 40x40 mazes;
PyTorch runs on one thread (as the study's ppo learner does).

Run: ``python benchmarks/bench_rl.py [--quick] [--neighbours K]``.
"""

from __future__ import annotations

import argparse
import time
import warnings
from collections.abc import Callable

import numpy as np

import colony
from load import add_arguments, columns, header, quiet_and_loaded, row

ROBOTS = 1_000


def _rate(step: Callable[[], None], seconds: float, rows: int) -> float:
    step()  # warm up (and compile)
    count = 0
    start = time.perf_counter()
    while (elapsed := time.perf_counter() - start) < seconds:
        step()
        count += 1
    return count * rows / elapsed


def supersuit_env(copies: int, robots: int, base_class: str = "gymnasium"):
    """The README's recipe: ``copies`` copies of a ``robots``-robot parallel_env, one row per robot."""
    import supersuit as ss

    env = colony.parallel_env(world="maze", num_robots=robots, max_cycles=1000)
    vec = ss.pettingzoo_env_to_vec_env_v1(env)
    return ss.concat_vec_envs_v1(vec, copies, num_cpus=0, base_class=base_class)


def supersuit_rate(copies: int, robots: int, seconds: float) -> float:
    """agent-steps/s of the SuperSuit path, random actions, across its automatic resets."""
    vec = supersuit_env(copies, robots)
    vec.reset(seed=0)
    actions = np.random.default_rng(0).uniform(-2, 2, (vec.num_envs, 2)).astype(np.float32)
    return _rate(lambda: vec.step(actions), seconds, vec.num_envs)


def vector_rate(worlds: int, robots: int, seconds: float) -> float:
    """agent-steps/s of ``colony.vector_env``, random actions, across its automatic resets."""
    vec = colony.vector_env("maze", robots, num_worlds=worlds, max_cycles=1000)
    vec.reset(seed=0)
    actions = np.random.default_rng(0).uniform(-2, 2, (vec.num_envs, 2)).astype(np.float32)
    return _rate(lambda: vec.step(actions), seconds, vec.num_envs)


def _ppo(env, rollout_steps: int):
    from stable_baselines3 import PPO
    from stable_baselines3.common.utils import set_random_seed

    if hasattr(env, "venv"):  # SuperSuit's ConcatVecEnv has no seed(): the README's two-line workaround
        set_random_seed(0)
        env.venv.reset(seed=0)
        return PPO("MlpPolicy", env, n_steps=rollout_steps, batch_size=1024, n_epochs=1, device="cpu")
    return PPO("MlpPolicy", env, seed=0, n_steps=rollout_steps, batch_size=1024, n_epochs=1, device="cpu")


def collection_rate(make_env: Callable[[], object], seconds: float) -> float:
    """agent-steps/s of PPO's ``collect_rollouts`` (16 steps of every robot per rollout) on ``make_env()``."""
    model = _ppo(make_env(), 16)
    _, callback = model._setup_learn(10**9, callback=None)
    callback.on_training_start(locals(), globals())

    def collect() -> None:
        model.collect_rollouts(model.env, callback, model.rollout_buffer, n_rollout_steps=16)

    return _rate(collect, seconds, 16 * model.env.num_envs)


def learn_rate(seconds: float) -> float:
    """agent-steps/s of PPO's whole ``learn`` (collection, one epoch of updates) on ``colony.sb3_vec_env``."""
    model = _ppo(colony.sb3_vec_env("maze", ROBOTS, max_cycles=1000), 16)
    batch = 16 * ROBOTS
    model.learn(batch)
    start = time.perf_counter()
    done = 0
    while time.perf_counter() - start < seconds:
        model.learn(batch, reset_num_timesteps=False)
        done += batch
    return done / (time.perf_counter() - start)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="short measurement windows")
    add_arguments(parser)
    args = parser.parse_args(argv)
    seconds = 0.5 if args.quick else 1.5
    k = args.neighbours
    import torch

    torch.set_num_threads(1)
    warnings.filterwarnings("ignore", category=UserWarning)  # SB3's note that PPO's MLP runs better on CPU
    header("colony reinforcement-learning benchmark", k)
    print(columns(k))
    print(f"Vector env step, {ROBOTS:,} robots (maze 40x40, random actions)")
    rates = {}
    for label, measure in (
        ("SuperSuit, 100 copies x 10 robots", lambda: supersuit_rate(100, 10, seconds)),
        ("SuperSuit, 1 copy x 1,000 robots", lambda: supersuit_rate(1, ROBOTS, seconds)),
        ("colony.vector_env, 100 worlds x 10", lambda: vector_rate(100, 10, seconds)),
        ("colony.vector_env, 1 world x 1,000", lambda: vector_rate(1, ROBOTS, seconds)),
    ):
        rates[label] = quiet_and_loaded(measure, k)
        print(row(label, *rates[label], "agent-steps/s"))
    quiet = {name: q for name, (q, _) in rates.items()}
    best_vec = max(v for name, v in quiet.items() if name.startswith("colony"))
    best_ss = max(v for name, v in quiet.items() if name.startswith("SuperSuit"))
    print(f"  quiet, best vector env / best SuperSuit: {best_vec / best_ss:.1f}x (target >= 10x)")
    for vec_name, ss_name in (("colony.vector_env, 1 world x 1,000", "SuperSuit, 1 copy x 1,000 robots"),
                              ("colony.vector_env, 100 worlds x 10", "SuperSuit, 100 copies x 10 robots")):
        print(f"  quiet, {vec_name.split(', ')[1]} / {ss_name}: {quiet[vec_name] / quiet[ss_name]:.1f}x")
    print(f"\nStable-Baselines3 PPO at {ROBOTS:,} robots, PyTorch on 1 thread")
    for label, measure in (
        ("collect_rollouts, colony.sb3_vec_env",
         lambda: collection_rate(lambda: colony.sb3_vec_env("maze", ROBOTS, max_cycles=1000), seconds)),
        ("collect_rollouts, SuperSuit 100 x 10",
         lambda: collection_rate(lambda: supersuit_env(100, 10, "stable_baselines3"), seconds)),
        ("learn (collect + update), sb3_vec_env", lambda: learn_rate(2 * seconds)),
    ):
        print(row(label, *quiet_and_loaded(measure, k), "agent-steps/s"))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
