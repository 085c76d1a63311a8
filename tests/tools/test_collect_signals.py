"""The collection tool under signals and kills: exit codes, what is left on disk, the robots stopped."""

import os
import re
import signal
import time

import numpy as np
import pytest
from tool_runs import eventually, number, partial_files, run_interrupted_at, start_tool, wait_for_rows

from colony import load_dataset
from colony.hardware.mock import simulated_colony
from tools.collect_from_robots import main


@pytest.mark.parametrize(("sig", "status"), [(signal.SIGINT, 130), (signal.SIGTERM, 143)])
def test_interrupted_run_leaves_a_complete_file_and_stopped_motors(sig, status, tmp_path):
    proc, out = start_tool(tmp_path, "--mock", "serial")
    wait_for_rows(proc, out, 80)
    proc.send_signal(sig)
    printed, err = proc.communicate(timeout=30)
    assert proc.returncode == status, err
    assert "robots stopped" in err and partial_files(out) == []
    data = load_dataset(out)
    assert data.metadata["complete"] is True and len(data) >= 80 and len(data) % 8 == 0
    assert f"{data.valid.sum()} of {len(data)} rows valid" in printed  # the summary, as after a run to its end


def test_more_signals_while_the_run_ends_change_nothing(tmp_path):
    proc, out = start_tool(tmp_path, "--mock", "can")
    wait_for_rows(proc, out, 80)
    proc.send_signal(signal.SIGTERM)
    while proc.poll() is None:  # an impatient user: signal after signal until the process is gone
        proc.send_signal(signal.SIGTERM)
        time.sleep(0.01)
    _, err = proc.communicate(timeout=30)
    assert proc.returncode == 143, err
    assert "robots stopped" in err and "Traceback" not in err
    assert load_dataset(out).metadata["complete"] is True


# Modules the tool loads as it starts, from its first standard-library import to its own last.
# numpy's exceptions load inside its compiled core's initialisation; numba._devicearray (and
# datetime, inside numpy's core) is a C extension whose import_array() turns an exception raised
# while it loads into an ImportError, which a handler raising KeyboardInterrupt never sees.
@pytest.mark.parametrize(
    "module", ["argparse", "datetime", "numpy._core._exceptions", "numba._devicearray", "can", "collect_run"]
)
def test_ctrl_c_while_the_modules_load_is_a_message_not_a_traceback(module, tmp_path):
    out = tmp_path / "x.cds"
    run = run_interrupted_at(module, "--mock", "can", "--steps", "5", "--out", str(out))
    assert run.returncode == 130, run.stderr
    assert "interrupted while starting" in run.stderr and "nothing written" in run.stderr
    assert "Traceback" not in run.stderr
    assert not out.exists() and partial_files(out) == []


def test_a_signal_during_the_clean_up_waits_until_the_robots_are_stopped(tmp_path, monkeypatch, capsys):
    from firmware_protocol.host.link import Link

    stopped, stop = [], Link.stop

    def stop_after_a_signal(link):
        os.kill(os.getpid(), signal.SIGTERM)  # a Ctrl-C or SIGTERM as the clean-up begins
        stop(link)
        stopped.append(link.transport.closed)

    monkeypatch.setattr(Link, "stop", stop_after_a_signal)
    out = tmp_path / "x.cds"
    assert main(["--mock", "can", "--steps", "5", "--out", str(out), "--quiet"]) == 143
    assert stopped[0] is True and f"robots stopped, {out} written" in capsys.readouterr().err
    assert load_dataset(out).metadata["complete"] is True and len(load_dataset(out)) == 40


def test_an_interrupt_before_the_robots_answer_says_the_file_was_not_written(tmp_path, monkeypatch, capsys):
    from firmware_protocol.host.link import Link

    def interrupted(link):
        raise KeyboardInterrupt

    monkeypatch.setattr(Link, "start", interrupted)
    out = tmp_path / "x.cds"
    assert main(["--mock", "can", "--steps", "5", "--out", str(out), "--quiet"]) == 130
    assert f"{out} not written" in capsys.readouterr().err and not out.exists() and partial_files(out) == []


def test_a_signal_while_a_chunk_is_written_waits_for_the_chunk(tmp_path, monkeypatch, capsys):
    from colony.learning.dataset import DatasetWriter

    append, signalled = DatasetWriter.append, []

    def append_with_a_signal(writer, *args, **kwargs):
        if not signalled:
            signalled.append(True)
            os.kill(os.getpid(), signal.SIGTERM)  # delivered while the chunk is written
        append(writer, *args, **kwargs)

    monkeypatch.setattr(DatasetWriter, "append", append_with_a_signal)
    out = tmp_path / "x.cds"
    args = ["--mock", "can", "--steps", "100000", "--flush-s", "0.05", "--out", str(out), "--quiet"]
    assert main(args) == 143
    assert f"robots stopped, {out} written" in capsys.readouterr().err
    data = load_dataset(out)
    assert data.metadata["complete"] is True and len(data) > 0 and len(data) % 8 == 0


def test_the_progress_rate_is_the_control_loops_own(tmp_path, monkeypatch, capsys):
    from firmware_protocol.host.link import Link

    start = Link.start

    def slow_start(link):  # robots that take long to answer: start-up is not control-loop time
        time.sleep(1.5)
        start(link)

    monkeypatch.setattr(Link, "start", slow_start)
    monkeypatch.setenv("COLONY_PROGRESS", "1")
    assert main(["--mock", "can", "--steps", "100", "--out", str(tmp_path / "x.cds"), "--mock-watchdog-s", "2"]) == 0
    printed = capsys.readouterr()
    rates = [float(rate) for rate in re.findall(r"rate +([\d.]+) Hz", printed.err)]
    # 100 cycles at 50 Hz take 2 s, plus a period for every slot a stall of this machine skipped;
    # counting the 1.5 s start-up would show under 29 Hz.
    skipped = number(printed.out, "slots skipped")
    assert rates and 0.9 * 50 * 100 / (100 + skipped) <= rates[-1] <= 51


def test_killed_run_is_readable_up_to_the_last_flush(tmp_path):
    mock = simulated_colony("empty", seed=1, watchdog_s=2.0)
    (port,) = mock.serve_serial(shared=True)
    with mock:
        proc, out = start_tool(tmp_path, "--serial", port, "--watchdog-s", "2")
        partial = wait_for_rows(proc, out, 160)
        os.kill(proc.pid, signal.SIGKILL)
        proc.communicate(timeout=30)
        time.sleep(0.1)  # commands still in the pty reach the robots
        cycles_run = mock.robot_state(1).commands_received
    data = load_dataset(partial)
    assert data.metadata["complete"] is False and not out.exists()
    # What survived is whole: every step from 0 on, each with all eight robots.
    steps = np.unique(data.step)
    np.testing.assert_array_equal(steps, np.arange(len(steps)))
    np.testing.assert_array_equal(np.bincount(data.step), np.full(len(steps), 8))
    # At most the cycles since the last flush are lost: 0.2 s at 50 Hz, the cycle in flight, and one to spare
    # (a stall runs fewer cycles, never more: the schedule skips slots instead of bunching them).
    assert cycles_run - len(steps) <= 0.2 * 50 + 2


def test_killed_host_leaves_every_robot_stopped_within_the_watchdog(firmware, tmp_path):
    mock = simulated_colony("empty", seed=1, watchdog_s=0.1, firmware=firmware)
    (port,) = mock.serve_serial(shared=True)
    mock.start()
    try:
        proc, out = start_tool(tmp_path, "--serial", port, "--reenable")  # driven again after a stall here
        wait_for_rows(proc, out, 80)
        assert eventually(lambda: np.abs(mock.applied_speeds_mm_s()).sum() > 0)  # the robots are being driven
        os.kill(proc.pid, signal.SIGKILL)
        killed = time.monotonic()
        while np.abs(mock.applied_speeds_mm_s()).sum() > 0 and time.monotonic() - killed < 2.0:
            time.sleep(0.002)
        stopped_after = time.monotonic() - killed
        proc.communicate(timeout=30)
        assert np.abs(mock.applied_speeds_mm_s()).sum() == 0
        # Watchdog 100 ms after the last command, which came before the kill; allow for a
        # 20 ms physics tick and for this VM's scheduling stalls (a bare sleep loop here
        # overshoots by up to ~100 ms at p99.9).
        assert stopped_after <= 0.1 + 0.15
        assert all(mock.robot_state(i).watchdog_tripped for i in range(1, 9))
    finally:
        mock.stop()
