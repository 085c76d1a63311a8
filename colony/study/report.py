"""A variant's outputs: results.json, the tidy robots.csv and the one-line-per-claim summary.

``results.json`` holds ``distance`` (world -> controller -> mean, std, steps, stuck, pooled over
every robot of every seed), ``behaviour`` (world -> controller -> cells visited, displacement,
fraction of steps stuck, turning, robots ever stuck and their median first step stuck, pooled),
``per_seed`` and ``per_seed_behaviour`` (the two tables per seed), ``findings`` (each claim's statistics, see
:mod:`colony.study.stats`, with a ``power`` estimate, :mod:`colony.study.power`, for claims not
significant or for all with ``power``), ``adjustment`` (how p-values were adjusted),
``settings`` (every setting), ``departures`` (the settings that differ from the paper's
explicit ones), ``choices`` (how the paper was read where it is ambiguous or silent), and
per-seed ``recording`` and ``training`` facts, and ``digest``, the SHA-256 of all the rest.
Nothing in it depends on the backend, the job count or the wall time, so the same seeds give
the same file byte for byte. It is written whole or not at all (aside, then renamed), as is robots.csv.
"""

from __future__ import annotations

import csv
import dataclasses
import json
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from colony.files import atomic_output, json_digest, write_text
from colony.study import power
from colony.study.claims import (CLAIMS, PAPER_FAMILY, SUBSTANTIVE, Claim, Kind, absent_from_paper_family, claims_for,
                                 families)
from colony.sim.worldgen import WORLD_NAMES
from colony.study.config import MarginBasis, StudyConfig
from colony.study.finding import Finding
from colony.study.paper_settings import choices, departures
from colony.study.replicate import MEASURES
from colony.study.stats import BELOW, HOLDS, NOT_SIGNIFICANT, REFUTED, SeedData, evaluate_all

__all__ = ["seed_data", "distance_table", "behaviour_table", "variant_report", "write_results", "write_robots_csv",
           "summary_lines", "finding_line", "format_p", "CSV_COLUMNS", "equivalence_margins"]

def units(window: int = 100) -> str:
    """results.json's ``units``: what each measure is, with the stuck window that applied."""
    return ("distance and displacement in cells (world units); cells = distinct grid cells visited; stuck = robots "
            f"that stayed within one cell of their final position for the last {window} steps; a robot is stuck at a "
            f"step when it had not left a cell of its pose there for the {window} steps before; turning in radians "
            "per step")


UNITS = units()

CSV_COLUMNS = ("seed", "world", "controller", "repetition", "robot", *MEASURES)
"""robots.csv's columns (after ``variant`` in a study of several variants)."""

_INTEGER = {"stuck": int, "cells": int, "first_stuck": int}


def seed_data(result: Mapping[str, Any]) -> SeedData:
    """A task result as arrays: ``{world: {controller: {measure: (rep * robot,) array}}}``, plus ``"_steps"``."""
    out: dict[str, Any] = {"_steps": {w: result["worlds"][w]["steps"] for w in result["worlds"]}}
    for world, row in result["worlds"].items():
        out[world] = {
            c: {name: np.asarray(cell[name], dtype=bool if name == "stuck" else np.float64).ravel() for name in MEASURES}
            for c, cell in row["controllers"].items()
        }
    return out


def _pooled(results: Sequence[Mapping[str, Any]], world: str, c: str, name: str) -> np.ndarray:
    return np.concatenate([np.ravel(r["worlds"][world]["controllers"][c][name]) for r in results]).astype(np.float64)


def distance_table(results: Sequence[Mapping[str, Any]]) -> dict[str, dict[str, dict[str, float]]]:
    """world -> controller -> mean, std (over every robot of every given seed), steps, stuck (robots)."""
    table: dict[str, dict[str, dict[str, float]]] = {}
    for world in WORLD_NAMES:
        controllers = results[0]["worlds"][world]["controllers"]
        table[world] = {}
        for c in controllers:
            d = _pooled(results, world, c, "distance")
            stuck = int(_pooled(results, world, c, "stuck").sum())
            table[world][c] = {"mean": float(d.mean()), "std": float(d.std()),
                               "steps": results[0]["worlds"][world]["steps"], "stuck": stuck}
    return table


def behaviour_table(results: Sequence[Mapping[str, Any]]) -> dict[str, dict[str, dict[str, float | None]]]:
    """world -> controller -> mean cells, displacement, stuck fraction and turning; robots ever stuck, their median first step."""
    table: dict[str, dict[str, dict[str, float | None]]] = {}
    for world in WORLD_NAMES:
        table[world] = {}
        for c in results[0]["worlds"][world]["controllers"]:
            first = _pooled(results, world, c, "first_stuck")
            ever = first[first >= 0]
            table[world][c] = {
                "cells": float(_pooled(results, world, c, "cells").mean()),
                "displacement": float(_pooled(results, world, c, "displacement").mean()),
                "stuck_fraction": float(_pooled(results, world, c, "stuck_fraction").mean()),
                "turning": float(_pooled(results, world, c, "turning").mean()),
                "ever_stuck": int(len(ever)),
                "first_stuck_median": float(np.median(ever)) if len(ever) else None,
            }
    return table


def equivalence_margins(config: StudyConfig, claims: Sequence[Claim], data: Sequence[SeedData]) -> dict[str, dict[str, Any]]:
    """Each "as well as" claim's margin and where it comes from (``margin_basis``).

    ``half_rule_advantage``: half the rule controller's advantage over random on these seeds, in
    the claim's world and measure, ``(1 - mean random / mean rule) / 2`` (kept within 0.01-0.99);
    the fixed ``margin`` where the study runs no random controller or the rule is no better.
    """
    out: dict[str, dict[str, Any]] = {}
    for c in claims:
        if c.kind is not Kind.AS_FAR:
            continue
        fixed = {"margin": config.margin, "basis": str(MarginBasis.FIXED), "from": "fixed in advance (margin)"}
        if config.margin_basis is MarginBasis.HALF_RULE_ADVANTAGE and "random" in config.controllers and data:
            measure = c.measure.value
            rule = float(np.mean([d[c.world]["rule"][measure].mean() for d in data]))
            random = float(np.mean([d[c.world]["random"][measure].mean() for d in data]))
            if rule > random >= 0:
                half = min(0.99, max(0.01, 0.5 * (1.0 - random / rule)))
                out[c.key] = {"margin": half, "basis": str(MarginBasis.HALF_RULE_ADVANTAGE),
                              "from": f"half the rule controller's advantage over random in {c.world}, {measure}: "
                                      f"(1 - {random:.4g} / {rule:.4g}) / 2"}
                continue
            fixed["from"] = "fixed margin: the rule controller is not ahead of random here"
        elif config.margin_basis is MarginBasis.HALF_RULE_ADVANTAGE:
            fixed["from"] = "fixed margin: this study runs no random controller"
        out[c.key] = fixed
    return out


def variant_report(config: StudyConfig, results: Sequence[Mapping[str, Any]]) -> dict[str, Any]:
    """Everything results.json holds for one variant, from its task results in seed order."""
    seeds = [int(r["seed"]) for r in results]
    data = [seed_data(r) for r in results]
    claims = claims_for(config.controllers, pairs=config.pairs)
    groups = families(claims, config.families)
    absent = {PAPER_FAMILY: absent_from_paper_family(claims)}
    margins = equivalence_margins(config, claims, data)
    findings = evaluate_all(claims, data, seeds, margin=config.margin, alpha=config.alpha,
                            resamples=config.resamples, adjust_p=config.adjust, families=groups, absent=absent,
                            margins={k: m["margin"] for k, m in margins.items()})
    for k, f in enumerate(findings):
        if config.power or f.verdict in (NOT_SIGNIFICANT, BELOW):
            estimate = power.estimate(f, margin=config.margin if f.margin is None else f.margin, alpha=config.alpha,
                                      difference=config.power_difference, seed=k)
            if estimate is not None:
                findings[k] = dataclasses.replace(f, power=estimate)
    training = {
        str(r["seed"]): {name: {k: v for k, v in info.items() if k != "chromosome"}
                         for name, info in r["training"].items()}
        for r in results
    }
    adjustment = ({name: {"method": "holm", "claims": keys,
                          "not_run": absent.get(name, 0)} for name, keys in groups.items() if keys}
                  if config.adjust else {"method": "none"})
    return {
        "distance": distance_table(results),
        "behaviour": behaviour_table(results),
        "per_seed": {str(r["seed"]): distance_table([r]) for r in results},
        "per_seed_behaviour": {str(r["seed"]): behaviour_table([r]) for r in results},
        "findings": findings,
        "adjustment": adjustment,
        "margins": margins,
        "settings": config.settings(),
        "departures": departures(config),
        "choices": choices(config),
        "notes": list(config.notes),
        "recording": {str(r["seed"]): r["recording"] for r in results},
        "random_controller": {str(r["seed"]): {"mean": r["random_speed"][0], "spread": r["random_speed"][1]}
                              for r in results},
        "training": training,
        "units": units(config.stuck_window),
    }


def write_results(report: Mapping[str, Any], path: Path) -> Path:
    """results.json, whole or not at all, with ``digest``: the SHA-256 of the rest (:func:`colony.files.json_digest`)."""
    plain = {**report, "findings": [f.to_json() for f in report["findings"]]}
    write_text(path, json.dumps({**plain, "digest": json_digest(plain)}, indent=1) + "\n")
    return path


def write_robots_csv(results_by_variant: Mapping[str, Sequence[Mapping[str, Any]]], path: Path) -> Path:
    """The tidy per-robot table: [variant,] seed, world, controller, repetition, robot, then every measure."""
    with_variant = len(results_by_variant) > 1
    with atomic_output(path) as aside, aside.open("w", newline="") as handle:
        writer = csv.writer(handle)
        writer.writerow((["variant"] if with_variant else []) + list(CSV_COLUMNS))
        for variant, results in results_by_variant.items():
            for r in results:
                for world, row in r["worlds"].items():
                    for c, cell in row["controllers"].items():
                        columns = [np.asarray(cell[name]) for name in MEASURES]
                        for rep in range(columns[0].shape[0]):
                            for robot in range(columns[0].shape[1]):
                                values = [_INTEGER[name](col[rep, robot]) if name in _INTEGER
                                          else repr(float(col[rep, robot])) for name, col in zip(MEASURES, columns)]
                                line = [r["seed"], world, c, rep, robot, *values]
                                writer.writerow(([variant] if with_variant else []) + line)
    return path


def _fmt(x: float | None) -> str:
    return "nan" if x is None or np.isnan(x) else f"{x:.3g}"


def format_p(p: float | None, floor: bool | None = False) -> str:
    """A p-value as printed: ``p=0.012``, ``p<0.0001`` at a Monte Carlo ``floor``, ``p=-`` without a test."""
    if p is None:
        return "p=-"
    sign = "<" if floor else "="
    return f"p{sign}{p:.2g}" if p < 0.001 else f"p{sign}{p:.3g}"


def _notes(f: Finding, alpha: float = 0.05) -> list[str]:
    """What a finding's line alone does not say: counterexamples, the margin, a shortfall below B, power."""
    out = []
    c = f.counterexamples
    if c is not None:
        robots = f"{c.robots} robot{'s' if c.robots != 1 else ''}"
        out.append(f"{robots} stuck on {c.seeds} of {f.seeds} seeds" if c.robots
                   else f"no robot stuck on any of {f.seeds} seeds")
    if f.margin is not None:
        low, high = f.effect.null, f.effect.upper
        out.append(f"equivalence within [{low:.3g}, {_fmt(high)}] (margin {f.margin:.3g})")
    if f.below_b:
        which = "within the margin, yet " if f.verdict == HOLDS else ""
        out.append(f"{which}A is significantly below B: two-sided {format_p(f.p_below)} (raw {_fmt(f.p_below_raw)})")
    elif f.p_below_raw is not None and f.p_below_raw < alpha and f.effect.value < 1:
        out.append(f"A is below B by the raw two-sided test (p={f.p_below_raw:.3g}), not after the Holm adjustment "
                   f"({format_p(f.p_below)})")
    if f.adjustment != "none" and f.p_raw is not None and f.p_value is not None and f.p_raw < alpha <= f.p_value:
        step = "" if f.level is None else f" (tested at its Holm step's level {f.level:.3g})"
        out.append(f"raw p={f.p_raw:.3g} before the Holm adjustment{step}")
    estimate = f.power
    if estimate is not None:
        def reach(needed: int | None) -> str:
            return (f"80% power needs about {needed} seeds" if needed is not None
                    else f"80% power is not reached by {estimate.largest_tried} seeds")

        flag = "underpowered: " if f.verdict in (NOT_SIGNIFICANT, BELOW) and estimate.power < estimate.target else ""
        text = (f"{flag}power {estimate.power:.2f} at {estimate.seeds} seeds at the level applied "
                f"({estimate.level:.2g}), {reach(estimate.seeds_needed)} (the observed effect taken as true)")
        if estimate.power_at_difference is not None:
            text += (f"; at a {estimate.difference:.0%} difference: power {estimate.power_at_difference:.2f}, "
                     f"{reach(estimate.seeds_needed_at_difference)}")
        out.append(text)
    return out


def finding_line(f: Finding, alpha: float = 0.05) -> str:
    """One claim: verdict, claim, effect [interval], p, pass rate; its notes indented below."""
    e = f.effect
    lo, hi = e.ci
    line = (f"{f.verdict:<19} {f.claim:<62} effect {_fmt(e.value)} [{_fmt(lo)}, {_fmt(hi)}] {e.confidence:.1%}  "
            f"{format_p(f.p_value, f.p_floor)}  holds on {f.passes}/{f.seeds} seeds")
    return "\n".join([line, *(" " * 20 + note for note in _notes(f, alpha))])


def _count(findings: Sequence[Finding]) -> str:
    held = sum(f.verdict == HOLDS for f in findings)
    other = [f.verdict for f in findings if f.verdict != HOLDS]
    counts = ", ".join(f"{other.count(v)} {v}" for v in dict.fromkeys(other))
    return f"{held} of {len(findings)} hold" + (f" ({counts})" if counts else "")


def summary_lines(report: Mapping[str, Any]) -> list[str]:
    """The printed summary: the claims by Holm family, the paper's substantive and control claims counted apart, departures and choices."""
    findings: Sequence[Finding] = report["findings"]
    seeds = report["settings"]["seeds"]
    adjusted = report["settings"].get("adjust", False)
    p_text = ("p Holm-adjusted within its family; interval: the test inverted at the level Holm's step applied, "
              "its confidence beside it" if adjusted
              else "p unadjusted (--no-adjust); interval: the test inverted at alpha")
    lines = [f"Findings over {len(seeds)} seeds (effect [interval over seeds], sign-flip test, {p_text}; seeds on "
             "which the claim holds):"]
    adjustment = report.get("adjustment", {})
    for name in dict.fromkeys(f.family for f in findings):
        members = [f for f in findings if f.family == name]
        info = adjustment.get(name, {}) if isinstance(adjustment, Mapping) else {}
        tested = sum(f.p_raw is not None for f in members) + int(info.get("not_run", 0))
        extra = f", {info['not_run']} not run here counted as p = 1" if info.get("not_run") else ""
        lines.append(f" {name}: one Holm family of {tested} tests{extra}" if name else " unadjusted:")
        lines += ["  " + finding_line(f, report["settings"]["alpha"]).replace("\n", "\n  ") for f in members]
    paper_keys = {c.key for c in CLAIMS}
    claims = [f for f in findings if f.key in paper_keys]  # comparisons of other learners are not the paper's
    substantive = [f for f in claims if f.key in SUBSTANTIVE]
    controls = [f for f in claims if f.key not in SUBSTANTIVE]
    if claims:
        lines.append(f"The paper's substantive claims (its network against the rule controller): {_count(substantive)}"
                     if substantive else "No substantive claim of the paper (network against rule) runs here.")
        lines.append(f"The paper's control claims (the random controller, Empty World): {_count(controls)}.")
        for f in claims:
            if f.verdict == REFUTED and f.counterexamples is not None:
                lines.append(f"Refuted by counterexample: {f.claim}: {f.counterexamples.robots} robots on "
                             f"{f.counterexamples.seeds} of {f.seeds} seeds.")
            if f.verdict == BELOW:
                lines.append(f"Significantly below: {f.claim}: A / B = {_fmt(f.effect.value)}, two-sided "
                             f"{format_p(f.p_below)} (Holm-adjusted), so A does not perform as well as B here.")
        weak = [f for f in claims if f.verdict == NOT_SIGNIFICANT and f.power is not None
                and f.power.power < f.power.target]
        if weak:
            lines.append(f"{len(weak)} not significant result(s) are underpowered at {len(seeds)} seeds: "
                         "absence of evidence, not evidence of absence.")
    if len(claims) < len(findings):
        lines.append(f"The other {len(findings) - len(claims)} lines compare further learned controllers or "
                     "behaviours; they are not claims of the paper.")
    if report["departures"]:
        lines.append("Settings that depart from the paper's stated ones: " + "; ".join(report["departures"]))
    else:
        lines.append("No setting departs from one the paper states.")
    if report.get("choices"):
        lines.append("Where the paper is ambiguous or silent: " + "; ".join(report["choices"]) + ".")
    for note in report["notes"]:
        lines.append(f"Warning: {note}")
    return lines
