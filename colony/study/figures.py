"""The study's figures: Figure 4 over seeds, claims' effect sizes, variants side by side, train/test heatmap.

Drawn on matplotlib ``Figure`` objects without pyplot, so they render headless.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
from matplotlib.figure import Figure

from colony.study.config import WORLDS

__all__ = ["figure4", "effects_figure", "variants_figure", "transfer_heatmap"]

LABELS = {"rule": "rule-based", "random": "random", "neural": "neural network"}
COLOURS = {"rule": "#4c72b0", "random": "#c44e52", "neural": "#55a868"}
_VERDICT_COLOURS = {"holds": "#2a9d4b", "not significant": "#888888", "reversed": "#c0392b"}


def figure4(report: Mapping[str, Any], path: Path) -> Path:
    """Figure 4: mean distance per controller and world (bars, std over all robots) with each seed's mean as a dot."""
    distance = report["distance"]
    per_seed = report["per_seed"]
    figure = Figure(figsize=(3.3 * len(WORLDS), 3.6), layout="constrained")
    axes = figure.subplots(1, len(WORLDS), squeeze=False)[0]
    jitter = np.random.default_rng(0)
    for ax, world in zip(axes, WORLDS):
        names = list(distance[world])
        x = np.arange(len(names))
        ax.bar(x, [distance[world][c]["mean"] for c in names], yerr=[distance[world][c]["std"] for c in names],
               capsize=4, color=[COLOURS.get(c, "#999999") for c in names], alpha=0.75)
        for i, c in enumerate(names):
            means = [table[world][c]["mean"] for table in per_seed.values()]
            ax.scatter(i + jitter.uniform(-0.18, 0.18, len(means)), means, s=12, color="black", zorder=3)
        ax.set_xticks(x, [LABELS.get(c, c) for c in names], rotation=20)
        ax.set_title(f"{world.capitalize()} World ({distance[world][names[0]]['steps']} steps)")
        ax.set_ylabel("distance travelled (cells)")
    figure.suptitle(f"Mean distance over {len(per_seed)} seeds (bars: all robots, dots: each seed's mean)",
                    fontsize=9)
    figure.savefig(path, dpi=110)
    return path


def _claim_axis(ax, findings: Sequence[Mapping[str, Any]], offset: float = 0.0, colour: str | None = None,
                label: str | None = None, height: float = 0.0) -> None:
    for i, f in enumerate(findings):
        e = f["effect"]
        lo, hi = e["ci"]
        c = colour or _VERDICT_COLOURS[f["verdict"]]
        y = i + offset
        ax.plot([lo, hi], [y, y], color=c, lw=2)
        ax.plot([e["value"]], [y], "o", color=c, label=label if i == 0 else None)


def effects_figure(findings: Sequence[Mapping[str, Any]], path: Path, *, title: str = "") -> Path:
    """Every claim's effect size with its interval, one panel per claim, coloured by verdict."""
    n = len(findings)
    figure = Figure(figsize=(7.5, 0.55 * n + 1.0), layout="constrained")
    axes = figure.subplots(n, 1, squeeze=False)[:, 0]
    for ax, f in zip(axes, findings):
        e = f["effect"]
        lo, hi = e["ci"]
        colour = _VERDICT_COLOURS[f["verdict"]]
        ax.plot([lo, hi], [0, 0], color=colour, lw=3)
        ax.plot([e["value"]], [0], "o", color=colour)
        ax.axvline(e["null"], color="black", lw=0.8, ls=":")
        ax.set_yticks([])
        ax.set_ylabel(f["key"], rotation=0, ha="right", va="center", fontsize=7)
        ax.tick_params(axis="x", labelsize=7)
        ax.set_title(f"{f['claim']}: {f['verdict']} ({e['name']})", fontsize=7, loc="left")
    if title:
        figure.suptitle(title, fontsize=9)
    figure.savefig(path, dpi=110)
    return path


def variants_figure(reports: Mapping[str, Mapping[str, Any]], path: Path) -> Path:
    """Variants side by side: each claim's effect and interval per variant (colour), verdict as marker."""
    variants = list(reports)
    keys = [f["key"] for f in next(iter(reports.values()))["findings"]]
    palette = ["#4c72b0", "#dd8452", "#55a868", "#c44e52", "#8172b3", "#937860", "#da8bc3", "#8c8c8c"]
    markers = {"holds": "o", "not significant": "s", "reversed": "X"}
    figure = Figure(figsize=(8, 0.75 * len(keys) + 1.4), layout="constrained")
    axes = figure.subplots(len(keys), 1, squeeze=False)[:, 0]
    for ax, key in zip(axes, keys):
        for v, name in enumerate(variants):
            f = next((g for g in reports[name]["findings"] if g["key"] == key), None)
            if f is None:
                continue
            y = -v
            lo, hi = f["effect"]["ci"]
            colour = palette[v % len(palette)]
            ax.plot([lo, hi], [y, y], color=colour, lw=2)
            ax.plot([f["effect"]["value"]], [y], markers[f["verdict"]], color=colour,
                    label=name if key == keys[0] else None)
            ax.axvline(f["effect"]["null"], color="black", lw=0.8, ls=":")
        ax.set_yticks([])
        ax.set_ylabel(key, rotation=0, ha="right", va="center", fontsize=7)
        ax.tick_params(axis="x", labelsize=7)
    axes[0].legend(fontsize=7, ncol=min(4, len(variants)), loc="lower left", bbox_to_anchor=(0, 1.02))
    figure.suptitle("Effect size and interval per claim and variant (o holds, s not significant, X reversed)",
                    fontsize=8)
    figure.savefig(path, dpi=110)
    return path


def transfer_heatmap(matrix: np.ndarray, rows: Sequence[str], cols: Sequence[str], path: Path, *,
                     title: str, label: str, annotations: Sequence[Sequence[str]] | None = None) -> Path:
    """A train-world x test-world heatmap (e.g. neural / rule distance), each cell annotated."""
    figure = Figure(figsize=(5.2, 4.2), layout="constrained")
    ax = figure.subplots()
    image = ax.imshow(matrix, cmap="viridis", vmin=0.0, vmax=max(1.0, float(np.nanmax(matrix))))
    ax.set_xticks(range(len(cols)), [c.capitalize() for c in cols])
    ax.set_yticks(range(len(rows)), [r.capitalize() for r in rows])
    ax.set_xlabel("test world (unseen layouts)")
    ax.set_ylabel("training world")
    for i in range(len(rows)):
        for j in range(len(cols)):
            text = annotations[i][j] if annotations is not None else f"{matrix[i, j]:.2f}"
            ax.text(j, i, text, ha="center", va="center", color="white", fontsize=8)
    figure.colorbar(image, ax=ax, label=label)
    ax.set_title(title, fontsize=9)
    figure.savefig(path, dpi=110)
    return path
