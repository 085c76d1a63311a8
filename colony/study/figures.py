"""The study's figures: Figure 4 over seeds, claims' effect sizes, variants side by side, train/test heatmap.

Drawn on matplotlib ``Figure`` objects without pyplot, so they render headless.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
from matplotlib.figure import Figure
from matplotlib.ticker import ScalarFormatter

from colony.files import atomic_output
from colony.sim.worldgen import WORLD_NAMES
from colony.study.controllers import entry
from colony.study.finding import Finding
from colony.study.kinds import KINDS, Unit

__all__ = ["figure4", "effects_figure", "variants_figure", "transfer_heatmap"]



def figure4(report: Mapping[str, Any], path: Path) -> Path:
    """Figure 4 and coverage: mean distance (top) and cells visited (bottom) per controller and world.

    Bars are pooled over all robots (distance with its standard deviation), dots each seed's mean.
    """
    distance = report["distance"]
    per_seed = report["per_seed"]
    files = report.get("settings", {}).get("controller_files", {})
    entries = {c: entry(c, files) for table in distance.values() for c in table}
    behaviour = report.get("behaviour")
    rows = 2 if behaviour is not None else 1
    figure = Figure(figsize=(3.3 * len(WORLD_NAMES), 3.4 * rows + 0.3))
    figure.subplots_adjust(left=0.07, right=0.99, bottom=0.12 if rows == 2 else 0.2, top=0.9, wspace=0.3,
                           hspace=0.55)
    axes = figure.subplots(rows, len(WORLD_NAMES), squeeze=False)
    jitter = np.random.default_rng(0)
    for ax, world in zip(axes[0], WORLD_NAMES):
        names = list(distance[world])
        x = np.arange(len(names))
        ax.bar(x, [distance[world][c]["mean"] for c in names], yerr=[distance[world][c]["std"] for c in names],
               capsize=4, color=[entries[c].colour for c in names], alpha=0.75)
        for i, c in enumerate(names):
            means = [table[world][c]["mean"] for table in per_seed.values()]
            ax.scatter(i + jitter.uniform(-0.18, 0.18, len(means)), means, s=12, color="black", zorder=3)
        ax.set_xticks(x, [entries[c].label for c in names], rotation=20)
        ax.set_title(f"{world.capitalize()} World ({distance[world][names[0]]['steps']} steps)")
        ax.set_ylabel("distance travelled (cells)")
    if behaviour is not None:
        seeds_behaviour = report.get("per_seed_behaviour", {})
        for ax, world in zip(axes[1], WORLD_NAMES):
            names = list(behaviour[world])
            x = np.arange(len(names))
            ax.bar(x, [behaviour[world][c]["cells"] for c in names], color=[entries[c].colour for c in names],
                   alpha=0.75)
            for i, c in enumerate(names):
                means = [table[world][c]["cells"] for table in seeds_behaviour.values()]
                ax.scatter(i + jitter.uniform(-0.18, 0.18, len(means)), means, s=12, color="black", zorder=3)
            ax.set_xticks(x, [entries[c].label for c in names], rotation=20)
            ax.set_ylabel("cells visited per robot")
    figure.suptitle(f"Mean distance{' and cells visited' if behaviour is not None else ''} over {len(per_seed)} "
                    "seeds (bars: all robots, dots: each seed's mean)", fontsize=9)
    with atomic_output(path) as aside:  # whole or not at all
        figure.savefig(aside, dpi=110)
    return path


def _grouped(keys: Sequence[str], first: Mapping[str, Finding]) -> list[tuple[str, list[str], bool]]:
    """Claims in panels by the unit of their effect (ratios on a log axis, stuck fractions, distances)."""
    groups = []
    for unit in Unit:
        chosen = [k for k in keys if KINDS[first[k].kind].unit is unit]
        if chosen:
            groups.append((unit.value, chosen, unit is Unit.RATIO))
    return groups


def _draw(findings_by_variant: Mapping[str, Sequence[Finding]], path: Path, title: str,
          *, colour_by_verdict: bool) -> Path:
    variants = list(findings_by_variant)
    tables = {v: {f.key: f for f in fs} for v, fs in findings_by_variant.items()}
    first = tables[variants[0]]
    keys = list(first)
    groups = _grouped(keys, first)
    heights = [len(k) * max(1, len(variants)) * 0.22 + 0.6 for _, k, _ in groups]
    figure = Figure(figsize=(9, sum(heights) + 0.8))
    axes = figure.subplots(len(groups), 1, squeeze=False, gridspec_kw={"height_ratios": heights})[:, 0]
    figure.subplots_adjust(left=0.42, right=0.97, top=1 - 0.45 / (sum(heights) + 0.8), bottom=0.06, hspace=0.5)
    palette = ["#4c72b0", "#dd8452", "#55a868", "#c44e52", "#8172b3", "#937860", "#da8bc3", "#8c8c8c"]
    for ax, (unit, chosen, log) in zip(axes, groups):
        ticks = []
        for i, key in enumerate(chosen):
            for v, name in enumerate(variants):
                f = tables[name].get(key)
                if f is None:
                    continue
                y = -(i * (len(variants) + 1) + v)
                lo, hi = f.effect.ci
                colour = f.verdict.colour if colour_by_verdict else palette[v % len(palette)]
                ax.plot([lo, hi], [y, y], color=colour, lw=2.5)
                ax.plot([f.effect.value], [y], f.verdict.marker, color=colour,
                        label=name if (i == 0 and not colour_by_verdict) else None)
            ticks.append((-(i * (len(variants) + 1) + (len(variants) - 1) / 2), first[key].claim))
        ax.axvline(1.0 if log else 0.0, color="black", lw=0.8, ls=":")
        if log:
            ax.set_xscale("log")
            ax.xaxis.set_major_formatter(ScalarFormatter())
            ax.xaxis.set_minor_formatter(ScalarFormatter())
        ax.set_yticks([t for t, _ in ticks], [label for _, label in ticks], fontsize=7)
        ax.tick_params(axis="x", labelsize=7)
        ax.set_xlabel(unit, fontsize=7)
    if not colour_by_verdict and len(variants) > 1:
        axes[0].legend(fontsize=7, loc="best", framealpha=0.8)
    figure.suptitle(title, fontsize=9)
    with atomic_output(path) as aside:  # whole or not at all
        figure.savefig(aside, dpi=100)
    return path


def effects_figure(findings: Sequence[Finding], path: Path, *, title: str = "") -> Path:
    """Every claim's effect size with its interval, coloured by verdict (green holds, grey n.s., red reversed)."""
    return _draw({"": findings}, path, title or "Effect size and 95% interval per claim", colour_by_verdict=True)


def variants_figure(reports: Mapping[str, Mapping[str, Any]], path: Path) -> Path:
    """Variants side by side: each claim's effect and interval per variant (colour), verdict as marker."""
    return _draw({name: r["findings"] for name, r in reports.items()}, path,
                 "Effect size and interval per claim and variant (o holds, s not significant, X reversed)",
                 colour_by_verdict=False)


def transfer_heatmap(matrix: np.ndarray, rows: Sequence[str], cols: Sequence[str], path: Path, *,
                     title: str, label: str, annotations: Sequence[Sequence[str]] | None = None) -> Path:
    """A train-world x test-world heatmap (e.g. neural / rule distance), each cell annotated."""
    figure = Figure(figsize=(5.6, 4.4))
    figure.subplots_adjust(left=0.18, right=0.95, bottom=0.13, top=0.9)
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
    with atomic_output(path) as aside:  # whole or not at all
        figure.savefig(aside, dpi=110)
    return path
