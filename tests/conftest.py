"""Shared test set-up: headless plotting, and a numba team of two threads on any machine.

numba sizes its team from ``NUMBA_NUM_THREADS`` when it is first imported; two threads even on a
one-core machine let the tests that compare serial and parallel kernels run everywhere.
"""

import os

os.environ.setdefault("MPLBACKEND", "Agg")
if (os.cpu_count() or 1) < 2:
    os.environ.setdefault("NUMBA_NUM_THREADS", "2")
