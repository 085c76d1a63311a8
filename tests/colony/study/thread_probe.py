"""A task body that reports the threads it ran with, for the runner's thread-budget test (importable by workers)."""

import os


def probe(settings, seed):
    import numba

    import colony

    return {"seed": seed, "pid": os.getpid(), "budget": colony.get_threads(),
            "team": int(numba.config.NUMBA_NUM_THREADS), "omp": os.environ.get("OMP_NUM_THREADS"),
            "openblas": os.environ.get("OPENBLAS_NUM_THREADS")}
