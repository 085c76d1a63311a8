"""Which compilation of a kernel runs, serial or parallel: one rule for every batched path.

Each kernel of the core, and each population loop (:mod:`colony.learning.population`), has a
serial and a parallel compilation that give the same numbers bit for bit (every robot's
arithmetic is its own), so the choice changes only speed. The rule, by the work between two
meetings of the threads (robots x the steps between barriers):

* below :data:`PARALLEL_THRESHOLD` robot-steps, on fewer than 32 robots, or on a thread budget of
  one (:mod:`colony.threads`): the serial kernel (:func:`kernel_threads`);
* from :data:`SURE_THRESHOLD` robot-steps (milliseconds of work, longer than a scheduler's time
  slice): the parallel kernel, untimed; a thread the system deschedules then costs a share of
  the work, not the whole of it;
* between the two (the core at about 1,000 robots, a step of a fraction of a millisecond): the
  faster of the two as lately timed, per swarm size within a factor of two, the slower timed
  again every :data:`RECHECK` calls. Quiet, two threads are faster there; beside other work a
  thread descheduled while it holds a chunk stops the step for a whole time slice, and the
  serial kernel is faster. No fixed rule can see which (``docs/performance.md``).

A parallel kernel hands its robots out in small chunks as threads free up (:class:`launch`; a
chunk holds at least :data:`MIN_CHUNK_STEPS` robot-steps). The timings are kept per
:class:`Dispatch` under a lock, so threads that call kernels at once (the hardware env, the
mock colony) share them safely.
"""

from __future__ import annotations

import math
import threading
import time
from collections.abc import Callable
from typing import Any

from colony import threads

__all__ = ["PARALLEL_THRESHOLD", "SURE_THRESHOLD", "RECHECK", "MIN_CHUNK_ROBOTS", "MIN_CHUNK_STEPS", "Dispatch",
           "kernel_threads", "launch"]

PARALLEL_THRESHOLD = 512
"""Robot-steps between two meetings of the threads below which the serial kernel runs: starting
threads costs more than the work."""

SURE_THRESHOLD = 65_536
"""Robot-steps between two meetings of the threads from which the parallel kernel runs untimed."""

RECHECK = 32
"""Calls between two timings of the variant not chosen, in the timed band."""

MIN_CHUNK_ROBOTS = 8
"""Fewest robots in a chunk of work handed to a thread; a parallel run needs four chunks at least."""

MIN_CHUNK_STEPS = 64
"""Fewest robot-steps in a chunk: handing a thread a chunk costs about a microsecond, as much as a few
dozen robots' sensing, so the core's one-step kernels take chunks of 64 robots (a 1,000-robot swarm
in 16 chunks) while population evaluation's 1,000-step runs take them of 8."""

_CHUNKS_PER_THREAD = 32
"""Chunks per thread of a large swarm: a descheduled thread holds up the others by 1/32 of its share."""


def kernel_threads(robots: int, steps: int = 1) -> int:
    """Threads for a kernel over ``robots`` robots whose threads meet after every ``steps`` steps; 1: serial."""
    if robots * steps < PARALLEL_THRESHOLD or robots < 4 * MIN_CHUNK_ROBOTS:
        return 1
    return threads.parallel_threads()


class launch:
    """Run the block's parallel kernels over ``robots`` robots on ``count`` threads, in small dynamic chunks.

    A chunk is at least :data:`MIN_CHUNK_ROBOTS` robots and :data:`MIN_CHUNK_STEPS` robot-steps
    (the kernels' threads meet after every ``steps`` steps), and at most a 1/32 share of a thread's.

    numba's chunk size (per calling thread) is set back after the block. A class, as
    :class:`colony.threads.numba_threads` is: it is entered around every parallel kernel call.
    """

    __slots__ = ("chunk", "_team", "_restore")

    def __init__(self, robots: int, count: int, steps: int = 1) -> None:
        self.chunk = max(MIN_CHUNK_ROBOTS, -(-MIN_CHUNK_STEPS // max(int(steps), 1)),
                         robots // (max(count, 1) * _CHUNKS_PER_THREAD))
        self._team = threads.numba_threads(count)
        self._restore = 0

    def __enter__(self) -> None:
        import numba

        self._team.__enter__()
        self._restore = numba.set_parallel_chunksize(self.chunk)

    def __exit__(self, *exc: object) -> None:
        import numba

        numba.set_parallel_chunksize(self._restore)
        self._team.__exit__(*exc)


class Dispatch:
    """Runs ``serial(*args)`` or ``parallel(*args)`` over ``n`` robots, as the module's rule says.

    Args:
        serial, parallel: two compilations of one kernel, giving the same results.
        clock: seconds, monotonic (a parameter for tests).
    """

    __slots__ = ("serial", "parallel", "_clock", "_lock", "_sizes", "_warm")

    def __init__(self, serial: Callable[..., Any], parallel: Callable[..., Any],
                 clock: Callable[[], float] = time.perf_counter) -> None:
        self.serial = serial
        self.parallel = parallel
        self._clock = clock
        self._lock = threading.Lock()
        # By (size class n.bit_length(), threads): [seconds of a serial call, of a parallel call, calls since a recheck].
        self._sizes: dict[tuple[int, int], list[float]] = {}
        self._warm = [False, False]  # a variant's first call compiles or loads it, and is not timed

    def __call__(self, n: int, *args: Any, steps: int = 1) -> Any:
        """The kernel over ``n`` robots whose threads meet after every ``steps`` steps."""
        count = kernel_threads(n, steps)
        if count == 1:
            return self.serial(*args)
        if n * steps >= SURE_THRESHOLD:
            return self._run(1, n, count, steps, args)
        key = (n.bit_length(), count)
        with self._lock:
            state = self._sizes.setdefault(key, [math.nan, math.nan, 0.0])
            serial_s, parallel_s, since = state
            if math.isnan(parallel_s) or math.isnan(serial_s):
                pick, recheck = int(math.isnan(parallel_s)), True  # each variant timed once, parallel first
            elif since >= RECHECK:
                pick, recheck, state[2] = int(serial_s <= parallel_s), True, 0.0
            else:
                pick, recheck, state[2] = int(parallel_s < serial_s), False, since + 1
            warm = self._warm[pick]
            self._warm[pick] = True
        if not warm:
            return self._run(pick, n, count, steps, args)
        start = self._clock()
        result = self._run(pick, n, count, steps, args)
        elapsed = self._clock() - start
        with self._lock:  # the chosen variant's time follows its calls smoothly; a recheck replaces the other's
            previous = state[pick]
            state[pick] = elapsed if recheck or math.isnan(previous) else 0.5 * (previous + elapsed)
        return result

    def _run(self, pick: int, n: int, count: int, steps: int, args: tuple) -> Any:
        if not pick:
            return self.serial(*args)
        with launch(n, count, steps):
            return self.parallel(*args)

    def choice(self, n: int, steps: int = 1) -> str:
        """``'serial'`` or ``'parallel'``: what a call for ``n`` robots would run now (rechecks aside)."""
        count = kernel_threads(n, steps)
        if count == 1:
            return "serial"
        with self._lock:
            state = self._sizes.get((n.bit_length(), count))
        if n * steps >= SURE_THRESHOLD or state is None or math.isnan(state[0]) or math.isnan(state[1]):
            return "parallel"
        return "serial" if state[0] <= state[1] else "parallel"
