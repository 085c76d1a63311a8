"""``colony calibrate``: fit a robot model to a calibration recording (``collect_from_robots.py --routine calibrate``).

Fits each robot and all of them pooled (:mod:`colony.hardware.model_fit`), writes the pooled model
with every parameter's standard error to ``--out`` (TOML, what ``--robot-model`` takes) with its
latency in simulator steps (``--step-s``, default 0.1 s), the same at the recording's control
period to ``NAME.control.toml`` and each robot's own to ``NAME.robot-N.toml`` (both for the mock
robots and ``colony gap``, which run at that period); each file says the period its latency counts
(``period_s``), which whatever loads it converts to its own step. It prints a fit report and draws
the residuals beside it (``NAME.residuals.png``).
"""

from __future__ import annotations

import argparse
import math
from pathlib import Path
from typing import Any

import numpy as np

from colony.commands.arguments import check_new_output, positive_number
from colony.errors import ConfigError

__all__ = ["add_parser", "run", "records_of", "output_paths", "robot_path", "report_lines", "at_step"]


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("calibrate", help="fit a robot model (actuators, wheel base, sensors) to a calibration recording")
    p.add_argument("recording", help="recording of collect_from_robots.py --routine calibrate (.cds)")
    p.add_argument("--map", default=None, metavar="ARENA",
                   help="the arena the routine ran in: a built-in name (bench) or an arena file (default: the one "
                        "the recording names)")
    p.add_argument("--out", required=True, help="model file to write (.toml); the residual plot goes beside it")
    p.add_argument("--step-s", type=positive_number, default=None,
                   help="the simulator step --out's latency counts, s: the simulator's, where colony evolve, the "
                        "study and the envs run the model (default: 0.1 s, RobotSpec.dt); NAME.control.toml beside it "
                        "counts the recording's control period, for the mock robots and colony gap")
    p.add_argument("--force", action="store_true", help="replace an existing --out (default: refuse it)")
    p.set_defaults(run=run)


def records_of(dataset: Any) -> tuple[list[Any], float, float]:
    """Per-robot :class:`~colony.hardware.model_fit.RobotRecord` of a calibration recording, its period and cell size."""
    from colony.hardware.model_fit import RobotRecord

    meta = dataset.metadata
    routine = meta.get("routine")
    if not isinstance(routine, dict) or dataset.odometry is None:
        raise ConfigError("this recording is not of the calibration routine (no 'routine' in its metadata, or no "
                          "odometry); record one with collect_from_robots.py --routine calibrate")
    period = float(meta.get("control_period_s") or routine["period_s"])
    cell_mm = float(meta.get("cell_mm", 100.0))
    total = max(s["first_step"] + s["steps"] for s in routine["segments"])
    kinds = np.full(total + 1, "rest", dtype=object)
    for segment in routine["segments"]:
        kinds[segment["first_step"]:segment["first_step"] + segment["steps"]] = segment["kind"]
    records = []
    for robot in np.unique(dataset.robot):
        rows = np.flatnonzero(dataset.robot == robot)
        rows = rows[np.argsort(dataset.step[rows], kind="stable")]
        steps = dataset.step[rows]
        if len(steps) < 2 or np.any(np.diff(steps) != 1) or steps[0] != 0:
            raise ConfigError(f"robot {int(robot)}: its rows are not one run from step 0 without gaps; record the "
                              "routine again (was the recording cut or merged?)")
        kind = np.where(steps < len(kinds), kinds[np.minimum(steps, len(kinds) - 1)], "rest").astype(str)
        records.append(RobotRecord(int(robot), dataset.actions[rows].astype(np.float64), dataset.odometry[rows],
                                   dataset.observations[rows].astype(np.float64), dataset.valid[rows], kind, period,
                                   cell_mm))
    return records, period, cell_mm


def _shown(value: Any, error: Any) -> str:
    if isinstance(value, (list, tuple)):
        if not value:
            return "none (readings are the true distance)"
        errors = error if isinstance(error, (list, tuple)) else [error] * len(value)
        return ", ".join(_shown(v, e) for v, e in zip(value, errors))
    if value is None:
        return "the drawing's"
    if isinstance(value, (int, np.integer)) and not isinstance(value, bool):
        return f"{value}"
    if not math.isfinite(float(value)):
        return f"{value}"
    if not error:
        return f"{value:.4g}"
    return f"{value:.4g} ± {float(error):.2g}"


def report_lines(label: str, fit: Any) -> list[str]:
    """A fit's report: its residuals, each parameter with its standard error, and what was not measured."""
    from colony.sim.robot_model import GROUPS

    lines = [f"{label}: odometry rms {fit.rms['odometry']:.3g} cells/s over {fit.samples['odometry']} wheel-cycles, "
             f"ranges rms {fit.rms['readings']:.3g} cells over {fit.samples['readings']} readings"]
    model, errors = fit.model.mean, fit.model.standard_error
    for names in GROUPS.values():
        for name in names:
            error = errors.get(name, 0.0) if name != "response_distance_wu" else [0.0] * len(model.response_distance_wu)
            lines.append(f"  {name:>22} = {_shown(getattr(model, name), error)}")
    lines += [f"  note: {note}" for note in fit.notes]
    return lines


def _plot(path: Path, fits: dict[str, Any]) -> None:
    from matplotlib.figure import Figure

    from colony.files import atomic_output

    figure = Figure(figsize=(10.0, 3.4), layout="constrained")
    odometry, readings, curve = figure.subplots(1, 3)
    for label, fit in fits.items():
        r = fit.residuals
        odometry.hist(r["odometry"], bins=60, histtype="step", label=label)
        readings.hist(r["readings"], bins=60, histtype="step", label=label)
        curve.plot(r["distance"], r["readings"], ".", markersize=1.5, label=label)
    odometry.set_xlabel("wheel speed residual, cells/s")
    odometry.set_ylabel("wheel-cycles")
    readings.set_xlabel("range residual, cells")
    readings.set_ylabel("readings")
    curve.set_xlabel("true distance, cells")
    curve.set_ylabel("range residual, cells")
    odometry.legend(fontsize="x-small")
    figure.suptitle("colony calibrate: residuals (model minus measured)")
    with atomic_output(path) as aside:
        figure.savefig(aside, dpi=110)


def output_paths(out: str) -> dict[str, Path]:
    """What ``colony calibrate --out OUT`` writes: the pooled model, the report, the plot (robot files beside)."""
    model = Path(out)
    stem = model.with_suffix("") if model.suffix == ".toml" else model
    return {"model": model, "control": stem.with_name(stem.name + ".control.toml"),
            "report": stem.with_name(stem.name + ".fit.json"), "plot": stem.with_name(stem.name + ".residuals.png")}


def at_step(model: Any, period_s: float, step_s: float) -> Any:
    """``model`` (a RobotModelDistribution) with its latency counted in steps of ``step_s`` instead of
    ``period_s``, and saying so (``period_s``): :meth:`~colony.sim.robot_model.RobotModel.at_step`, rounded to
    the latency a coarser step can hold; everything else is in seconds or units."""
    from colony.sim.robot_model import RobotModelDistribution

    return RobotModelDistribution(model.mean.replace(period_s=period_s), model.standard_error).at_step(step_s)


def robot_path(out: str, robot_id: int) -> Path:
    """Robot ``robot_id``'s own model file beside ``--out``: ``NAME.robot-3.toml``."""
    model = Path(out)
    stem = model.with_suffix("") if model.suffix == ".toml" else model
    return stem.with_name(f"{stem.name}.robot-{robot_id}.toml")


def run(args: argparse.Namespace) -> int:
    import json

    from colony.files import write_text
    from colony.hardware.arena import Arena, load_arena
    from colony.hardware.model_fit import fit_robot
    from colony.learning.dataset import load_dataset
    from colony.sim.robot import RobotSpec
    from colony.sim.robot_model import latency_at

    paths = output_paths(args.out)
    check_new_output(paths["model"], force=args.force, inputs=[args.recording])
    dataset = load_dataset(args.recording)
    records, period, cell_mm = records_of(dataset)
    step_s = args.step_s if args.step_s is not None else RobotSpec().dt
    try:
        latency_at(0, period, step_s)
    except ConfigError:
        raise ConfigError(f"--step-s {step_s:g} is neither a whole multiple nor a whole fraction of the recording's "
                          f"{period:g} s control period, so a latency in its cycles has no count of steps; give "
                          f"--step-s {period * max(1, round(step_s / period)):g} (or leave it out for 0.1 s)") from None
    arena = load_arena(args.map) if args.map is not None else Arena.from_json(dataset.metadata.get("arena"),
                                                                             "the recording's arena")
    spec = RobotSpec(dt=period)
    fits = {r.robot_id: fit_robot([r], arena, spec) for r in records}
    pooled = fit_robot(records, arena, spec) if len(records) > 1 else next(iter(fits.values()))
    print(f"colony calibrate: {len(records)} robots, {len(records[0].commands)} cycles each at {period:g} s, "
          f"arena {arena.name}, {cell_mm:g} mm cells; latencies in cycles of {period:g} s")
    for robot, fit in fits.items():
        print("\n".join(report_lines(f"robot {robot}", fit)))
    if len(records) > 1:
        print("\n".join(report_lines("pooled", pooled)))
    simulator = at_step(pooled.model, period, step_s)
    simulator.save(paths["model"])
    pooled.model.save(paths["control"])
    for robot, fit in fits.items():
        fit.model.save(robot_path(args.out, robot))
    summary = {"recording": str(args.recording), "arena": arena.name, "period_s": period, "cell_mm": cell_mm,
               "model": {"file": str(paths["model"]), "step_s": step_s},
               "control_model": {"file": str(paths["control"]), "step_s": period},
               "robots": {str(robot): {"rms": fit.rms, "samples": fit.samples, "notes": list(fit.notes),
                                       "model": str(robot_path(args.out, robot))} for robot, fit in fits.items()},
               "pooled": {"rms": pooled.rms, "samples": pooled.samples, "notes": list(pooled.notes)}}
    write_text(paths["report"], json.dumps(summary, indent=2) + "\n")
    _plot(paths["plot"], {**{f"robot {k}": v for k, v in fits.items()}, **({"pooled": pooled} if len(records) > 1 else {})})
    print(f"colony calibrate: pooled model in {paths['model']} (latency in {step_s:g} s simulator steps: "
          f"{simulator.mean.latency_cycles}), and at the {period:g} s control period "
          f"in {paths['control']} (each robot's: {robot_path(args.out, records[0].robot_id).name}, ...); report in "
          f"{paths['report']}, residual plots in {paths['plot']}")
    return 0
