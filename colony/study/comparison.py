"""A study of several variants: each variant's report, and one table and figure of all their findings.

The side-by-side table has one row per claim and one column per variant, each cell the
verdict, the effect size and the pass rate. When the variants differ in ``train_world``
(train in one world, test in all three on unseen layouts) it also draws the 3 x 3 heatmap of
the neural controller's distance relative to the rule controller's.
"""

from __future__ import annotations

import json
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from colony.files import write_text
from colony.sim.worldgen import WORLD_NAMES, WorldName
from colony.study.config import StudyConfig
from colony.study.figures import figure4, transfer_heatmap, variants_figure
from colony.study.report import summary_lines, variant_report, write_results, write_robots_csv
from colony.study.stats import Verdict

__all__ = ["side_by_side", "transfer_matrix", "write_study"]



def side_by_side(reports: Mapping[str, Mapping[str, Any]]) -> str:
    """A Markdown table: claims down, variants across; verdict, effect [interval], seeds passing."""
    names = list(reports)
    claims: dict[str, str] = {}
    for report in reports.values():
        for f in report["findings"]:
            claims.setdefault(f["key"], f["claim"])
    lines = ["| claim | " + " | ".join(names) + " |", "| --- |" + " --- |" * len(names)]
    for key, text in claims.items():
        cells = []
        for name in names:
            f = next((g for g in reports[name]["findings"] if g["key"] == key), None)
            if f is None:
                cells.append("-")
                continue
            lo, hi = f["effect"]["ci"]
            cells.append(f"{Verdict(f['verdict']).short} {f['effect']['value']:.3g} [{lo:.3g}, {hi:.3g}] "
                         f"{f['passes']}/{f['seeds']}")
        lines.append(f"| {text} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def transfer_matrix(
    configs: Mapping[str, StudyConfig], reports: Mapping[str, Mapping[str, Any]], *, a: str = "neural", b: str = "rule"
) -> tuple[np.ndarray, list[WorldName], list[list[str]]] | None:
    """(train world x test world) ratio of ``a``'s to ``b``'s mean distance, or None without such variants."""
    by_world = {c.train_world: name for name, c in configs.items()}
    if len(by_world) < 2 or len(by_world) != len(configs):
        return None
    rows = [w for w in WORLD_NAMES if w in by_world]
    matrix = np.full((len(rows), len(WORLD_NAMES)), np.nan)
    notes = [["" for _ in WORLD_NAMES] for _ in rows]
    for i, train in enumerate(rows):
        report = reports[by_world[train]]
        for j, test in enumerate(WORLD_NAMES):
            per_seed = [table[test] for table in report["per_seed"].values()]
            if a not in per_seed[0] or b not in per_seed[0]:
                return None
            ratios = [t[a]["mean"] / t[b]["mean"] for t in per_seed]
            matrix[i, j] = float(np.mean([t[a]["mean"] for t in per_seed]) / np.mean([t[b]["mean"] for t in per_seed]))
            stuck = report["distance"][test][a]["stuck"]
            notes[i][j] = f"{matrix[i, j]:.2f}\n[{min(ratios):.2f}-{max(ratios):.2f}]\nstuck {stuck}"
    return matrix, rows, notes


def write_study(
    configs: Mapping[str, StudyConfig], results: Mapping[str, Sequence[Mapping[str, Any]]], out: Path
) -> tuple[str, list[Path]]:
    """Write every variant's outputs and the side-by-side table and figures; returns (printed text, paths)."""
    reports = {name: variant_report(configs[name], results[name]) for name in configs}
    written: list[Path] = []
    text = []
    for name, report in reports.items():
        folder = out / "variants" / name
        folder.mkdir(parents=True, exist_ok=True)
        write_results(report, folder / "results.json")
        figure4(report, folder / "figure4_distance.png")
        text += [f"== {name}", *summary_lines(report), ""]
    table = side_by_side(reports)
    written.append(out / "study.md")
    write_text(out / "study.md", table + "\n")
    study: dict[str, Any] = {"variants": {name: {"settings": r["settings"], "departures": r["departures"],
                                 "findings": r["findings"], "distance": r["distance"]}
                          for name, r in reports.items()}}
    transfer = transfer_matrix(configs, reports)
    if transfer is not None:
        matrix, rows, notes = transfer
        study["transfer"] = {"rows": rows, "cols": list(WORLD_NAMES), "neural_over_rule": matrix.tolist()}
        written.append(transfer_heatmap(matrix, rows, WORLD_NAMES, out / "transfer_heatmap.png",
                                        title="Neural / rule mean distance (range over seeds)",
                                        label="neural / rule distance", annotations=notes))
    written.insert(0, out / "study.json")
    write_text(out / "study.json", json.dumps(study, indent=1) + "\n")
    written.append(write_robots_csv(results, out / "robots.csv"))
    written.append(variants_figure(reports, out / "variants.png"))
    return "\n".join(text) + "\n" + table, written
