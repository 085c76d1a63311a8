"""Rerun every study under studies/ and write docs/study.md from its numbers, prose included.

Run from the repository root: ``python studies/regenerate.py [--jobs N] [--resume]``. Each
study's full outputs go to ``results/studies/NAME`` (tasks, per-robot tables) and its figures
to ``docs/study/``; ``studies/evolved_networks.py`` measures the fitness-evolved networks. The
numbers the page uses are gathered into ``docs/study/values.json``, and ``docs/study.md`` is
``studies/study.md.in`` rendered with them: every figure in the prose is a placeholder, and
every qualitative word that rests on a result is guarded by a ``require``, so a rerun whose
numbers no longer support a sentence stops with the sentence's line instead of leaving it
wrong. The ``ppo`` study needs the ``rl`` extra (``pip install -e '.[rl]'``) and most of the
time. ``tests/colony/study/test_study_doc.py`` renders the template with values.json again and
checks the page is exactly that, so the prose cannot drift from its tables.

Template syntax (``studies/study.md.in``):

* ``{{PATH}}`` or ``{{PATH|FORMAT}}``: a value of values.json (and of the derived values, see
  :func:`derive`), its keys joined by dots: ``paper_vs_project.paper.maze_neural_as_rule``
  is that finding. FORMAT is a Python format spec (``.2f``, ``.0%``, ``,``) or one of
  ``effect`` ("0.78 [0.61, 0.94]"), ``x`` ("1.25x [1.18, 1.32]"), ``pct`` ("18% [5%, 34%]"),
  ``pp`` ("56 [53, 60] percentage points"), ``p`` ("p = 0.002"), ``verdict`` (``Verdict``
  capitalised), ``passes``
  ("6 of 10 seeds"), ``list`` ("a, b and c"), ``minutes``, ``measures`` (a variant's table of
  mean distance, robots stuck and cells visited per world and controller), ``stuck`` (its table of the
  fraction of steps stuck).
* ``{{require PATH OP VALUE}}``: renders nothing; stops the rendering unless the value at PATH
  compares as stated (OP one of ``== != < <= > >= in notin``; VALUE a JSON value, another
  PATH, or a bare word such as a verdict).
"""

from __future__ import annotations

import argparse
import json
import math
import re
import shutil
import subprocess
import sys
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parent.parent
STUDIES = ("paper_vs_project", "random", "transfer", "robustness", "coverage", "budget", "learned", "ppo",
           "stuck_window", "run_length", "confirm", "budget_matched", "why_stuck")
FIGURES = ("variants.png", "transfer_heatmap.png")
FITNESSES = ("distance", "floreano", "coverage")
EXPLORE_RUNS = {
    # The explore fitness as it was chosen on seeds 0-9 (tuning), then on the held-out seeds and test
    # layouts named in studies/study.md.in before they were run (held_out).
    "tuning": ["--seeds", "0-9", "--reset-seeds", "901-910"],
    "held_out": ["--seeds", "2000-2009", "--reset-seeds", "3001-3010"],
}
EXPLORE_FLAGS = ["--fitness", "explore", "--extra-worlds", "aggregate", "--layouts", "1", "--test-worlds",
                 "maze,aggregate"]
"""studies/evolved_networks.py's flags for the explore fitness (its networks in results/evolved/explore+aggregate_1)."""
TEMPLATE = ROOT / "studies" / "study.md.in"
VALUES = ROOT / "docs" / "study" / "values.json"
DOC = ROOT / "docs" / "study.md"
SWEEP_MARGINS = (0.05, 0.10, 0.15, 0.20, 0.25, 0.30, 0.35, 0.40, 0.45)
"""Equivalence margins of the docs' margin sweep."""


class TemplateError(ValueError):
    """A placeholder names no value, or a ``require`` no longer holds: the line to rewrite."""


# -- gathering the numbers


def _finding(data: Mapping[str, Any]) -> dict[str, Any]:
    """The parts of a finding (as study.json holds it) the page uses."""
    from colony.study.finding import Finding

    f = Finding.from_json(data)
    lo, hi = f.effect.ci
    out = {"claim": f.claim, "kind": str(f.kind), "verdict": str(f.verdict), "effect": f.effect.value,
           "lo": lo, "hi": hi, "p": f.p_value, "p_raw": f.p_raw, "p_floor": bool(f.p_floor),
           "passes": f.passes, "seeds": f.seeds, "a": f.mean_a, "b": f.mean_b,
           "confidence": f.effect.confidence, "family": f.family, "level": f.level}
    if f.counterexamples is not None:
        out["stuck_robots"] = f.counterexamples.robots
        out["stuck_seeds"] = f.counterexamples.seeds
    if f.power is not None:
        out["power"] = f.power.power
        out["seeds_needed"] = f.power.seeds_needed
        out["power_level"] = f.power.level
        out["power_at_difference"] = f.power.power_at_difference
        out["seeds_needed_at_difference"] = f.power.seeds_needed_at_difference
        out["difference"] = f.power.difference
    if f.kind == "as_far":
        out["below_b"] = f.below_b
        out["per_seed"] = [[s.a, s.b] for s in f.per_seed]
        out["margin"] = f.margin
        out["upper"] = f.effect.upper
        out["p_below"] = f.p_below
        out["p_below_raw"] = f.p_below_raw
    return out


def _median(values: Sequence[float]) -> float:
    ordered = sorted(values)
    mid = len(ordered) // 2
    return ordered[mid] if len(ordered) % 2 else 0.5 * (ordered[mid - 1] + ordered[mid])


def _training(training: Mapping[str, Mapping[str, Any]]) -> dict[str, dict[str, float]]:
    """learner -> fact -> median, min and max over seeds, for the numeric facts every seed has."""
    out: dict[str, dict[str, float]] = {}
    seeds = list(training.values())
    for learner in seeds[0] if seeds else {}:
        for fact in ("final_error", "held_out_action_error", "final_fitness", "agent_steps", "seconds"):
            values = [s[learner][fact] for s in seeds if fact in s.get(learner, {})]
            if len(values) == len(seeds):
                out.setdefault(learner, {})[fact] = _median(values)
                out[learner][f"{fact}_min"] = min(values)
                out[learner][f"{fact}_max"] = max(values)
    return out


def collect(name: str, out: Path) -> dict[str, Any]:
    """One study's numbers from its study.json and study.md."""
    study = json.loads((out / "study.json").read_text())
    tables = (out / "study.md").read_text().strip().split("\n\n")
    variants = {}
    for variant, report in study["variants"].items():
        settings = report["settings"]
        variants[variant] = {
            "seeds": len(settings["seeds"]),
            "robots": len(settings["seeds"]) * settings["repetitions"] * settings["robots"],
            "settings": {k: v for k, v in report["settings"].items() if k != "seeds"},
            **{f["key"]: _finding(f) for f in report["findings"]},
            "distance": report["distance"],
            "behaviour": report["behaviour"],
            "training": _training(report["training"]),
        }
    contrasts: dict[str, dict[str, Any]] = {}
    for c in study.get("contrasts", []):
        lo, hi = c["effect"]["ci"]
        contrasts.setdefault(c["variant"], {})[c["key"]] = {
            "effect": c["effect"]["value"], "lo": lo, "hi": hi, "p": c["p_value"], "p_floor": c["p_floor"],
            "direction": c["direction"], "seeds": c["seeds"], "ratio": c["effect"]["null"] == 1.0}
    baseline = study["contrasts"][0]["baseline"] if study.get("contrasts") else next(iter(variants))
    return {"variants": variants, "baseline": baseline, "contrasts": contrasts,
            "table": tables[0], "contrast_table": tables[1] if len(tables) > 1 else ""}


def _evolved(folder: Path) -> dict[str, Any]:
    return evolved_values(json.loads((folder / "summary.json").read_text()))


def evolved_values(summary: Mapping[str, Any]) -> dict[str, Any]:
    """The page's numbers of one fitness from studies/evolved_networks.py's summary.json."""
    nets = summary["networks"]
    robots = summary["robots"] * len(summary["reset_seeds"])
    stuck = [s for s, n in nets.items() if n["stuck"] > robots / 2]
    small = [s for s, n in nets.items() if n["cells"] < 0.5 * summary["rule"]["cells"] and s not in stuck]
    exploring = [n["distance"] for s, n in nets.items() if n["passes"]]
    return {"rule": summary["rule"], "passes": summary["passes"], "networks": len(nets),
            "stuck_seeds": stuck, "stuck_robots": [nets[s]["stuck"] for s in stuck], "robots": robots,
            "stuck_distance": [round(nets[s]["distance"], 1) for s in stuck],
            "circling_moving": small, "circling_moving_distance": [nets[s]["distance"] for s in small],
            "circling_moving_distance_max": max((nets[s]["distance"] for s in small), default=None),
            "exploring_distance_min": min(exploring, default=None),
            "exploring_distance_max": max(exploring, default=None),
            "seeds": {s: {k: v for k, v in n.items() if k != "evolve_seconds"} for s, n in nets.items()},
            "failed": [s for s, n in nets.items() if not n["passes"]],
            "circling": [s for s, n in nets.items() if n["cells"] < 0.5 * summary["rule"]["cells"]],
            "cells_min": min(n["cells"] for n in nets.values()), "cells_max": max(n["cells"] for n in nets.values()),
            "distance_min": min(n["distance"] for n in nets.values()),
            "distance_max": max(n["distance"] for n in nets.values())}


def _explore(folder: Path) -> dict[str, Any]:
    """The explore fitness's networks in both test worlds: per world the rule's measures, the passes and the
    network / rule ratios with intervals; the count meeting the rule on both measures in every world."""
    summary = json.loads((folder / "summary.json").read_text())
    worlds = {w: {"rule": t["rule"], "passes": t["passes"], "ratio": t["ratio"],
                  "failed": [s for s, n in t["networks"].items() if not n["passes"]],
                  "cells_min": min(n["cells"] for n in t["networks"].values()),
                  "distance_min": min(n["distance"] for n in t["networks"].values()),
                  "stuck": sum(n["stuck"] for n in t["networks"].values())}
              for w, t in summary["worlds"].items()}
    seeds = summary["seeds"]
    return {"seeds": f"{seeds[0]}-{seeds[-1]}" if seeds == list(range(seeds[0], seeds[-1] + 1)) else seeds,
            "networks": len(seeds), "reset_seeds": f"{summary['reset_seeds'][0]}-{summary['reset_seeds'][-1]}",
            "worlds": worlds, "every": summary["passes_every_world"], "every_world": summary["every_world"],
            "failed": [str(s) for s in seeds if str(s) not in summary["every_world"]]}


def smallest_p_values(study: Mapping[str, Any]) -> dict[str, float]:
    """The smallest one-sided sign-flip p at the study's seeds (1 / 2^n), and Holm's floor over its head-to-head family."""
    first = next(iter(study["variants"].values()))
    heads = [k for k, f in first.items() if isinstance(f, dict) and str(f.get("claim", "")).endswith("(head to head)")]
    smallest = 2.0 ** -first["seeds"]
    return {"smallest_p": smallest, "smallest_holm_p": min(1.0, len(heads) * smallest)}


def _why_stuck(out: Path) -> dict[str, Any]:
    """studies/why_stuck.py's analysis of the why_stuck study (its per-seed rows left out)."""
    _run([sys.executable, str(ROOT / "studies" / "why_stuck.py"), "--results", str(out)])
    analysis = json.loads((out / "analysis.json").read_text())
    return {k: v for k, v in analysis.items() if k != "rows"}


def _curves(out: Path) -> dict[str, Any]:
    """studies/learning_curves.py's figure (docs/study/budget_matched_curves.png) and its medians."""
    _run([sys.executable, str(ROOT / "studies" / "learning_curves.py"), "--out", str(out), "--figure",
          str(ROOT / "docs" / "study" / "budget_matched_curves.png")])
    return json.loads((out / "curves.json").read_text())


# -- values derived from the gathered ones (recomputed by the test from values.json)


def _sweep(finding: Mapping[str, Any], alpha: float = 0.05) -> dict[str, dict[str, Any]]:
    """The equivalence verdict of an 'as well as' finding at each of :data:`SWEEP_MARGINS`, unadjusted (TOST at alpha)."""
    from colony.study.claims import Kind
    from colony.study.inference import invert
    from colony.study.kinds import KINDS

    a = [s[0] for s in finding["per_seed"]]
    b = [s[1] for s in finding["per_seed"]]
    rule = KINDS[Kind.AS_FAR]
    inversion = invert(a, b, ratio=True, resamples=9999, seed=0)
    below = inversion.two_sided(alpha)[1] < 1.0
    out = {}
    for margin in SWEEP_MARGINS:
        p = rule.test(inversion, margin).value
        verdict = rule.decide(p, rule.interval(inversion, alpha), rule.null(margin), alpha, upper=rule.upper(margin),
                              below=below)
        out[f"{round(100 * margin)}"] = {"p": p, "verdict": str(verdict)}
    return out


def _equivalence(finding: Mapping[str, Any], alpha: float = 0.05) -> dict[str, Any]:
    """An 'as well as' finding's unadjusted intervals from its per-seed pairs: TOST's ``1 - 2 alpha`` and the two-sided ``1 - alpha``."""
    from colony.study.inference import invert

    a = [s[0] for s in finding["per_seed"]]
    b = [s[1] for s in finding["per_seed"]]
    inversion = invert(a, b, ratio=True, resamples=9999, seed=0)
    lo, hi = inversion.one_sided_pair(alpha)
    lo2, hi2 = inversion.two_sided(alpha)
    p = inversion.p_two_sided(1.0)
    effect = sum(a) / sum(b)
    return {"effect": effect, "lo": lo, "hi": hi, "two_sided": {"effect": effect, "lo": lo2, "hi": hi2, "p": p.value,
                                                                "p_floor": p.floor}, "below": hi2 < 1.0}


def _ceiling(distance: Mapping[str, Mapping[str, Mapping[str, float]]]) -> dict[str, dict[str, float]]:
    """world -> the distance ceiling of a run (steps x the longest step, cells) and each controller's mean as a fraction of it."""
    from colony.sim.robot import RobotSpec

    step = RobotSpec().max_step
    out: dict[str, dict[str, float]] = {}
    for world, row in distance.items():
        cap = next(iter(row.values()))["steps"] * step
        out[world] = {"cells": cap, **{c: cell["mean"] / cap for c, cell in row.items()},
                      "shortfall": {c: 1.0 - cell["mean"] / cap for c, cell in row.items()}}
    return out


def _counts(findings: Mapping[str, Mapping[str, Any]]) -> dict[str, int]:
    """How many of the paper's substantive claims (network against rule) and control claims hold, of how many run."""
    from colony.study.claims import CLAIMS, SUBSTANTIVE

    paper = [k for k in (c.key for c in CLAIMS) if k in findings]
    substantive = [k for k in paper if k in SUBSTANTIVE]
    controls = [k for k in paper if k not in SUBSTANTIVE]
    return {"substantive": sum(findings[k]["verdict"] == "holds" for k in substantive),
            "substantive_of": len(substantive),
            "controls": sum(findings[k]["verdict"] == "holds" for k in controls), "controls_of": len(controls)}


def derive(values: Mapping[str, Any]) -> dict[str, Any]:
    """What the prose says that is computed from the numbers rather than looked up.

    Per study: ``differs.VARIANT`` the claims whose verdict differs from the baseline variant's;
    ``holds_under.KEY`` the variants under which a claim holds; ``short_of_all.KEY`` the
    variants under which it fails on some seed; ``fails_under.KEY`` the variants under which it
    does not hold; ``sweep.VARIANT.KEY.MARGIN`` the margin sweep of the 'as well as' findings
    (MARGIN in percent: ``25``) and ``narrowest_margin.VARIANT.KEY`` the narrowest swept margin
    at which one holds (percent; None if it holds at none); ``equivalence.VARIANT.KEY`` an 'as well
    as' finding's unadjusted intervals recomputed from its seeds (``lo``, ``hi``: TOST's 90%;
    ``two_sided``: the 95% one with its p; ``below``: that interval lies below 1);
    ``ceiling.VARIANT.WORLD``: ``cells``, the distance a run cannot exceed (steps x the longest
    step of the default robot), each controller's mean distance as a fraction of it, and its
    ``shortfall`` (1 - that fraction: a measure the ceiling does not compress);
    ``counts.VARIANT`` the paper's substantive and control claims that hold, of those run;
    ``evolved.FITNESS``: its networks covering under half the rule's cells split into those
    ``stuck`` (most of the time stuck) and those ``moving``, with the distance of each and the
    range of the others' (``exploring_min``, ``exploring_max``);
    ``half_rule_advantage.VARIANT`` half the rule controller's advantage over random in Maze
    distance, ``(1 - random / rule) / 2`` (the margin the usual rule would give).
    """
    out: dict[str, Any] = {}
    for fitness, table in values.get("evolved", {}).items():
        nets, low = table["seeds"], table["circling"]
        stuck = [s for s in low if nets[s]["stuck_fraction"] > 0.5]
        moving = [s for s in low if s not in stuck]
        exploring = [nets[s]["distance"] for s in nets if s not in low]
        out.setdefault("evolved", {})[fitness] = {
            "stuck": stuck, "moving": moving, "moving_distance": [round(nets[s]["distance"], 1) for s in moving],
            "exploring_min": min(exploring, default=math.nan), "exploring_max": max(exploring, default=math.nan),
            "moving_below_exploring": bool(moving) and bool(exploring)
            and max(nets[s]["distance"] for s in moving) < min(exploring)}
    for name in STUDIES:
        if name not in values:
            continue
        variants = values[name]["variants"]
        first = values[name]["baseline"]
        keys = [k for k, v in variants[first].items() if isinstance(v, dict) and "verdict" in v]
        findings = {v: {k: f for k, f in table.items() if isinstance(f, dict) and "verdict" in f}
                    for v, table in variants.items()}
        out[name] = {
            "differs": {v: [findings[v][k]["claim"] for k in keys if k in findings[v]
                            and findings[v][k]["verdict"] != findings[first][k]["verdict"]]
                        for v in variants if v != first},
            "holds_under": {k: [v for v in variants if k in findings[v] and findings[v][k]["verdict"] == "holds"]
                            for k in keys},
            "short_of_all": {k: [v for v in variants if k in findings[v]
                                 and findings[v][k]["passes"] < findings[v][k]["seeds"]] for k in keys},
            "fails_under": {k: [v for v in variants if k in findings[v] and findings[v][k]["verdict"] != "holds"]
                            for k in keys},
            "sweep": {v: {k: _sweep(f) for k, f in findings[v].items() if f["kind"] == "as_far"} for v in variants},
            "equivalence": {v: {k: _equivalence(f) for k, f in findings[v].items() if f["kind"] == "as_far"}
                            for v in variants},
            "counts": {v: _counts(findings[v]) for v in variants},
            "ceiling": {v: _ceiling(variants[v]["distance"]) for v in variants if "distance" in variants[v]},
            "half_rule_advantage": {v: 0.5 * (1.0 - findings[v]["maze_rule_vs_random"]["b"]
                                              / findings[v]["maze_rule_vs_random"]["a"])
                                    for v in variants if "maze_rule_vs_random" in findings[v]},
        }
        out[name]["narrowest_margin"] = {
            v: {k: next((int(m) for m, s in sweep.items() if s["verdict"] == "holds"), None) for k, sweep in table.items()}
            for v, table in out[name]["sweep"].items()}
    return out


# -- rendering


_PLACEHOLDER = re.compile(r"\{\{(.*?)\}\}", re.S)


def _lookup(values: Mapping[str, Any], path: str) -> Any:
    node: Any = values
    for part in path.strip().split("."):
        if isinstance(node, Mapping) and part in node:
            node = node[part]
        elif isinstance(node, list) and part.isdigit() and int(part) < len(node):
            node = node[int(part)]
        else:
            raise TemplateError(f"{{{{{path}}}}}: no value {part!r} there")
    return node


def _g(x: float) -> str:
    return "nan" if x is None or not math.isfinite(x) else f"{x:.3g}"


def _p(value: float | None, floor: bool = False) -> str:
    if value is None:
        return "no test"
    if floor:
        return f"p < {value:.2g}"
    return f"p = {value:.2g}" if value < 0.001 else f"p = {value:.3g}"


def _list(items: Sequence[Any]) -> str:
    items = [f"`{i}`" if isinstance(i, str) and re.fullmatch(r"[a-z0-9_]+", i) else str(i) for i in items]
    if not items:
        return "none"
    return items[0] if len(items) == 1 else ", ".join(items[:-1]) + " and " + items[-1]


def _format(value: Any, spec: str) -> str:
    spec = spec.strip()
    if spec == "effect":
        return f"{_g(value['effect'])} [{_g(value['lo'])}, {_g(value['hi'])}]"
    if spec == "x":
        return f"{_g(value['effect'])}x [{_g(value['lo'])}, {_g(value['hi'])}]"
    if spec == "pct":
        return f"{value['effect']:.0%} [{value['lo']:.0%}, {value['hi']:.0%}]"
    if spec == "pp":
        return (f"{100 * value['effect']:.0f} [{100 * value['lo']:.0f}, {100 * value['hi']:.0f}] "
                "percentage points")
    if spec == "p":
        return _p(value["p"], value.get("p_floor", False))
    if spec in ("verdict", "Verdict"):
        word = str(value["verdict"] if isinstance(value, Mapping) else value)
        return word[0].upper() + word[1:] if spec == "Verdict" else word
    if spec == "passes":
        return f"{value['passes']} of {value['seeds']} seeds"
    if spec == "list":
        return _list(value)
    if spec == "minutes":
        return f"{value / 60:.0f} minutes"
    if spec == "measures":
        return _measures(value)
    if spec == "stuck":
        return _stuck(value)
    if spec:
        return format(value, spec)
    return _g(value) if isinstance(value, float) else str(value)


def _measures(variant: Mapping[str, Any]) -> str:
    """A variant's pooled table: world down, controller across; mean distance (robots stuck at the end), cells visited."""
    distance, behaviour = variant["distance"], variant["behaviour"]
    names = list(next(iter(distance.values())))
    lines = ["| world (steps) | " + " | ".join(names) + " |", "| --- |" + " --- |" * len(names)]
    for world, row in distance.items():
        steps = next(iter(row.values()))["steps"]
        cells = [f"{row[c]['mean']:.1f} ({row[c]['stuck']}), {behaviour[world][c]['cells']:.1f}" for c in names]
        lines.append(f"| {world.capitalize()} ({steps}) | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def _stuck(variant: Mapping[str, Any]) -> str:
    """A variant's pooled table of the fraction of steps robots spent stuck: world down, controller across."""
    behaviour = variant["behaviour"]
    names = list(next(iter(behaviour.values())))
    lines = ["| world | " + " | ".join(names) + " |", "| --- |" + " --- |" * len(names)]
    for world, row in behaviour.items():
        lines.append(f"| {world.capitalize()} | " + " | ".join(f"{row[c]['stuck_fraction']:.3f}" for c in names) + " |")
    return "\n".join(lines)


def _require(values: Mapping[str, Any], text: str) -> None:
    match = re.fullmatch(r"\s*require\s+(\S+)\s+(==|!=|<=|>=|<|>|in|notin)\s+(.+?)\s*", text, re.S)
    if match is None:
        raise TemplateError(f"{{{{{text}}}}}: write require PATH OP VALUE")
    path, op, raw = match.groups()
    got = _lookup(values, path)
    want: Any
    try:
        want = json.loads(raw)  # a number, true/false/null, [] or a "quoted string"
    except ValueError:
        try:
            want = _lookup(values, raw)  # another value of the page
        except TemplateError:
            want = raw  # a bare word: a verdict, a direction
    ok = {"==": lambda: got == want, "!=": lambda: got != want, "<": lambda: got < want, "<=": lambda: got <= want,
          ">": lambda: got > want, ">=": lambda: got >= want, "in": lambda: want in got,
          "notin": lambda: want not in got}[op]()
    if not ok:
        raise TemplateError(f"{{{{{text.strip()}}}}} no longer holds ({path} is {got!r}): rewrite the sentence")


def render(template: str, values: Mapping[str, Any]) -> str:
    """``template`` with every placeholder filled from ``values`` (see the module docstring)."""
    def fill(match: re.Match[str]) -> str:
        body = match.group(1)
        if body.strip().startswith("require "):
            _require(values, body)
            return ""
        path, _, spec = body.partition("|")
        try:
            return _format(_lookup(values, path), spec)
        except (KeyError, TypeError, ValueError) as err:
            if isinstance(err, TemplateError):
                raise
            raise TemplateError(f"{{{{{body}}}}}: cannot format {err!r}") from err

    text = _PLACEHOLDER.sub(fill, template)
    return re.sub(r"[ \t]+\n", "\n", text)  # a require at a line's end leaves no trailing blank


def page(values: Mapping[str, Any], template: str | None = None) -> str:
    """docs/study.md from values.json's contents."""
    template = TEMPLATE.read_text() if template is None else template
    return render(template, {**values, "derived": derive(values)})


# -- running


def _run(command: list[str]) -> None:
    print("$", " ".join(command[1:]), flush=True)
    subprocess.run(command, check=True, stdout=subprocess.DEVNULL, cwd=ROOT)


def task_seconds(out: Path) -> dict[str, float]:
    """A study's computation: its tasks' own recorded seconds, summed (a resumed task keeps the time it took)."""
    tasks = [json.loads(f.read_text()) for f in sorted((out / "tasks").glob("*/*.json"))]
    return {"seconds": sum(task.get("seconds", 0.0) for task in tasks), "tasks": len(tasks)}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--jobs", default=None, help="worker processes (default: all cores)")
    parser.add_argument("--resume", action="store_true", help="keep finished tasks and networks of an earlier run")
    parser.add_argument("--only", nargs="*", default=STUDIES, help="studies to run (default: all; the others' "
                                                                    "numbers are kept from values.json)")
    parser.add_argument("--render-only", action="store_true", help="run nothing: render docs/study.md from "
                                                                   "values.json")
    parser.add_argument("--skip-evolved", action="store_true", help="do not rerun studies/evolved_networks.py; keep "
                                                                    "its numbers from values.json")
    args = parser.parse_args(argv)
    values: dict[str, Any] = json.loads(VALUES.read_text()) if VALUES.exists() else {}
    timing = values.get("regeneration", {})
    if not args.render_only:
        figures = ROOT / "docs" / "study"
        figures.mkdir(parents=True, exist_ok=True)
        for name in args.only:
            out = ROOT / "results" / "studies" / name
            command = [sys.executable, "-m", "colony.cli", "study", str(ROOT / "studies" / f"{name}.toml"),
                       "--out", str(out), "--quiet"]
            command += ["--jobs", args.jobs] if args.jobs else []
            command += ["--resume"] if args.resume else ["--force"]
            _run(command)
            timing.setdefault("studies", {})[name] = task_seconds(out)
            values[name] = collect(name, out)
            for figure in FIGURES:
                if (out / figure).exists():
                    shutil.copyfile(out / figure, figures / f"{name}_{figure}")
            first = next(iter(values[name]["variants"]))
            shutil.copyfile(out / "variants" / first / "figure4_distance.png", figures / f"{name}_figure4_{first}.png")
            if name == "budget_matched":
                values[name]["curves"] = _curves(out)
                values[name].update(smallest_p_values(values[name]))
            if name == "why_stuck":
                values[name]["analysis"] = _why_stuck(out)
        evolved = ROOT / "results" / "evolved"
        for fitness in () if args.skip_evolved else FITNESSES:
            _run([sys.executable, str(ROOT / "studies" / "evolved_networks.py"), "--fitness", fitness, "--out",
                  str(evolved), *(["--jobs", args.jobs] if args.jobs else [])])
            values.setdefault("evolved", {})[fitness] = _evolved(evolved / fitness)
            summary = json.loads((evolved / fitness / "summary.json").read_text())
            timing.setdefault("evolved", {})[fitness] = sum(n["evolve_seconds"] for n in summary["networks"].values())
        for run, seeds in EXPLORE_RUNS.items():
            folder = ROOT / "results" / "evolved" / run
            _run([sys.executable, str(ROOT / "studies" / "evolved_networks.py"), *EXPLORE_FLAGS, *seeds, "--out",
                  str(folder), *(["--jobs", args.jobs] if args.jobs else [])])
            values.setdefault("explore", {})[run] = _explore(folder / "explore+aggregate_1")
            summary = json.loads((folder / "explore+aggregate_1" / "summary.json").read_text())
            networks = summary["worlds"]["maze"]["networks"].values()
            timing.setdefault("evolved", {})[f"explore_{run}"] = sum(n["evolve_seconds"] for n in networks)
        timing["studies_seconds"] = sum(t["seconds"] for t in timing.get("studies", {}).values())
        timing["evolved_seconds"] = sum(timing.get("evolved", {}).values())
        timing["seconds"] = timing["studies_seconds"] + timing["evolved_seconds"]
        values["regeneration"] = timing
        VALUES.write_text(json.dumps(values, indent=1) + "\n")
    DOC.write_text(page(values))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
