"""Does domain randomisation over a fitted robot model carry an evolved network farther on the robots?

The whole procedure on mock robots with a hidden preset (``--preset``, default ``worn``), from the
calibration to the figure:

1. ``tools/collect_from_robots.py --mock can --robot-model PRESET --routine calibrate --map bench
   --mock-watchdog-s 2``
   records the calibration routine, and ``colony calibrate`` fits ``model.toml`` (at the
   simulator's 0.1 s step) and ``model.control.toml`` (at the robots' 0.02 s period), once.
2. For each seed K: ``colony evolve --seed K --generations G --fitness F`` in the ideal simulator
   (``ideal_K.npz``) and with ``--robot-model model.toml --randomise`` (``dr_K.npz``): the same
   generations, population and episodes, so the same budget. The fitness defaults to
   ``distance``, the measure the comparison is about (a network evolved for cells is scored on
   something else than what is compared).
3. Each network on the mock robots with the preset, in each world seed W of ``--gap-seeds``:
   ``colony gap --controller NET --model model.control.toml --mock can --robot-model PRESET
   --seconds S --seed W`` (the robots' row is the measurement, averaged over the world seeds;
   ``gap_ideal_K_wW.json``, ``gap_dr_K_wW.json``), two runs at a time.

Prints per seed the robots' mean distance under both networks and, over seeds, the paired mean
difference DR - ideal with its 95% Student t interval and the sign-flip test's own 95% interval
(exact, every one of the 2**n sign patterns), the exact two-sided sign-flip p, and how many seeds
DR travels at least as far. Every step's output is reused when present, so a rerun only adds what
is missing. Run from the repository root::

    python studies/domain_randomisation.py [--out results/dr] [--preset worn] [--seeds 0-9]
        [--generations 100] [--fitness distance] [--gap-seconds 30] [--gap-seeds 0-1]

The figures are written to ``OUT/summary.json`` as well.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

ALPHA = 0.05
WATCHDOG_S = 2.0
"""The mock robots' command watchdog, s: long enough that a host late by a few cycles on a busy
machine does not stop a robot mid-measurement (the firmware's default is 0.1 s)."""


def _run(command: list[str], log: Path) -> None:
    """Run one step with this tree first on the path, its output kept in ``log``; stop the study on failure."""
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    started = time.monotonic()
    with log.open("w", encoding="utf-8") as handle:
        done = subprocess.run(command, stdout=handle, stderr=subprocess.STDOUT, env=env, cwd=ROOT, check=False)
    print(f"  {log.stem}: {time.monotonic() - started:.0f} s", flush=True)
    if done.returncode != 0:
        raise SystemExit(f"domain_randomisation: {' '.join(command)} failed (exit {done.returncode}); see {log}")


def _colony(*args: str) -> list[str]:
    return [sys.executable, "-m", "colony.cli", *args]


def calibrate(out: Path, preset: str) -> Path:
    """Record the calibration routine on mock robots with ``preset`` and fit it; the model files' stem."""
    recording, model = out / "cal.cds", out / "model.toml"
    if not recording.exists():
        _run([sys.executable, str(ROOT / "tools" / "collect_from_robots.py"), "--mock", "can", "--robot-model", preset,
              "--robots", "1-2", "--routine", "calibrate", "--map", "bench", "--mock-watchdog-s", str(WATCHDOG_S),
              "--out", str(recording), "--quiet"],
             out / "collect.log")
    if not model.exists():
        _run(_colony("calibrate", str(recording), "--map", "bench", "--out", str(model)), out / "calibrate.log")
    return model


def evolve(out: Path, name: str, seed: int, generations: int, fitness: str, model: Path | None) -> Path:
    """``colony evolve`` of one seed, in the ideal simulator (``model`` None) or randomised over ``model``."""
    weights = out / f"{name}_{seed}.npz"
    if not weights.exists():
        extra = [] if model is None else ["--robot-model", str(model), "--randomise"]
        _run(_colony("evolve", "--seed", str(seed), "--generations", str(generations), "--fitness", fitness,
                     "--out", str(weights), "--quiet", "--force", *extra), out / f"{name}_{seed}.log")
    return weights


def gap(out: Path, weights: Path, model: Path, preset: str, seconds: float, world_seed: int) -> dict:
    """``colony gap`` of one network on the mock robots with ``preset`` in world ``world_seed``: its JSON figures."""
    figures = out / f"gap_{weights.stem}_w{world_seed}.json"
    if not figures.exists():
        control = model.with_name(model.stem + ".control.toml")
        _run(_colony("gap", "--controller", str(weights), "--model", str(control), "--mock", "can",
                     "--robot-model", preset, "--seconds", f"{seconds:g}", "--seed", str(world_seed),
                     "--watchdog-s", str(WATCHDOG_S),
                     "--sim-runs", "2", "--out", str(figures)), out / f"gap_{weights.stem}_w{world_seed}.log")
    return json.loads(figures.read_text(encoding="utf-8"))


def summarise(seeds: list[int], ideal: np.ndarray, dr: np.ndarray) -> dict:
    """The paired comparison DR - ideal over seeds: mean, t and sign-flip intervals, p and the count at least as far."""
    from colony.study.inference import invert, mean_interval, sign_flip_test

    d = dr - ideal
    low = float(mean_interval(d, ALPHA)[0])
    flips = invert(dr, ideal, ratio=False, resamples=0, seed=0)
    sign_interval = flips.two_sided(ALPHA) if flips is not None else (float("nan"), float("nan"))
    return {"seeds": seeds, "ideal_distance": ideal.tolist(), "dr_distance": dr.tolist(),
            "mean_difference": float(d.mean()), "t_interval": [float(v) for v in mean_interval(d, ALPHA)],
            "sign_flip_interval": [float(v) for v in sign_interval],
            "sign_flip_p_two_sided": float(sign_flip_test(d, "two-sided", 0, 0).value),
            "dr_at_least_as_far": int(np.sum(d >= 0)), "ratio_of_means": float(dr.mean() / ideal.mean()),
            # Non-inferiority read from the same interval: the largest shortfall of DR it leaves open,
            # as a share of the ideal network's mean (0 when the interval lies above 0).
            "largest_shortfall_share": max(0.0, -low) / float(ideal.mean())}


def main(argv: list[str] | None = None) -> int:
    from colony.validate import id_list

    parser = argparse.ArgumentParser(prog="domain_randomisation", description=__doc__.splitlines()[0])
    parser.add_argument("--out", default="results/dr", help="folder of every step's files (default results/dr)")
    parser.add_argument("--preset", default="worn", help="the mock robots' hidden model (default worn)")
    parser.add_argument("--seeds", default="0-9", help="evolution seeds (default 0-9)")
    parser.add_argument("--generations", type=int, default=100, help="generations of every evolve (default 100)")
    parser.add_argument("--fitness", default="distance", choices=["coverage", "distance", "explore", "floreano"],
                        help="what both arms evolve for (default distance, the measure compared)")
    parser.add_argument("--gap-seconds", type=float, default=30.0,
                        help="how long each network runs on the robots in each world, s (default 30)")
    parser.add_argument("--gap-seeds", default="0-1",
                        help="world seeds each network runs on the robots in, averaged (default 0-1)")
    args = parser.parse_args(argv)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    seeds = list(id_list(args.seeds, "--seeds", low=0, high=10**6))
    worlds = list(id_list(args.gap_seeds, "--gap-seeds", low=0, high=10**6))
    print(f"domain_randomisation: {args.preset} mock robots, seeds {args.seeds}, {args.generations} generations "
          f"each ({args.fitness} fitness), {args.gap_seconds:g} s on the robots in each of world seeds "
          f"{args.gap_seeds}; files in {out}", flush=True)
    model = calibrate(out, args.preset)
    arms = (("ideal", None), ("dr", model))
    networks = {(name, seed): evolve(out, name, seed, args.generations, args.fitness, fitted)
                for seed in seeds for name, fitted in arms}
    runs = [(name, seed, world) for seed in seeds for name, _ in arms for world in worlds]
    with ThreadPoolExecutor(max_workers=2) as pool:  # the mock robots run in real time: two at once
        measured = dict(zip(runs, pool.map(
            lambda run: gap(out, networks[run[:2]], model, args.preset, args.gap_seconds, run[2]), runs)))
    distance: dict[str, list[float]] = {"ideal": [], "dr": []}
    predicted: dict[str, list[float]] = {"ideal": [], "dr": []}
    for seed in seeds:
        for name, _ in arms:
            figures = [measured[(name, seed, world)]["means"] for world in worlds]
            distance[name].append(float(np.mean([f["robots"]["distance"] for f in figures])))
            predicted[name].append(float(np.mean([f.get("calibrated simulator", {}).get("distance", float("nan"))
                                                  for f in figures])))
    ideal, dr = np.array(distance["ideal"]), np.array(distance["dr"])
    summary = summarise(seeds, ideal, dr)
    summary.update({"preset": args.preset, "generations": args.generations, "fitness": args.fitness,
                    "gap_seconds": args.gap_seconds, "gap_seeds": worlds,
                    "calibrated_prediction": predicted})
    print(f"\nrobots' mean distance (world units) over {args.gap_seconds:g} s, {args.preset} mock robots, mean of "
          f"{len(worlds)} world seed(s)")
    print(f"{'seed':>5} {'ideal':>9} {'DR':>9} {'DR-ideal':>9}   calibrated sim's prediction (ideal, DR)")
    for i, seed in enumerate(seeds):
        print(f"{seed:>5} {ideal[i]:>9.2f} {dr[i]:>9.2f} {dr[i] - ideal[i]:>+9.2f}   "
              f"{predicted['ideal'][i]:.2f}, {predicted['dr'][i]:.2f}")
    t_low, t_high = summary["t_interval"]
    s_low, s_high = summary["sign_flip_interval"]
    print(f"mean {ideal.mean():.2f} ideal, {dr.mean():.2f} DR (ratio {summary['ratio_of_means']:.3f}); "
          f"paired mean difference DR - ideal {summary['mean_difference']:+.2f} world units, 95% t interval "
          f"[{t_low:+.2f}, {t_high:+.2f}], sign-flip interval [{s_low:+.2f}, {s_high:+.2f}], exact sign-flip p "
          f"{summary['sign_flip_p_two_sided']:.3f} (two-sided); DR at least as far in "
          f"{summary['dr_at_least_as_far']} of {len(seeds)} seeds")
    print(f"the 95% t interval leaves open a shortfall of DR of at most {100 * summary['largest_shortfall_share']:.1f}% "
          f"of the ideal network's mean distance")
    (out / "summary.json").write_text(json.dumps(summary, indent=2) + "\n", encoding="utf-8")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
