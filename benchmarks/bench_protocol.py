"""Encode and decode rates of the wire protocol, and host CPU time per control cycle of a colony.

Usage::

    python benchmarks/bench_protocol.py [--cycles N] [--repeats R] [--neighbours K]

Each figure is measured quiet and beside K CPU-bound processes (default 1).

A control cycle of 8 robots is 8 commands built and encoded plus 16 classic-CAN sensor frames
decoded and assembled into 8 reports. Its bus time at 1 Mbit/s is 24 worst-case frames of 135
bits, 3.24 ms; the target is host CPU under 5% of that, 160 microseconds.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from collections.abc import Callable, Sequence

import numpy as np
from load import add_arguments, columns, neighbours, row

from firmware_protocol import (
    CanDecoder,
    Command,
    CommandFlags,
    OutOfRange,
    SensorAssembler,
    SensorReport,
    SerialDecoder,
    encode_can,
    encode_frame,
)

ROBOTS = tuple(range(1, 9))
BUS_TIME_US = 24 * 135 / 1.0  # 24 frames of 135 bits at 1 bit per microsecond
TARGET_US = 160.0  # 5% of the bus time, rounded down


def _best_rate(work: Callable[[], int], repeats: int) -> float:
    rates = []
    for _ in range(repeats):
        start = time.perf_counter()
        count = work()
        rates.append(count / (time.perf_counter() - start))
    return max(rates)


def main(argv: Sequence[str] | None = None) -> int:
    """Print the rates and the per-cycle CPU time; return 0."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--cycles", type=int, default=2000, help="control cycles per repeat")
    parser.add_argument("--repeats", type=int, default=5, help="repeats; the best is reported")
    add_arguments(parser)
    args = parser.parse_args(argv)
    k = args.neighbours
    rng = np.random.default_rng(0)
    speeds = rng.uniform(-300.0, 300.0, size=(len(ROBOTS), 2)).astype(np.float32)
    reports = [SensorReport(r, 7, rng.uniform(0.0, 4000.0, 7)) for r in ROBOTS]
    can_frames = [encode_can(half) for report in reports for half in report.halves()]
    commands = [Command(r, 7, speeds[i]) for i, r in enumerate(ROBOTS)]
    n = args.cycles

    def can_encode() -> int:
        for _ in range(n):
            for command in commands:
                encode_can(command)
        return n * len(commands)

    def can_decode() -> int:
        decoder = CanDecoder(ROBOTS)
        for _ in range(n):
            for arbitration_id, data in can_frames:
                decoder.decode(arbitration_id, data)
        return n * len(can_frames)

    def serial_encode() -> int:
        for _ in range(n):
            for report in reports:
                encode_frame(report)
        return n * len(reports)

    stream = b"".join(encode_frame(report, frame_seq=i) for i, report in enumerate(reports)) * 50

    def serial_decode() -> int:
        decoder = SerialDecoder(ROBOTS)
        frames = 0
        for _ in range(max(1, n // 50)):
            frames += len(decoder.feed(stream))
        return frames

    def both(work: Callable[[], int]) -> tuple[float, float | None]:
        quiet = _best_rate(work, args.repeats)
        if k == 0:
            return quiet, None
        with neighbours(k):
            return quiet, _best_rate(work, args.repeats)

    print(columns(k, width=30))
    print(row("CAN encode (Command)", *both(can_encode), "frames/s", width=30))
    print(row("CAN decode (SensorLow/High)", *both(can_decode), "frames/s", width=30))
    print(row("serial encode (SensorReport)", *both(serial_encode), "frames/s", width=30))
    print(row("serial decode (streamed)", *both(serial_decode), "frames/s", width=30))

    decoder = CanDecoder(ROBOTS)
    saturated: dict = {}
    cycle_frames = [[encode_can(h) for r in reports for h in SensorReport(r.robot_id, seq, r.range_mm).halves()]
                    for seq in range(64)]

    def control_cycles() -> list[float]:
        return [_cycle_us(decoder, cycle_frames, speeds, saturated, n) for _ in range(args.repeats)]

    samples = control_cycles()
    loaded_samples = None
    if k:
        with neighbours(k):
            loaded_samples = control_cycles()
    best, median = min(samples), statistics.median(samples)
    print(
        f"control cycle  {best:>10.1f} us best, {median:.1f} us median of {args.repeats} x {n} cycles "
        f"(8 commands encoded, 16 frames decoded and assembled)"
    )
    if loaded_samples:
        print(f"  beside {k} neighbour(s): {min(loaded_samples):.1f} us best, "
              f"{statistics.median(loaded_samples):.1f} us median")
    print(f"bus time       {BUS_TIME_US:>10.1f} us at 1 Mbit/s (24 x 135 bits); host share {100 * best / BUS_TIME_US:.1f}% "
          f"(target < {TARGET_US:.0f} us, {'met' if best < TARGET_US else 'NOT met'})")
    return 0


def _cycle_us(decoder, cycle_frames, speeds, saturated, n: int) -> float:
    """Microseconds per control cycle over ``n`` cycles: 8 commands encoded, 16 frames decoded and assembled."""
    assembler = SensorAssembler(ROBOTS)
    start = time.perf_counter()
    for cycle in range(n):
        seq = cycle & 63
        if seq == 0:  # the 64 precomputed cycles repeat; in a run the sequence numbers go on
            assembler = SensorAssembler(ROBOTS)
        for i, robot in enumerate(ROBOTS):
            encode_can(Command(robot, seq, speeds[i], CommandFlags.ENABLE), policy=OutOfRange.SATURATE,
                       saturated=saturated)
        published = 0
        for arbitration_id, data in cycle_frames[seq]:
            if assembler.push(decoder.decode(arbitration_id, data)) is not None:
                published += 1
        if published != len(ROBOTS):
            raise RuntimeError(f"cycle {cycle} published {published} reports, expected {len(ROBOTS)}")
    return (time.perf_counter() - start) / n * 1e6


if __name__ == "__main__":
    sys.exit(main())
