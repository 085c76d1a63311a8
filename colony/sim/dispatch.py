"""Which compilation of a kernel runs, serial or parallel: one rule for every batched path.

Each kernel of the core, and each population loop (:mod:`colony.learning.population`), has a
serial and a parallel compilation that give the same numbers bit for bit (every robot's
arithmetic is its own), so the choice changes only speed. The rule (:func:`kernel_threads`):
the serial one runs on a thread budget of one (:mod:`colony.threads`) and for work too small
to pay for a thread team (fewer than :data:`PARALLEL_THRESHOLD` robot-steps between two
meetings of the threads, or too few robots to cut into chunks); otherwise the parallel one
runs on the budget, its robots handed out in small chunks as threads free up
(:class:`launch`; a chunk holds at least :data:`MIN_CHUNK_STEPS` robot-steps), so a thread the
system deschedules does less work instead of holding up the others by half of it.

The rule holds no state, so threads that call kernels at once (the hardware env, the mock
colony) need no lock. It replaced a dispatcher that timed both variants and re-timed the
slower every 32 calls; ``docs/performance.md`` has the figures that chose between them, and
where each is ahead (the timing dispatcher at 1,000 robots beside other work, where it could
fall back to the serial kernel).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from colony import threads

__all__ = ["PARALLEL_THRESHOLD", "MIN_CHUNK_ROBOTS", "MIN_CHUNK_STEPS", "Dispatch", "kernel_threads", "launch"]

PARALLEL_THRESHOLD = 512
"""Robot-steps between two meetings of the threads below which the serial kernel runs: starting
threads costs more than the work."""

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
    """Runs ``serial(*args)`` or ``parallel(*args)`` for a swarm of ``n`` robots, as :func:`kernel_threads` says.

    Args:
        serial, parallel: two compilations of one kernel, giving the same results.
    """

    __slots__ = ("serial", "parallel")

    def __init__(self, serial: Callable[..., Any], parallel: Callable[..., Any]) -> None:
        self.serial = serial
        self.parallel = parallel

    def __call__(self, n: int, *args: Any) -> Any:
        count = kernel_threads(n)
        if count == 1:
            return self.serial(*args)
        with launch(n, count):
            return self.parallel(*args)

    def choice(self, n: int) -> str:
        """``'serial'`` or ``'parallel'``: what a call for ``n`` robots runs on this thread's budget."""
        return "serial" if kernel_threads(n) == 1 else "parallel"
