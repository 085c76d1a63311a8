"""MCAP export and live-view speed: what --to mcap costs per recorded row, and --live per control cycle.

Prints, quiet and beside ``--neighbours`` CPU-bound processes: ``colony export --to mcap`` of a
simulated recording of 8 robots (rows and messages per second, both schemas), and the host time
one live step of 8 robots takes (all channels, a server with no client, and with an MCAP file
alongside), against the 20 ms of a 50 Hz control period.

Run: ``python benchmarks/bench_logs.py`` (``--quick`` for a short run; ``--neighbours K``).
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

import numpy as np

from colony import load_dataset
from colony.cli import main as colony_main
from colony.export.mcap_file import write_mcap
from colony.logs.live import LiveView, SimulatorLive, simulator_scene
from colony.sim.robot import RobotSpec
from colony.sim.worldgen import make_world
from load import add_arguments, quiet_and_loaded

ROBOTS = 8


def _export(path: Path, schema: str, out: Path) -> tuple[float, int, int]:
    """(rows/s, rows, messages) of one export."""
    data = load_dataset(path)
    start = time.perf_counter()
    messages = write_mcap(data, out, schema=schema)
    return len(data) / (time.perf_counter() - start), len(data), messages


def _live_step_ms(steps: int, mcap: Path | None) -> float:
    """Median host time of one live step of ROBOTS robots, ms."""
    world = make_world("maze", 20, seed=0)
    rng = np.random.default_rng(0)
    with LiveView(simulator_scene(world, ROBOTS, RobotSpec()), port=0, mcap=mcap, overwrite=True) as view:
        live = SimulatorLive(view, speed=None)
        times = []
        for step in range(steps):
            readings = rng.uniform(0, 5, (ROBOTS, 7)).astype(np.float32)
            actions, poses = rng.uniform(-2, 2, (ROBOTS, 2)), rng.uniform(1, 19, (ROBOTS, 3))
            start = time.perf_counter()
            live.log_step(step, readings, actions, poses)
            times.append(time.perf_counter() - start)
    return float(np.median(times)) * 1e3


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--quick", action="store_true", help="a short run (default: full)")
    add_arguments(parser)
    args = parser.parse_args()
    steps = 200 if args.quick else 1000
    with tempfile.TemporaryDirectory() as folder:
        recording = Path(folder) / "run.cds"
        colony_main(["record", "--robots", str(ROBOTS), "--steps", str(steps), "--size", "20", "--out", str(recording)])
        print(f"colony export --to mcap, {ROBOTS} robots x {steps} steps ({ROBOTS * steps} rows), quiet / "
              f"beside {args.neighbours} CPU-bound process(es):")
        for schema in ("foxglove", "ros2"):
            out = Path(folder) / f"run-{schema}.mcap"
            rows = quiet_and_loaded(lambda: _export(recording, schema, out)[0], args.neighbours)
            _, count, messages = _export(recording, schema, out)
            loaded = f"{rows[1]:,.0f}" if rows[1] is not None else "-"
            print(f"  {schema:8}  {rows[0]:,.0f} / {loaded} rows/s  ({messages / count:.3f} messages a row, "
                  f"{out.stat().st_size / count:.0f} bytes a row)")
        print(f"live view, one step of {ROBOTS} robots (all channels, no client), median, quiet / loaded:")
        for label, mcap in (("server only", None), ("server + MCAP file", Path(folder) / "live.mcap")):
            ms = quiet_and_loaded(lambda: _live_step_ms(steps, mcap), args.neighbours)
            loaded = f"{ms[1]:.3f}" if ms[1] is not None else "-"
            print(f"  {label:18}  {ms[0]:.3f} / {loaded} ms  ({100 * ms[0] / 20:.1f}% of a 50 Hz period, quiet)")


if __name__ == "__main__":
    main()
