"""A task body that reports the threads it ran with, for the runner's thread-budget test (importable by workers)."""

import os


def probe(settings, seed):
    import numba

    import colony

    return {"seed": seed, "pid": os.getpid(), "budget": colony.get_threads(),
            "team": int(numba.config.NUMBA_NUM_THREADS), "omp": os.environ.get("OMP_NUM_THREADS"),
            "openblas": os.environ.get("OPENBLAS_NUM_THREADS")}


def fail_on_seed_zero(settings, seed):
    """A task body that fails for seed 0 and takes its time for the others."""
    import time

    if seed == 0:
        raise ValueError("seed 0 fails on purpose")
    time.sleep(0.5)
    return {"seed": seed}
