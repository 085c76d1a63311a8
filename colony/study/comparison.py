"""A study of several variants: each variant's report, one table and figure of all their findings, and variant contrasts.

The side-by-side table has one row per claim and one column per variant, each cell the
verdict, the effect size with its interval, the p-value and the pass rate. The contrasts
test, for every claim and every variant against the baseline (the first variant unless
named), whether the claim's effect differs between them on their shared seeds, paired by
seed (:func:`contrasts`), so that "noise lowers it" rests on a test. When the variants differ
in ``train_world`` (train in one world, test in all three on unseen layouts) it also draws the
3 x 3 heatmap of the neural controller's distance relative to the rule controller's.
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from colony.files import write_text
from colony.sim.worldgen import WORLD_NAMES, WorldName
from colony.study.config import StudyConfig
from colony.study.figures import figure4, transfer_heatmap, variants_figure
from colony.study.claims import Kind
from colony.study.finding import Finding
from colony.study.kinds import KINDS, Scale
from colony.study.report import format_p, summary_lines, variant_report, write_results, write_robots_csv
from colony.study.inference import Inversion, holm_levels, invert
from colony.study.stats import holm

__all__ = ["side_by_side", "transfer_matrix", "contrasts", "contrast_table", "write_study"]


def side_by_side(reports: Mapping[str, Mapping[str, Any]]) -> str:
    """A Markdown table: claims down, variants across; verdict, effect [interval], seeds passing."""
    names = list(reports)
    claims: dict[str, str] = {}
    for report in reports.values():
        for f in report["findings"]:
            claims.setdefault(f.key, f.claim)
    lines = ["| claim | " + " | ".join(names) + " |", "| --- |" + " --- |" * len(names)]
    for key, text in claims.items():
        cells = []
        for name in names:
            f = next((g for g in reports[name]["findings"] if g.key == key), None)
            if f is None:
                cells.append("-")
                continue
            lo, hi = f.effect.ci
            cells.append(f"{f.verdict.short} {f.effect.value:.3g} [{lo:.3g}, {hi:.3g}] "
                         f"{format_p(f.p_value, f.p_floor)} {f.passes}/{f.seeds}")
        lines.append(f"| {text} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def _contrast_values(kind: Kind, base: Mapping[int, tuple[float, float]], other: Mapping[int, tuple[float, float]],
                     seeds: Sequence[int]) -> np.ndarray | None:
    """Per shared seed, the variant's per-seed effect against the baseline's: log ratio of ratios, or difference of differences."""
    a0 = np.array([base[s][0] for s in seeds])
    b0 = np.array([base[s][1] for s in seeds])
    a1 = np.array([other[s][0] for s in seeds])
    b1 = np.array([other[s][1] for s in seeds])
    if KINDS[kind].scale is Scale.RATIO:
        if min(a0.min(), b0.min(), a1.min(), b1.min()) <= 0:
            return None  # a ratio of 0 has no logarithm: no contrast
        return np.log(a1 / b1) - np.log(a0 / b0)
    return (a1 - b1) - (a0 - b0)


def contrasts(reports: Mapping[str, Mapping[str, Any]], *, baseline: str | None = None, alpha: float = 0.05,
              resamples: int = 9999, adjust: bool = True) -> list[dict[str, Any]]:
    """Every claim's effect in each variant against ``baseline`` (default: the first), paired by shared seed.

    For a ratio claim the per-seed contrast is ``log(a1 / b1) - log(a0 / b0)``; the effect is
    its mean exponentiated, the factor by which the variant multiplies the baseline's per-seed
    ratio (geometric mean over seeds), with the sign-flip test's interval (the test inverted at
    the level its Holm step applied, so it excludes "no change" exactly when p < alpha). For a difference or a
    fraction it is ``(a1 - b1) - (a0 - b0)``, the change in the effect. Each is tested
    two-sided by flipping the signs of whole seeds; the p-values of one claim's contrasts (one
    per variant) are Holm-adjusted together unless ``adjust`` is off: each claim asks whether
    any variant changes it. A contrast that is zero on every seed (the variant leaves the
    claim's per-seed effect as it was, as for a controller it does not touch) is no test:
    ``identical``, direction ``same``, left out of the adjustment. Claims that compare the same per-seed numbers (as far as /
    farther than) are tested once. ``direction`` is ``higher``, ``lower``, ``n.s.`` or ``same``.
    """
    names = list(reports)
    if not names:
        return []
    baseline = names[0] if baseline is None else baseline
    if baseline not in reports:
        from colony.errors import ConfigError

        raise ConfigError(f"--baseline {baseline!r} is not a variant of this study; variants are {', '.join(names)}")
    base: dict[str, Finding] = {f.key: f for f in reports[baseline]["findings"]}
    out: list[dict[str, Any]] = []
    inversions: list[tuple[Inversion, bool]] = []
    for name in names:
        if name == baseline:
            continue
        seen: set[tuple] = set()
        for f in reports[name]["findings"]:
            g = base.get(f.key)
            if g is None:
                continue
            kind = f.kind
            ratio = KINDS[kind].scale is Scale.RATIO
            b0 = {s.seed: (s.a, s.b) for s in g.per_seed}
            b1 = {s.seed: (s.a, s.b) for s in f.per_seed}
            seeds = sorted(set(b0) & set(b1))
            identity = (ratio, tuple(b0[s] for s in seeds), tuple(b1[s] for s in seeds))
            if len(seeds) < 2 or identity in seen:
                continue
            seen.add(identity)
            values = _contrast_values(kind, b0, b1, seeds)
            if values is None:
                continue
            inversion = invert(values, None, ratio=False, resamples=resamples, seed=len(out))
            assert inversion is not None  # two or more seeds
            tested = inversion.p_two_sided(0.0)
            effect = math.exp(values.mean()) if ratio else float(values.mean())
            inversions.append((inversion, ratio))
            out.append({"key": f.key, "claim": f.claim, "baseline": baseline, "variant": name,
                        "identical": not np.any(values),
                        "effect": {"name": ("variant / baseline per-seed ratio (geometric mean)" if ratio
                                            else "variant - baseline per-seed effect"),
                                   "value": effect, "ci": [], "null": 1.0 if ratio else 0.0},
                        "seeds": len(seeds), "p_raw": tested.value, "p_value": tested.value,
                        "p_floor": tested.floor, "adjustment": "none", "level": alpha})
    if adjust:
        for key in dict.fromkeys(c["key"] for c in out):  # one family per claim: its variants' contrasts
            family = [c for c in out if c["key"] == key and not c["identical"]]
            ps: list[float | None] = [c["p_raw"] for c in family]
            for c, p, level in zip(family, holm(ps), holm_levels(ps, alpha)):
                c["p_value"] = p
                c["level"] = level
                c["adjustment"] = f"holm over {len(family)} contrasts of this claim"
    for c, (inversion, ratio) in zip(out, inversions):  # the test inverted at the level that applied
        lo, hi = inversion.two_sided(c["level"])
        c["effect"]["ci"] = [math.exp(lo), math.exp(hi)] if ratio else [lo, hi]
        c["effect"]["confidence"] = 1.0 - c["level"]
    for c in out:
        lo, hi = c["effect"]["ci"]
        null = c["effect"]["null"]
        significant = c["p_value"] < alpha and not c["identical"]
        c["direction"] = ("same" if c["identical"] else "higher" if significant and lo > null
                          else "lower" if significant and hi < null else "n.s.")
    return out


def contrast_table(found: Sequence[Mapping[str, Any]]) -> str:
    """A Markdown table of contrasts: claims down, variants (against the baseline) across; effect [interval] p.

    Claims that no variant changes (every contrast ``same runs``) are left out.
    """
    found = [c for c in found if not all(x["identical"] for x in found if x["key"] == c["key"])]
    if not found:
        return ""
    variants = list(dict.fromkeys(c["variant"] for c in found))
    claims = dict.fromkeys(c["claim"] for c in found)
    lines = [f"| claim: variant against {found[0]['baseline']} | " + " | ".join(variants) + " |",
             "| --- |" + " --- |" * len(variants)]
    for text in claims:
        cells = []
        for v in variants:
            c = next((x for x in found if x["claim"] == text and x["variant"] == v), None)
            if c is None:
                cells.append("-")
                continue
            lo, hi = c["effect"]["ci"]
            if c["identical"]:
                cells.append("same runs")
                continue
            mark = "x" if c["effect"]["null"] == 1.0 else "+" if c["effect"]["value"] >= 0 else ""
            cells.append(f"{c['direction']} {mark}{c['effect']['value']:.3g} [{lo:.3g}, {hi:.3g}] {format_p(c['p_value'], c['p_floor'])}")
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
    configs: Mapping[str, StudyConfig], results: Mapping[str, Sequence[Mapping[str, Any]]], out: Path, *,
    baseline: str | None = None,
) -> tuple[str, list[Path]]:
    """Write every variant's outputs, the side-by-side table, the contrasts and the figures; returns (printed text, paths)."""
    reports = {name: variant_report(configs[name], results[name]) for name in configs}
    written: list[Path] = []
    text = []
    for name, report in reports.items():
        folder = out / "variants" / name
        folder.mkdir(parents=True, exist_ok=True)
        write_results(report, folder / "results.json")
        figure4(report, folder / "figure4_distance.png")
        text += [f"== {name}", *summary_lines(report), ""]
    first = configs[next(iter(configs))]
    found = contrasts(reports, baseline=baseline, alpha=first.alpha, resamples=first.resamples, adjust=first.adjust)
    table = side_by_side(reports)
    versus = contrast_table(found)
    written.append(out / "study.md")
    write_text(out / "study.md", table + "\n" + (f"\n{versus}\n" if versus else ""))
    study: dict[str, Any] = {"variants": {name: {"settings": r["settings"], "departures": r["departures"],
                                                 "choices": r["choices"],
                                                 "findings": [f.to_json() for f in r["findings"]],
                                                 "distance": r["distance"], "behaviour": r["behaviour"],
                                                 "training": r["training"]}
                                          for name, r in reports.items()},
                             "contrasts": found}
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
    return "\n".join(text) + "\n" + table + (f"\n\n{versus}" if versus else ""), written
