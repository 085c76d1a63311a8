"""Put on PYTHONPATH of a study run (its workers inherit it) by the Ctrl-C tests: every task after seed 0
finishes its work and then waits for ever, so the run outlasts any signals sent once seed 0's file is
written, however loaded the machine: by construction, not by timing."""

import os

if os.environ.get("COLONY_TEST_HOLD") == "1":
    import threading

    from colony.study import replicate

    _run_task = replicate.run_task

    def run_task(config, seed):
        result = _run_task(config, seed)
        if seed != 0:
            threading.Event().wait()  # until the process is stopped
        return result

    replicate.run_task = run_task
