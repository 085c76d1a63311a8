"""PPO on each reward against the rule controller in unseen mazes: cells visited and distance over seeds.

Trains ``colony.rl.ppo.train_ppo`` with ``PPOSettings(reward=...)`` for each seed, then runs the
policy and the rule controller from the same poses in the same unseen layouts (drawn from seeds
the training never used) and prints, per seed and as a mean with a 95% t-interval over seeds,
the cells each robot visited and the distance it travelled in an episode.

    python benchmarks/bench_ppo_reward.py --reward coverage --seeds 5 --timesteps 2000000 --log-std-init -1 --use-sde

(or one process per seed, ``--first-seed K --seeds 1``, to use more cores).
"""

from __future__ import annotations

import argparse
import time

import numpy as np
from scipy import stats

import colony
from colony.controllers import RuleController
from colony.rl.ppo import PPOSettings, train_ppo

_HELD_OUT = 10_000
"""Evaluation seeds start here: no training layout comes from them."""


def episode(controller, world: str, size: int, steps: int, seed: int, worlds: int, robots: int) -> tuple[float, float]:
    """Mean cells visited and distance travelled per robot in ``worlds`` unseen layouts of ``steps`` steps."""
    envs = colony.vector_env(world, robots, num_worlds=worlds, world_size=size, max_cycles=steps, reward="coverage")
    observations, _ = envs.reset(seed=seed)
    new_cells = np.zeros(envs.num_envs)
    for _ in range(steps):
        observations, rewards, _, _, infos = envs.step(controller.act(observations))
        new_cells += rewards
    return float(np.mean(new_cells + 1.0)), float(np.mean(infos["distance"]))


def interval(values: np.ndarray) -> str:
    mean = float(np.mean(values))
    if len(values) < 2:
        return f"{mean:.1f}"
    half = float(stats.t.ppf(0.975, len(values) - 1) * stats.sem(values))
    return f"{mean:.1f} [{mean - half:.1f}, {mean + half:.1f}]"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--reward", default="coverage", choices=["distance", "coverage", "floreano"])
    parser.add_argument("--seeds", type=int, default=5)
    parser.add_argument("--timesteps", type=int, default=400_000)
    parser.add_argument("--world", default="maze")
    parser.add_argument("--size", type=int, default=40)
    parser.add_argument("--steps", type=int, default=200, help="episode length, training and evaluation")
    parser.add_argument("--ent-coef", type=float, default=0.0)
    parser.add_argument("--n-steps", type=int, default=getattr(PPOSettings(), "n_steps"))
    parser.add_argument("--n-epochs", type=int, default=getattr(PPOSettings(), "n_epochs"))
    parser.add_argument("--batch-size", type=int, default=getattr(PPOSettings(), "batch_size"))
    parser.add_argument("--gamma", type=float, default=getattr(PPOSettings(), "gamma"))
    parser.add_argument("--log-std-init", type=float, default=getattr(PPOSettings(), "log_std_init"))
    parser.add_argument("--use-sde", action="store_true", help="state-dependent exploration (PPOSettings.use_sde)")
    parser.add_argument("--sde-sample-freq", type=int, default=getattr(PPOSettings(), "sde_sample_freq"))
    parser.add_argument("--first-seed", type=int, default=0)
    args = parser.parse_args(argv)
    settings = PPOSettings(timesteps=args.timesteps, reward=args.reward, ent_coef=args.ent_coef, n_steps=args.n_steps,
                           n_epochs=args.n_epochs, batch_size=args.batch_size, gamma=args.gamma,
                           log_std_init=args.log_std_init, use_sde=args.use_sde,
                           sde_sample_freq=args.sde_sample_freq)
    rule = RuleController()
    rows = []
    print(f"PPO reward={args.reward}, {args.timesteps} agent-steps per seed, n_steps {args.n_steps}, "
          f"n_epochs {args.n_epochs}, batch {args.batch_size}, gamma {args.gamma}, ent_coef {args.ent_coef}, "
          f"log_std_init {args.log_std_init}, use_sde {args.use_sde} (every {args.sde_sample_freq}), "
          f"{args.world} {args.size}x{args.size}, "
          f"{args.steps}-step episodes; evaluation: 5 unseen layouts x 20 robots per seed")
    print("seed  policy_cells  rule_cells  policy_distance  rule_distance  train_s")
    for seed in range(args.first_seed, args.first_seed + args.seeds):
        start = time.perf_counter()
        policy, _ = train_ppo(args.world, args.size, args.steps, seed, settings)
        seconds = time.perf_counter() - start
        evaluation = _HELD_OUT + seed
        p_cells, p_dist = episode(policy, args.world, args.size, args.steps, evaluation, 5, 20)
        r_cells, r_dist = episode(rule, args.world, args.size, args.steps, evaluation, 5, 20)
        rows.append((p_cells, r_cells, p_dist, r_dist))
        print(f"{seed:4d}  {p_cells:12.1f}  {r_cells:10.1f}  {p_dist:15.1f}  {r_dist:13.1f}  {seconds:7.0f}", flush=True)
    table = np.array(rows)
    print(f"policy cells {interval(table[:, 0])}; rule cells {interval(table[:, 1])}; "
          f"policy - rule cells {interval(table[:, 0] - table[:, 1])}; "
          f"policy >= rule in {int(np.sum(table[:, 0] >= table[:, 1]))} of {len(table)} seeds")
    print(f"policy distance {interval(table[:, 2])}; rule distance {interval(table[:, 3])}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
