"""Which compilation of a kernel runs: the serial one, or the parallel one when it has lately been faster.

Each kernel of the core has a serial and a parallel compilation that give the same numbers bit
for bit (every robot's arithmetic is its own). Small swarms and a thread budget of one
(:mod:`colony.threads`) always run serially. Otherwise the faster is chosen by measurement, per
kernel and swarm size (within a factor of two): quiet, two threads run a large swarm about
twice as fast as one; beside other work on the machine, a thread the system deschedules holds
up every parallel step, and the serial kernel can be the faster. The slower variant is timed
again every :data:`RECHECK` calls, so the choice follows the machine's load as it changes.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from typing import Any

from colony import threads

__all__ = ["PARALLEL_THRESHOLD", "RECHECK", "Dispatch"]

PARALLEL_THRESHOLD = 512
"""Swarms smaller than this always run the serial kernels: starting threads costs more than the work."""

RECHECK = 32
"""Calls between two timings of the variant not chosen."""


class Dispatch:
    """Runs ``serial(*args)`` or ``parallel(*args)`` for a swarm of ``n`` robots, whichever is faster.

    Args:
        serial, parallel: two compilations of one kernel, giving the same results.
        clock: seconds, monotonic (a parameter for tests).
    """

    __slots__ = ("serial", "parallel", "_clock", "_sizes", "_warm")

    def __init__(self, serial: Callable[..., Any], parallel: Callable[..., Any],
                 clock: Callable[[], float] = time.perf_counter) -> None:
        self.serial = serial
        self.parallel = parallel
        self._clock = clock
        # By size class (n.bit_length()): [seconds of a serial call, of a parallel call, calls since a recheck].
        self._sizes: dict[int, list[float]] = {}
        self._warm = [False, False]  # a variant's first call compiles or loads it, and is not timed

    def __call__(self, n: int, *args: Any) -> Any:
        if n < PARALLEL_THRESHOLD:
            return self.serial(*args)
        count = threads.parallel_threads()
        if count == 1:
            return self.serial(*args)
        state = self._sizes.setdefault(n.bit_length(), [math.nan, math.nan, 0.0])
        serial_s, parallel_s, since = state
        if math.isnan(serial_s) or math.isnan(parallel_s):
            pick = 0 if math.isnan(serial_s) else 1
        elif since >= RECHECK:
            pick, state[2] = int(serial_s <= parallel_s), 0.0
        else:
            pick, state[2] = int(parallel_s < serial_s), since + 1
        if not self._warm[pick]:
            self._warm[pick] = True
            return self._run(pick, count, args)
        start = self._clock()
        result = self._run(pick, count, args)
        elapsed = self._clock() - start
        # The variant chosen follows its timings smoothly; the other's estimate is replaced at each recheck.
        previous = state[pick]
        chosen = pick == int(parallel_s < serial_s)
        state[pick] = 0.5 * (previous + elapsed) if chosen and not math.isnan(previous) else elapsed
        return result

    def _run(self, pick: int, count: int, args: tuple) -> Any:
        if not pick:
            return self.serial(*args)
        with threads.numba_threads(count):
            return self.parallel(*args)

    def choice(self, n: int) -> str:
        """``'serial'`` or ``'parallel'``: what a call for ``n`` robots would run now (rechecks aside)."""
        if n < PARALLEL_THRESHOLD or threads.get_threads() == 1:
            return "serial"
        state = self._sizes.get(n.bit_length())
        if state is None or math.isnan(state[0]) or math.isnan(state[1]):
            return "parallel"
        return "serial" if state[0] <= state[1] else "parallel"
