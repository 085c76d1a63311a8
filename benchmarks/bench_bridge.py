"""Hardware bridge speed: 8 mock robots (simulated physics) over virtual CAN and a pseudo-terminal.

Prints, per wire: the control rate held at 50 Hz with its cycle-time jitter and the host's CPU
time per cycle (main thread plus the link's receive thread; the mock robots' own threads are
not counted), and the unthrottled cycle rate.

Each figure is measured quiet and beside ``--neighbours`` CPU-bound processes (default 1).

Run: ``python benchmarks/bench_bridge.py`` (``--quick`` for a short run; ``--neighbours K``).
"""

from __future__ import annotations

import argparse
import os
import threading
import time

import numpy as np

from colony.control.controllers import RuleController
from colony.sim.robot import RobotSpec
from colony.hardware.calibration import Calibration
from colony.hardware.mock import serve, simulated_colony
from firmware_protocol.host.link import Link, LinkConfig
from load import add_arguments, neighbours

_TICK_S = 1.0 / os.sysconf("SC_CLK_TCK")


def _thread_cpu_s(native_id: int) -> float:
    """CPU time (user + system) of one thread of this process, s."""
    with open(f"/proc/self/task/{native_id}/stat") as handle:
        fields = handle.read().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) * _TICK_S


def _host_cpu_s() -> float:
    """CPU time of every thread that is not one of the mock robots' threads, s."""
    total = 0.0
    for thread in threading.enumerate():
        if thread.native_id is not None and not thread.name.startswith("mock-colony"):
            try:
                total += _thread_cpu_s(thread.native_id)
            except FileNotFoundError:
                pass
    return total


def run(wire: str, cycles: int, period_s: float | None) -> dict[str, float]:
    """Drive 8 mock robots with the rule controller for ``cycles`` cycles; returns the figures."""
    mock = simulated_colony("maze", seed=0)
    transport = serve(mock, wire)
    calibration = Calibration()
    rule = RuleController()
    spec = RobotSpec()
    try:
        with Link(transport, LinkConfig(period_s=period_s)) as link:
            link.start()
            speeds = np.zeros((8, 2))
            for _ in range(10):  # settle
                link.cycle(speeds)
            starts = np.empty(cycles)
            cpu0, wall0 = _host_cpu_s(), time.perf_counter()
            for k in range(cycles):
                result = link.cycle(calibration.speeds_to_mm_s(speeds))
                starts[k] = result.started_s
                observations = calibration.ranges_from_mm(result.ranges_mm, spec)
                fresh = result.fresh
                speeds = np.zeros((8, 2), dtype=np.float32)
                if fresh.any():
                    speeds[fresh] = rule.act(observations[fresh])
            wall = time.perf_counter() - wall0
            cpu = _host_cpu_s() - cpu0
            missing = link.counters.reports_missing
    finally:
        mock.stop()
    intervals = np.diff(starts)
    out = {"rate_hz": (cycles - 1) / (starts[-1] - starts[0]), "cpu_ms": 1e3 * cpu / cycles,
           "cpu_share": cpu / wall, "missing": missing}
    if period_s is not None:
        out.update(_jitter(intervals, period_s))
    return out


def sleep_loop_jitter(cycles: int, period_s: float = 0.02) -> dict[str, float]:
    """Jitter of a bare ``time.sleep`` loop on an absolute 50 Hz schedule: this machine's floor."""
    start = time.perf_counter()
    starts = np.empty(cycles)
    for k in range(cycles):
        target = start + k * period_s
        while (now := time.perf_counter()) < target:
            time.sleep(target - now)
        starts[k] = time.perf_counter()
    return _jitter(np.diff(starts), period_s)


def _jitter(intervals: np.ndarray, period_s: float) -> dict[str, float]:
    """Cycle-time jitter: spread of the start-to-start intervals and percentiles of |interval - period|, ms."""
    deviation = 1e3 * np.abs(intervals - period_s)
    return {"std_ms": 1e3 * float(np.std(intervals)), "p50_ms": float(np.percentile(deviation, 50)),
            "p90_ms": float(np.percentile(deviation, 90)), "p99_ms": float(np.percentile(deviation, 99)),
            "max_ms": float(deviation.max())}


def _format(j: dict[str, float]) -> str:
    return (f"jitter |interval - 20 ms| p50 {j['p50_ms']:.2f} ms, p90 {j['p90_ms']:.2f}, p99 {j['p99_ms']:.2f}, "
            f"max {j['max_ms']:.2f}; std {j['std_ms']:.2f} ms")


def _loaded(count: int, measure):
    """(quiet, loaded) results of ``measure()``; loaded is None without neighbours."""
    quiet = measure()
    if count == 0:
        return quiet, None
    with neighbours(count):
        return quiet, measure()


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="short runs")
    add_arguments(parser)
    args = parser.parse_args(argv)
    k = args.neighbours
    held = 150 if args.quick else 1000
    free = 300 if args.quick else 3000
    print(f"8 mock robots, maze physics; {held} cycles at 50 Hz, {free} unthrottled "
          f"(host CPU from /proc, {_TICK_S * 1e3:.0f} ms resolution per thread); "
          f"load average {os.getloadavg()[0]:.1f}; loaded = beside {k} CPU-bound process(es)\n")
    quiet, loaded = _loaded(k, lambda: sleep_loop_jitter(held))
    print(f"platform floor, bare sleep loop at 50 Hz, quiet : {_format(quiet)}")
    if loaded is not None:
        print(f"platform floor, bare sleep loop at 50 Hz, loaded: {_format(loaded)}")
    for wire, label in (("can", "virtual CAN (python-can)"), ("serial", "pseudo-terminal serial")):
        print(f"{label}")
        paced = _loaded(k, lambda: run(wire, held, 0.02))
        fast = _loaded(k, lambda: run(wire, free, None))
        for name, p, f in (("quiet", paced[0], fast[0]), ("loaded", paced[1], fast[1])):
            if p is None or f is None:
                continue
            print(f"  {name:<6} 50 Hz: held {p['rate_hz']:.2f} Hz; {_format(p)}")
            print(f"         host CPU {p['cpu_ms']:.3f} ms/cycle = {100 * p['cpu_share']:.1f}% of one core; "
                  f"missing reports {p['missing']}")
            print(f"         unthrottled: {f['rate_hz']:.0f} cycles/s; host CPU {f['cpu_ms']:.3f} ms/cycle; "
                  f"missing reports {f['missing']}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
