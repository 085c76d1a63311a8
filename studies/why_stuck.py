"""Why one paper's network gets stuck and another does not: what separates them across seeds.

Reads the finished tasks of ``colony study studies/why_stuck.toml`` (the paper's settings,
40 seeds): per seed, the Maze robots of the paper's network that end stuck, and what might
explain it:

* the training set: the corner escapes among its examples (Rule 2 firing; the paper's 50
  steps always give 500 examples);
* the training error: eq. 5 on the training set at the end, and the action error on rule
  states of a held-out layout (``held_out_action_error``);
* the network's response near walls, probed on a fixed set of rule-controller states in
  unseen mazes (the same for every network): on the states where Rule 2 fires (a corner or a
  dead end) the network's forward speed (half the wheel sum, cells/s: driving on into the wall
  if high), its turning speed (half the absolute wheel difference) and whether it turns the
  rule's way (the sign of the wheel difference); on the states nearest a wall (shortest reading
  under 1 cell), its forward speed; and its eq. 5 error on the Rule-2 states.

For each feature: Spearman's correlation with the stuck robots' count (two-sided p), and the
networks that never get stuck against those that do by the Mann-Whitney U test (two-sided p,
with the AUC: the chance a never-stuck network's value exceeds a stuck one's), Holm-adjusted
over the features. Run from the repository root::

    python studies/why_stuck.py [--results results/studies/why_stuck] [--variant paper]

Writes the figures to ``RESULTS/analysis.json`` as well (docs/study.md's section reads it).
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

PROBE_SEEDS = tuple(range(5001, 5006))
"""Seeds of the unseen mazes the near-wall probe states are recorded in (no study draws them)."""
PROBE_STEPS = 1000
NEAR_WALL_CELLS = 1.0
"""A state is near a wall when its shortest reading is below this, cells."""

FEATURES = {
    "corner_escapes": "corner escapes recorded (Rule 2)",
    "final_error": "training error (eq. 5) at the end",
    "held_out_action_error": "action error on held-out rule states",
    "corner_forward": "forward speed where Rule 2 fires, cells/s",
    "corner_turn": "turning speed where Rule 2 fires, cells/s",
    "corner_agrees": "fraction of Rule-2 states turned the rule's way",
    "corner_error": "eq. 5 error on the Rule-2 states",
    "wall_forward": "forward speed nearest walls, cells/s",
}


def probe_states() -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(N, 7) readings and (N, 2) wheel speeds of the rule controller in the probe mazes, and (N,) Rule 2 fired."""
    from colony.control.controllers import RuleController
    from colony.sim.robot import RobotSpec
    from colony.sim.swarm import Swarm, random_poses
    from colony.sim.worldgen import make_world

    rule, spec = RuleController(), RobotSpec()
    readings, wheels = [], []
    for seed in PROBE_SEEDS:
        world_seq, pose_seq = np.random.SeedSequence(seed).spawn(2)
        world = make_world("maze", 40, seed=np.random.default_rng(world_seq))
        swarm = Swarm(world, random_poses(world, 10, np.random.default_rng(pose_seq)), spec)
        for _ in range(PROBE_STEPS):
            r = swarm.sense()
            w = rule.act(r)
            readings.append(np.array(r, np.float64))
            wheels.append(np.array(w, np.float64))
            swarm.step(w)
    obs, act = np.concatenate(readings), np.concatenate(wheels)
    return obs, act, obs.sum(axis=1) < rule.threshold


def network(info: dict[str, Any]) -> Any:
    """The paper's network a task trained, from its chromosome."""
    from colony.control.mlp import MLPController
    from colony.sim.robot import RobotSpec

    spec = RobotSpec()
    return MLPController.from_chromosome(np.asarray(info["chromosome"]), n_inputs=spec.num_sensors,
                                         n_hidden=info["n_hidden"], n_outputs=2, bias=info["bias"],
                                         input_scale=1.0 / spec.max_range, output_scale=spec.max_wheel_speed)


def response(net: Any, obs: np.ndarray, act: np.ndarray, corner: np.ndarray) -> dict[str, float]:
    """The near-wall features of one network on the probe states."""
    from colony.sim.robot import RobotSpec

    limit = RobotSpec().max_wheel_speed
    out = np.clip(np.asarray(net.act(obs), np.float64), -limit, limit)
    forward, turn = out.sum(axis=1) / 2, (out[:, 0] - out[:, 1]) / 2
    rule_turn = (act[:, 0] - act[:, 1]) / 2
    wall = obs.min(axis=1) < NEAR_WALL_CELLS
    return {
        "corner_forward": float(forward[corner].mean()),
        "corner_turn": float(np.abs(turn[corner]).mean()),
        "corner_agrees": float(np.mean(np.sign(turn[corner]) == np.sign(rule_turn[corner]))),
        "corner_error": float(np.mean(((out[corner] - act[corner]) / limit) ** 2)),
        "wall_forward": float(forward[wall].mean()),
    }


def load(results: Path, variant: str) -> list[dict[str, Any]]:
    """Every finished task of the variant, in seed order."""
    tasks = sorted((results / "tasks" / variant).glob("*.json")) or sorted(
        (results / "variants" / variant / "tasks").glob("*.json"))
    return sorted((json.loads(p.read_text()) for p in tasks), key=lambda t: t["seed"])


def holm(p: list[float]) -> list[float]:
    """Holm-adjusted p-values, in the given order."""
    order = np.argsort(p)
    adjusted, running = np.empty(len(p)), 0.0
    for rank, i in enumerate(order):
        running = max(running, min(1.0, (len(p) - rank) * p[i]))
        adjusted[i] = running
    return adjusted.tolist()


def analyse(tasks: list[dict[str, Any]]) -> dict[str, Any]:
    """Per-seed rows and, per feature, Spearman's rho with the stuck count and the never-stuck / stuck contrast."""
    from scipy import stats

    obs, act, corner = probe_states()
    rows = []
    for task in tasks:
        info = task["training"]["neural"]
        stuck = np.asarray(task["worlds"]["maze"]["controllers"]["neural"]["stuck"], bool)
        row = {"seed": int(task["seed"]), "stuck": int(stuck.sum()), "robots": int(stuck.size),
               "examples": task["recording"]["examples"], "corner_escapes": task["recording"]["corner_escapes"],
               "final_error": info["final_error"], "held_out_action_error": info["held_out_action_error"],
               **response(network(info), obs, act, corner)}
        rows.append(row)
    stuck = np.array([r["stuck"] for r in rows])
    never = stuck == 0
    features: dict[str, Any] = {}
    for key, label in FEATURES.items():
        x = np.array([r[key] for r in rows], np.float64)
        rho, p_rho = stats.spearmanr(x, stuck) if np.ptp(x) > 0 else (float("nan"), 1.0)
        if never.any() and (~never).any() and np.ptp(x) > 0:
            u = stats.mannwhitneyu(x[never], x[~never], alternative="two-sided")
            auc, p_u = float(u.statistic / (never.sum() * (~never).sum())), float(u.pvalue)
        else:
            auc, p_u = float("nan"), 1.0
        features[key] = {"label": label, "rho": float(rho), "p_rho": float(p_rho), "auc": auc, "p_u": p_u,
                         "never_median": float(np.median(x[never])) if never.any() else float("nan"),
                         "stuck_median": float(np.median(x[~never])) if (~never).any() else float("nan")}
    for name in ("p_rho", "p_u"):
        for key, adjusted in zip(features, holm([f[name] for f in features.values()])):
            features[key][name + "_holm"] = adjusted
    strongest = min(features, key=lambda k: features[k]["p_u_holm"])
    ranges = {"0-9": range(0, 10), "10-29": range(10, 30), "30-39": range(30, 40)}
    by_range = {name: sum(r["stuck"] == 0 for r in rows if r["seed"] in span) for name, span in ranges.items()}
    return {"seeds": len(rows), "never_stuck": int(never.sum()), "stuck_robots": int(stuck.sum()),
            "robots": int(sum(r["robots"] for r in rows)), "probe_states": int(len(obs)),
            "probe_corner_states": int(corner.sum()), "features": features, "strongest": strongest,
            "separates": [k for k, f in features.items() if f["p_u_holm"] < 0.05], "never_stuck_by_range": by_range,
            "rows": rows}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--results", default=str(ROOT / "results" / "studies" / "why_stuck"),
                        help="the study's --out folder")
    parser.add_argument("--variant", default="paper", help="the variant read (default: paper)")
    args = parser.parse_args(argv)
    results = Path(args.results)
    tasks = load(results, args.variant)
    if len(tasks) < 3:
        print(f"{results}: {len(tasks)} finished tasks of variant {args.variant!r}; run colony study "
              "studies/why_stuck.toml first", file=sys.stderr)
        return 2
    out = analyse(tasks)
    print(f"the paper's network over {out['seeds']} seeds: {out['never_stuck']} never stuck in Maze, "
          f"{out['stuck_robots']} of {out['robots']} robots end stuck; probe: {out['probe_corner_states']} Rule-2 "
          f"states of {out['probe_states']}")
    print(f"{'feature':<46} {'never':>9} {'stuck':>9} {'rho':>6} {'p':>7} {'AUC':>5} {'p (U)':>7} {'Holm':>7}")
    for f in out["features"].values():
        print(f"{f['label']:<46} {f['never_median']:>9.4g} {f['stuck_median']:>9.4g} {f['rho']:>6.2f} "
              f"{f['p_rho']:>7.3f} {f['auc']:>5.2f} {f['p_u']:>7.3f} {f['p_u_holm']:>7.3f}")
    told = ", ".join(out["features"][k]["label"] for k in out["separates"]) or "none at Holm-adjusted p < 0.05"
    print(f"separating never-stuck from stuck networks: {told}")
    (results / "analysis.json").write_text(json.dumps(out, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
