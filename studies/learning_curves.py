"""Learning curves of a study run with ``curve_points``: each learner's measure against the agent-steps it used.

Reads ``OUT/study.json`` of ``colony study studies/budget_matched.toml --out OUT``: per variant,
seed and learner the ``curve`` in its training facts (:mod:`colony.study.curves`: agent-steps,
then distance, cells visited and fraction of steps stuck in held-out Maze layouts). Draws one
row per variant, one panel per measure, each learner's median over seeds with the range
(shaded) on a log axis of agent-steps, and prints the medians at the last checkpoint. Run from
the repository root::

    python studies/learning_curves.py [--out results/studies/budget_matched] [--figure docs/study/budget_matched_curves.png]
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

MEASURES = {1: "distance (cells)", 2: "cells visited", 3: "fraction of steps stuck"}
UNITS = {"neural": "demonstration agent-steps", "evolved": "env agent-steps", "ppo": "env agent-steps"}


def curves(study: dict[str, Any]) -> dict[str, dict[str, np.ndarray]]:
    """variant -> learner -> (seeds, points, 4) array of its curves (learners whose seeds all have one)."""
    out: dict[str, dict[str, np.ndarray]] = {}
    for variant, report in study["variants"].items():
        training = report["training"]
        learners = {name for seed in training.values() for name, info in seed.items() if "curve" in info}
        for name in sorted(learners):
            rows = [seed[name]["curve"] for seed in training.values() if "curve" in seed.get(name, {})]
            if len(rows) == len(training) and len({len(r) for r in rows}) == 1:
                out.setdefault(variant, {})[name] = np.asarray(rows, np.float64)
    return out


def summary(found: dict[str, dict[str, np.ndarray]]) -> dict[str, Any]:
    """Per variant and learner: the median agent-steps, distance, cells and stuck fraction at each checkpoint."""
    return {variant: {name: {"agent_steps": np.median(c[:, :, 0], axis=0).tolist(),
                             "distance": np.median(c[:, :, 1], axis=0).tolist(),
                             "cells": np.median(c[:, :, 2], axis=0).tolist(),
                             "stuck_fraction": np.median(c[:, :, 3], axis=0).tolist(),
                             "seeds": int(c.shape[0]), "unit": UNITS.get(name, "agent-steps")}
                      for name, c in learners.items()} for variant, learners in found.items()}


def draw(found: dict[str, dict[str, np.ndarray]], path: Path) -> None:
    """One row per variant, one panel per measure; median over seeds with the range shaded."""
    from matplotlib.figure import Figure

    from colony.study.controllers import entry

    rows = len(found)
    figure = Figure(figsize=(11.0, 3.2 * rows), layout="constrained")
    axes = np.atleast_2d(figure.subplots(rows, len(MEASURES), squeeze=False))
    for r, (variant, learners) in enumerate(found.items()):
        for c, (column, label) in enumerate(MEASURES.items()):
            ax = axes[r, c]
            for name, curve in learners.items():
                steps = np.median(curve[:, :, 0], axis=0)
                values = curve[:, :, column]
                e = entry(name)
                ax.plot(steps, np.median(values, axis=0), marker="o", color=e.colour,
                        label=f"{e.label} ({UNITS.get(name, 'agent-steps')})")
                ax.fill_between(steps, values.min(axis=0), values.max(axis=0), color=e.colour, alpha=0.15)
            ax.set_xscale("log")
            ax.set_xlabel("agent-steps learned from")
            ax.set_ylabel(label)
            ax.set_title(f"{variant}: {label}", fontsize="medium")
        axes[r, 0].legend(fontsize="x-small")
    figure.savefig(path, dpi=100)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", default=str(ROOT / "results" / "studies" / "budget_matched"),
                        help="the study's --out folder")
    parser.add_argument("--figure", default=str(ROOT / "docs" / "study" / "budget_matched_curves.png"),
                        help="the figure to write")
    args = parser.parse_args(argv)
    study = json.loads((Path(args.out) / "study.json").read_text())
    found = curves(study)
    if not found:
        print(f"{args.out}: no learner has a learning curve (run the study with curve_points)", file=sys.stderr)
        return 2
    draw(found, Path(args.figure))
    for variant, learners in summary(found).items():
        for name, s in learners.items():
            print(f"{variant:<14} {name:<8} {s['agent_steps'][-1]:>10,.0f} {s['unit']:<26} distance "
                  f"{s['distance'][-1]:6.1f}  cells {s['cells'][-1]:6.1f}  stuck {s['stuck_fraction'][-1]:.3f}  "
                  f"(median of {s['seeds']} seeds)")
    (Path(args.out) / "curves.json").write_text(json.dumps(summary(found), indent=1) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
