"""A variant's outputs: results.json, the tidy robots.csv and the one-line-per-claim summary.

``results.json`` holds ``distance`` (world -> controller -> mean, std, steps, stuck, pooled over
every robot of every seed), ``per_seed`` (the same table per seed), ``findings`` (each claim's
statistics, see :mod:`colony.study.stats`), ``settings`` (every setting), ``departures`` (the
settings that differ from the paper's explicit ones), per-seed ``recording`` and ``training``
facts, and ``digest``, the SHA-256 of all the rest. Nothing in it depends on the backend, the
job count or the wall time, so the same seeds give the same file byte for byte. It is written
whole or not at all (aside, then renamed), as is robots.csv.
"""

from __future__ import annotations

import csv
import json
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from colony.files import atomic_output, json_digest, write_text
from colony.study.claims import CLAIMS, claims_for
from colony.sim.worldgen import WORLD_NAMES
from colony.study.config import StudyConfig, departures
from colony.study.stats import HOLDS, SeedData, evaluate_all

__all__ = ["seed_data", "distance_table", "variant_report", "write_results", "write_robots_csv", "summary_lines"]

UNITS = ("distance in cells (world units); stuck = robots that stayed within one cell of their final position "
         "for the last 100 steps")


def seed_data(result: Mapping[str, Any]) -> SeedData:
    """A task result as arrays: ``{world: {controller: {"distance", "stuck"}}}`` flattened (rep, robot)."""
    out: dict[str, Any] = {"_steps": {w: result["worlds"][w]["steps"] for w in result["worlds"]}}
    for world, row in result["worlds"].items():
        out[world] = {
            c: {"distance": np.asarray(cell["distance"], dtype=np.float64).ravel(),
                "stuck": np.asarray(cell["stuck"], dtype=bool).ravel()}
            for c, cell in row["controllers"].items()
        }
    return out


def distance_table(results: Sequence[Mapping[str, Any]]) -> dict[str, dict[str, dict[str, float]]]:
    """world -> controller -> mean, std (over every robot of every given seed), steps, stuck (robots)."""
    table: dict[str, dict[str, dict[str, float]]] = {}
    for world in WORLD_NAMES:
        controllers = results[0]["worlds"][world]["controllers"]
        table[world] = {}
        for c in controllers:
            d = np.concatenate([np.ravel(r["worlds"][world]["controllers"][c]["distance"]) for r in results])
            stuck = sum(int(np.sum(r["worlds"][world]["controllers"][c]["stuck"])) for r in results)
            table[world][c] = {"mean": float(d.mean()), "std": float(d.std()),
                               "steps": results[0]["worlds"][world]["steps"], "stuck": stuck}
    return table


def variant_report(config: StudyConfig, results: Sequence[Mapping[str, Any]]) -> dict[str, Any]:
    """Everything results.json holds for one variant, from its task results in seed order."""
    seeds = [int(r["seed"]) for r in results]
    data = [seed_data(r) for r in results]
    claims = claims_for(config.controllers)
    findings = evaluate_all(claims, data, seeds, margin=config.margin, alpha=config.alpha,
                            resamples=config.resamples)
    training = {
        str(r["seed"]): {name: {k: v for k, v in info.items() if k != "chromosome"}
                         for name, info in r["training"].items()}
        for r in results
    }
    return {
        "distance": distance_table(results),
        "per_seed": {str(r["seed"]): distance_table([r]) for r in results},
        "findings": findings,
        "settings": config.settings(),
        "departures": departures(config),
        "notes": list(config.notes),
        "recording": {str(r["seed"]): r["recording"] for r in results},
        "random_controller": {str(r["seed"]): {"mean": r["random_speed"][0], "spread": r["random_speed"][1]}
                              for r in results},
        "training": training,
        "units": UNITS,
    }


def write_results(report: Mapping[str, Any], path: Path) -> Path:
    """results.json, whole or not at all, with ``digest``: the SHA-256 of the rest (:func:`colony.files.json_digest`)."""
    write_text(path, json.dumps({**report, "digest": json_digest(report)}, indent=1) + "\n")
    return path


def write_robots_csv(results_by_variant: Mapping[str, Sequence[Mapping[str, Any]]], path: Path) -> Path:
    """The tidy per-robot table: [variant,] seed, world, controller, repetition, robot, distance, stuck."""
    with_variant = len(results_by_variant) > 1
    with atomic_output(path) as aside, aside.open("w", newline="") as handle:
        writer = csv.writer(handle)
        head = ["seed", "world", "controller", "repetition", "robot", "distance", "stuck"]
        writer.writerow((["variant"] if with_variant else []) + head)
        for variant, results in results_by_variant.items():
            for r in results:
                for world, row in r["worlds"].items():
                    for c, cell in row["controllers"].items():
                        for rep, (dists, stucks) in enumerate(zip(cell["distance"], cell["stuck"])):
                            for robot, (d, s) in enumerate(zip(dists, stucks)):
                                line = [r["seed"], world, c, rep, robot, repr(float(d)), int(bool(s))]
                                writer.writerow(([variant] if with_variant else []) + line)
    return path


def _fmt(x: float) -> str:
    return "nan" if not np.isfinite(x) else f"{x:.3g}"


def finding_line(f: Mapping[str, Any]) -> str:
    """One claim: verdict, claim, effect [interval], p, pass rate."""
    e = f["effect"]
    lo, hi = e["ci"]
    return (f"{f['verdict']:<15} {f['claim']:<62} effect {_fmt(e['value'])} [{_fmt(lo)}, {_fmt(hi)}]  "
            f"p={f['p_value']:.3g}  holds on {f['passes']}/{f['seeds']} seeds")


def summary_lines(report: Mapping[str, Any]) -> list[str]:
    """The printed summary: one line per claim, the overall verdict, and departures from the paper."""
    findings = report["findings"]
    seeds = report["settings"]["seeds"]
    conf = int(round(100 * (1 - report["settings"]["alpha"])))
    lines = [f"Findings over {len(seeds)} seeds (effect [{conf}% bootstrap interval over seeds], paired "
             f"sign-flip test p, seeds on which the claim holds):"]
    lines += ["  " + finding_line(f) for f in findings]
    paper_keys = {c.key for c in CLAIMS}
    claims = [f for f in findings if f["key"] in paper_keys]  # comparisons of other learners are not the paper's
    held = sum(f["verdict"] == HOLDS for f in claims)
    if held == len(claims):
        lines.append(f"All {len(claims)} claims of the paper checked here hold significantly over these seeds.")
    else:
        other = [f["verdict"] for f in claims if f["verdict"] != HOLDS]
        counts = ", ".join(f"{other.count(v)} {v}" for v in dict.fromkeys(other))
        lines.append(f"{held} of {len(claims)} claims of the paper hold significantly; {counts}.")
    if len(claims) < len(findings):
        lines.append(f"The other {len(findings) - len(claims)} lines compare further learned controllers; "
                     "they are not claims of the paper.")
    if report["departures"]:
        lines.append("Settings that depart from the paper's stated ones: " + "; ".join(report["departures"]))
    else:
        lines.append("Every setting the paper states is the paper's.")
    for note in report["notes"]:
        lines.append(f"Warning: {note}")
    return lines
