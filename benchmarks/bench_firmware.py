"""The robots' C firmware: its reply time per command, and the mock colony running it beside the Python firmware.

Prints, quiet and beside ``--neighbours`` CPU-bound processes (default 1):

- the C firmware's own handling of one command (frame in, report and odometry handed to the
  HAL), compiled with -O2 on this machine: the fastest of 30 batches of 1000 commands, so the
  figure is the code's work, not the scheduler's; from tests/firmware_protocol/c/firmware_harness.c;
- 8 mock robots over virtual CAN and a pseudo-terminal, with the Python firmware and with the C
  firmware (through ctypes): the unthrottled cycle rate, and at 50 Hz the reply time of a cycle
  (commands out to the last report in, ``CycleResult.elapsed_s``) at p50 and p99.

Run: ``python benchmarks/bench_firmware.py`` (``--quick`` for short runs; ``--neighbours K``;
``--commands-only`` for the per-command figures alone).
"""

from __future__ import annotations

import argparse
import re
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

from firmware_protocol.host.link import Link, LinkConfig
from firmware_protocol.mock import MockColony
from firmware_protocol.mock.c_library import C_DIR, WARNINGS, load_library, build_library
from load import add_arguments, columns, neighbours, quiet_and_loaded, row

ROOT = Path(__file__).resolve().parents[1]
HARNESS = ROOT / "tests" / "firmware_protocol" / "c" / "firmware_harness.c"
sys.path.insert(0, str(ROOT / "tests" / "firmware_protocol"))

from constant_physics import ConstantPhysics  # noqa: E402 - the tests' fixed-range physics
from wires import open_wire  # noqa: E402


def build_harness(folder: Path) -> Path:
    compiler = shutil.which("cc") or shutil.which("gcc")
    if compiler is None:
        raise SystemExit("bench_firmware needs a C compiler (cc or gcc)")
    binary = folder / "harness"
    subprocess.run([compiler, *WARNINGS, "-O2", f"-I{C_DIR}", str(HARNESS), str(C_DIR / "colony_firmware.c"),
                    str(C_DIR / "colony_auth.c"), str(C_DIR / "colony_protocol.c"), "-o", str(binary)], check=True)
    return binary


def command_ns(binary: Path, wire: str) -> float:
    out = subprocess.run([str(binary), "100", "1"], capture_output=True, text=True, check=True).stdout
    return float(re.search(rf"ns_per_command {wire} (\d+)", out).group(1))


def colony_run(firmware: str, wire: str, cycles: int, period_s: float | None) -> dict[str, float]:
    mock = MockColony(ConstantPhysics(dt_s=0.02), watchdog_s=2.0, firmware=firmware)
    link = Link(open_wire(wire, mock), LinkConfig(period_s=period_s, deadline_s=0.015 if period_s else 0.05))
    with mock, link:
        link.start()
        speeds = np.full((8, 2), 40.0)
        for _ in range(10):
            link.cycle(speeds)
        elapsed = np.empty(cycles)
        starts = np.empty(cycles)
        for k in range(cycles):
            result = link.cycle(speeds)
            elapsed[k], starts[k] = result.elapsed_s, result.started_s
        missing = link.counters.reports_missing
    return {"rate": (cycles - 1) / (starts[-1] - starts[0]), "p50_ms": 1e3 * float(np.percentile(elapsed, 50)),
            "p99_ms": 1e3 * float(np.percentile(elapsed, 99)), "missing": missing}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="short runs")
    parser.add_argument("--commands-only", action="store_true", help="only the C firmware's per-command handling time")
    add_arguments(parser)
    args = parser.parse_args(argv)
    count = args.neighbours
    paced, free = (100, 300) if args.quick else (500, 2000)
    with tempfile.TemporaryDirectory() as folder:
        binary = build_harness(Path(folder))
        load_library(build_library(Path(folder) / "library"))
        print("C firmware, one command handled (decode, obey, report, odometry), fastest batch of 1000, -O2")
        print(columns(count))
        for wire in ("can", "serial"):
            quiet, loaded = quiet_and_loaded(lambda: command_ns(binary, wire), count)
            print(row(f"{wire}", quiet, loaded, "ns"))
        if args.commands_only:
            return 0
        print()
        print(f"8 mock robots (fixed ranges), {free} cycles unthrottled, {paced} at 50 Hz")
        print(columns(count))
        for wire in ("can", "serial"):
            for firmware in ("python", "c"):
                figures = {}
                for name, load in (("quiet", 0), ("loaded", count)):
                    if name == "loaded" and count == 0:
                        continue
                    with neighbours(load):
                        fast = colony_run(firmware, wire, free, None)
                        held = colony_run(firmware, wire, paced, 0.02)
                    figures[name] = (fast, held)
                quiet, loaded = figures["quiet"], figures.get("loaded")
                label = f"{wire}, {firmware} firmware"
                print(row(f"{label}: unthrottled", quiet[0]["rate"], loaded and loaded[0]["rate"], "cycles/s"))
                for key in ("p50_ms", "p99_ms"):
                    print(row(f"{label}: reply {key[:3]}", quiet[1][key], loaded and loaded[1][key], "ms at 50 Hz",
                              spec=".2f"))
                missing = [figures[n][1]["missing"] for n in figures]
                print(f"  {'':<38} missing reports at 50 Hz: {', '.join(map(str, missing))}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
