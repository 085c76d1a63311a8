"""Encode and decode rates of the wire protocol, and host CPU time per control cycle of a colony.

Usage::

    python benchmarks/bench_protocol.py [--cycles N] [--repeats R]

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
    args = parser.parse_args(argv)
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

    print(f"CAN encode     {_best_rate(can_encode, args.repeats):>10,.0f} frames/s  (Command)")
    print(f"CAN decode     {_best_rate(can_decode, args.repeats):>10,.0f} frames/s  (SensorLow/SensorHigh)")
    print(f"serial encode  {_best_rate(serial_encode, args.repeats):>10,.0f} frames/s  (SensorReport)")
    print(f"serial decode  {_best_rate(serial_decode, args.repeats):>10,.0f} frames/s  (SensorReport, streamed)")

    decoder, assembler = CanDecoder(ROBOTS), SensorAssembler(ROBOTS)
    saturated: dict = {}
    cycle_frames = [[encode_can(h) for r in reports for h in SensorReport(r.robot_id, seq, r.range_mm).halves()]
                    for seq in range(64)]
    samples = []
    for repeat in range(args.repeats):
        start = time.perf_counter()
        for cycle in range(n):
            seq = cycle & 63
            if seq == 0:  # the 64 precomputed cycles repeat; in a run the sequence numbers go on
                assembler = SensorAssembler(ROBOTS)
            for i, robot in enumerate(ROBOTS):
                encode_can(
                    Command(robot, seq, speeds[i], CommandFlags.ENABLE),
                    policy=OutOfRange.SATURATE, saturated=saturated,
                )
            published = 0
            for arbitration_id, data in cycle_frames[seq]:
                if assembler.push(decoder.decode(arbitration_id, data)) is not None:
                    published += 1
            if published != len(ROBOTS):
                raise RuntimeError(f"cycle {cycle} published {published} reports, expected {len(ROBOTS)}")
        samples.append((time.perf_counter() - start) / n * 1e6)
    best, median = min(samples), statistics.median(samples)
    print(
        f"control cycle  {best:>10.1f} us best, {median:.1f} us median of {args.repeats} x {n} cycles "
        f"(8 commands encoded, 16 frames decoded and assembled)"
    )
    print(f"bus time       {BUS_TIME_US:>10.1f} us at 1 Mbit/s (24 x 135 bits); host share {100 * best / BUS_TIME_US:.1f}% "
          f"(target < {TARGET_US:.0f} us, {'met' if best < TARGET_US else 'NOT met'})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
