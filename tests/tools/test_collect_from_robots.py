"""tools/collect_from_robots.py end to end against the mock colony, over CAN and serial."""

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from colony import cli, load_dataset
from colony.hardware.mock import simulated_colony
from colony.control.mlp import MLPController
from firmware_protocol.mock import FaultPlan
from tools.collect_from_robots import main, parse_faults

TOOL = Path(__file__).resolve().parents[2] / "tools" / "collect_from_robots.py"


def eventually(predicate, timeout_s=3.0):
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if predicate():
            return True
        time.sleep(0.01)
    return predicate()


@pytest.mark.parametrize("wire", ["can", "serial"])
def test_collect_train_and_drive_with_the_trained_controller(wire, tmp_path, capsys):
    data = tmp_path / "rule.cds"
    # A long mock watchdog: this test is about the data path, and a stalled VM must not latch robots.
    assert main(["--mock", wire, "--steps", "60", "--out", str(data), "--quiet", "--mock-watchdog-s", "2"]) == 0
    missing = int(capsys.readouterr().out.split("(")[1].split()[0])
    recorded = load_dataset(data)
    assert len(recorded) == 8 * 60 and recorded.metadata["source"] == "hardware"
    assert recorded.metadata["complete"] is True
    assert sorted(set(recorded.robot.tolist())) == list(range(8))
    x, y = recorded.training_arrays()
    assert len(x) == len(recorded) - missing and len(x) > 0.5 * len(recorded)
    assert ((x >= 0) & (x <= 5.0)).all()
    weights = tmp_path / "net.npz"
    assert cli.main(["train", str(data), "--out", str(weights), "--trials", "30000", "--quiet"]) == 0
    assert MLPController.load(weights).n_inputs == 7
    driven = tmp_path / "neural.cds"
    assert main(["--mock", wire, "--steps", "30", "--controller", str(weights), "--out", str(driven), "--quiet",
                 "--mock-watchdog-s", "2"]) == 0
    again = load_dataset(driven)
    assert len(again) == 8 * 30
    np.testing.assert_allclose(
        MLPController.load(weights).act(again.observations[again.valid]), again.actions[again.valid], atol=1e-6
    )
    assert "240 rows written" in capsys.readouterr().out


def test_faults_never_reach_the_recording(tmp_path, capsys):
    out = tmp_path / "faulty.cds"
    args = ["--mock", "serial", "--duration", "3", "--out", str(out), "--quiet", "--mock-watchdog-s", "2",
            "--mock-faults", "drop=0.05,corrupt_serial=0.02"]
    assert main(args) == 0
    data = load_dataset(out)
    # The loop keeps its 50 Hz period through the faults (a slot is skipped, never bunched,
    # when the machine stalls).
    assert 0.8 * 150 <= len(data) / 8 <= 152
    missing = int(capsys.readouterr().out.split("(")[1].split()[0])
    assert missing > 0
    assert (~data.valid).sum() == missing  # every missing reading is recorded as missing ...
    assert np.isnan(data.observations[~data.valid]).all()  # ... as NaN, never as zeros
    valid = data.observations[data.valid]
    assert np.isfinite(valid).all() and ((valid >= 0) & (valid <= 5.0)).all()
    # A missing robot is told to stand still, not driven on a guess.
    assert (data.actions[~data.valid] == 0).all()


@pytest.mark.parametrize("reenable", [False, True])
def test_robots_stopped_by_their_watchdog_are_not_recorded_as_driven(reenable, tmp_path, capsys):
    # A watchdog shorter than the control period: every robot trips between two commands,
    # as after a host stall. Their readings must not pass for driven behaviour.
    out = tmp_path / "tripped.cds"
    args = ["--mock", "can", "--steps", "40", "--out", str(out), "--quiet", "--mock-watchdog-s", "0.005"]
    assert main(args + (["--reenable"] if reenable else [])) == 0
    data = load_dataset(out)
    printed = capsys.readouterr().out
    assert int(printed.split(" watchdog trips")[0].split()[-1]) > 0
    assert (~data.valid).sum() >= 0.4 * len(data)
    assert np.isnan(data.observations[~data.valid]).all() and (data.actions[~data.valid] == 0).all()
    reenables = int(printed.split(" re-enables")[0].split()[-1])
    assert (reenables > 0) == reenable


def test_bus_log_through_python_can(tmp_path):
    log = tmp_path / "bus.asc"
    assert main(["--mock", "can", "--steps", "20", "--out", str(tmp_path / "x.cds"), "--bus-log", str(log), "--quiet"]) == 0
    text = log.read_text()
    assert text.count(" Rx ") + text.count(" Tx ") >= 20 * 8 * 3


@pytest.mark.parametrize(
    ("argv", "phrase"),
    [
        (["--interface", "socketcan", "--channel", "nosuchcan0"], "cannot open CAN interface"),
        (["--serial", "/dev/nonexistent-tty"], "cannot open serial port"),
        (["--mock", "can", "--controller", "missing.npz"], "neither 'rule', 'random'"),
        (["--mock", "can", "--rate", "5000"], "loads the bus"),
        (["--mock", "serial", "--baudrate", "115200"], "115200"),
        (["--mock", "can", "--mock-faults", "drop"], "name=value"),
        (["--steps", "5"], "say where the robots are"),
        (["--mock", "can", "--serial", "/dev/ttyUSB0"], "--mock runs without robots"),
        (["--serial", "/dev/ttyUSB0", "--channel", "can0"], "choose one wire"),
        (["--serial", "/dev/a", "--serial", "/dev/b"], "2 ports for 8 robots"),
        (["--mock", "can", "--mock-faults", "bogus=1"], "the names are drop, duplicate"),
        (["--mock", "can", "--mock-faults", "delay_s=0.1"], "low:high"),
        (["--mock", "can", "--mock-faults", "bus_error_every=x"], "whole number"),
        (["--mock", "can", "--mock-faults", "drop=2"], "--mock-faults: FaultPlan.drop"),
        (["--serial", "/dev/ttyUSB0", "--mock-faults", "drop=0.1"], "needs --mock"),
        (["--mock", "can", "--cell-mm", "20000"], "--cell-mm = 20000"),
        # One port per robot: each carries one robot's traffic, which fits 115200 baud at 50 Hz.
        ([arg for i in range(8) for arg in ("--serial", f"/dev/no-such-tty{i}")] + ["--baudrate", "115200"],
         "cannot open serial port"),
    ],
)
def test_clear_errors_not_tracebacks_and_the_out_file_untouched(argv, phrase, tmp_path, capsys):
    out = tmp_path / "e.cds"
    out.write_bytes(b"an earlier run")
    args = argv + ["--out", str(out), "--quiet"]
    if "--steps" not in args:
        args += ["--steps", "5"]
    assert main(args) == 2
    err = capsys.readouterr().err
    assert phrase in err and "Traceback" not in err
    assert out.read_bytes() == b"an earlier run"


@pytest.mark.parametrize(
    ("option", "value"),
    [("--steps", "0"), ("--steps", "-5"), ("--duration", "0"), ("--duration", "-1"), ("--duration", "nan"),
     ("--flush-s", "nan"), ("--flush-s", "-1"), ("--rate", "inf"), ("--cell-mm", "0")],
)
def test_bad_numbers_are_refused_naming_the_option(option, value, tmp_path, capsys):
    args = ["--mock", "can", "--out", str(tmp_path / "x.cds"), option, value]
    if option not in ("--steps", "--duration"):
        args += ["--steps", "5"]
    with pytest.raises(SystemExit) as excinfo:
        main(args)
    assert excinfo.value.code == 2
    assert f"argument {option}: must be" in capsys.readouterr().err and not (tmp_path / "x.cds").exists()


def test_robots_of_another_schema_are_refused_clearly(tmp_path, capsys, monkeypatch):
    import functools

    import colony.hardware.mock as mock_module

    other = functools.partial(mock_module.simulated_colony, schema_hashes={3: 0x1234})
    monkeypatch.setattr(mock_module, "simulated_colony", other)
    assert main(["--mock", "can", "--steps", "5", "--out", str(tmp_path / "x.cds"), "--quiet"]) == 2
    err = capsys.readouterr().err
    assert "robot 3" in err and "0x1234" in err.lower() and "Traceback" not in err
    assert not (tmp_path / "x.cds").exists()  # the heartbeat check comes before the file


def test_robots_are_stopped_when_the_out_file_cannot_be_opened(tmp_path, capsys):
    mock = simulated_colony("empty", seed=1, watchdog_s=2.0)
    (port,) = mock.serve_serial(shared=True)
    with mock:
        out = tmp_path / "no-such-dir" / "x.cds"
        assert main(["--serial", port, "--steps", "5", "--out", str(out), "--quiet"]) == 2
        assert "no-such-dir" in capsys.readouterr().err
        assert eventually(lambda: all(mock.robot_state(i).commands_received == 1 for i in mock.robot_ids))


def test_a_signal_during_the_clean_up_waits_until_the_robots_are_stopped(tmp_path, monkeypatch, capsys):
    from firmware_protocol.host.link import Link

    stopped, stop = [], Link.stop

    def stop_after_a_signal(link):
        os.kill(os.getpid(), signal.SIGTERM)  # a second Ctrl-C or SIGTERM as the clean-up begins
        stop(link)
        stopped.append(link.transport.closed)

    monkeypatch.setattr(Link, "stop", stop_after_a_signal)
    out = tmp_path / "x.cds"
    assert main(["--mock", "can", "--steps", "5", "--out", str(out), "--quiet"]) == 130
    assert stopped[0] is True and f"robots stopped, {out} closed" in capsys.readouterr().err
    assert load_dataset(out).metadata["complete"] is True and len(load_dataset(out)) == 40


def test_an_interrupt_before_the_robots_answer_says_the_file_was_not_written(tmp_path, monkeypatch, capsys):
    from firmware_protocol.host.link import Link

    def interrupted(link):
        raise KeyboardInterrupt

    monkeypatch.setattr(Link, "start", interrupted)
    out = tmp_path / "x.cds"
    assert main(["--mock", "can", "--steps", "5", "--out", str(out), "--quiet"]) == 130
    assert f"{out} not written" in capsys.readouterr().err and not out.exists()


def test_a_bad_controller_file_is_refused_clearly(tmp_path, capsys):
    bad = tmp_path / "bad.npz"
    bad.write_bytes(b"not a zip")
    assert main(["--mock", "can", "--steps", "5", "--controller", str(bad), "--out", str(tmp_path / "x.cds")]) == 2
    assert "bad.npz" in capsys.readouterr().err


def test_parse_faults():
    assert parse_faults("drop=0.05, corrupt_serial=0.01") == {"drop": 0.05, "corrupt_serial": 0.01}
    assert parse_faults(None) == {}
    every_field = "drop=0.1,duplicate=0.2,reorder=0.3,delay_s=0:0.002,corrupt_serial=0.4,truncate_serial=0.5," \
                  "bus_error_every=5,seed=3"
    assert FaultPlan(**parse_faults(every_field)) == FaultPlan(0.1, 0.2, 0.3, (0.0, 0.002), 0.4, 0.5, 5, 3)


def test_integer_and_pair_faults_and_a_seed_reach_the_mock(tmp_path):
    out = tmp_path / "x.cds"
    args = ["--mock", "can", "--steps", "5", "--out", str(out), "--quiet",
            "--mock-faults", "bus_error_every=5,delay_s=0:0.001,seed=3"]
    assert main(args) == 0 and len(load_dataset(out)) == 40


def start_tool(tmp_path, *extra):
    out = tmp_path / "run.cds"
    proc = subprocess.Popen(
        [sys.executable, str(TOOL), "--duration", "60", "--out", str(out), "--flush-s", "0.2", "--quiet", *extra],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
    )
    return proc, out


def wait_for_rows(proc, out, rows, timeout_s=30.0):
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        assert proc.poll() is None, proc.communicate()
        if out.exists():
            try:
                if len(load_dataset(out)) >= rows:
                    return
            except Exception:  # the header may not be on disk yet
                pass
        time.sleep(0.05)
    raise AssertionError("the tool recorded nothing in time")


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_interrupted_run_leaves_a_complete_file_and_stopped_motors(sig, tmp_path):
    proc, out = start_tool(tmp_path, "--mock", "serial")
    wait_for_rows(proc, out, 80)
    proc.send_signal(sig)
    _, err = proc.communicate(timeout=30)
    assert proc.returncode == 130, err
    assert "robots stopped" in err
    data = load_dataset(out)
    assert data.metadata["complete"] is True and len(data) >= 80 and len(data) % 8 == 0


def test_killed_run_is_readable_up_to_the_last_flush(tmp_path):
    proc, out = start_tool(tmp_path, "--mock", "serial")
    wait_for_rows(proc, out, 160)
    flushed = len(load_dataset(out))
    os.kill(proc.pid, signal.SIGKILL)
    proc.communicate(timeout=30)
    data = load_dataset(out)
    assert data.metadata["complete"] is False
    assert len(data) >= flushed
    # What survived is whole: every step from 0 on, each with all eight robots.
    steps = np.unique(data.step)
    np.testing.assert_array_equal(steps, np.arange(len(steps)))
    np.testing.assert_array_equal(np.bincount(data.step), np.full(len(steps), 8))


def test_killed_host_leaves_every_robot_stopped_within_the_watchdog(tmp_path):
    mock = simulated_colony("empty", seed=1, watchdog_s=0.1)
    (port,) = mock.serve_serial(shared=True)
    mock.start()
    try:
        proc, out = start_tool(tmp_path, "--serial", port)
        wait_for_rows(proc, out, 80)
        assert np.abs(mock.applied_speeds_mm_s()).sum() > 0  # the robots are being driven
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


def test_a_port_the_user_may_not_open_gets_a_permission_hint(tmp_path, capsys, monkeypatch):
    import serial

    def refused(url, **kwargs):
        raise serial.SerialException(13, f"could not open port {url}: [Errno 13] Permission denied: '{url}'")

    monkeypatch.setattr(serial, "serial_for_url", refused)
    out = tmp_path / "x.cds"
    assert main(["--serial", "/dev/ttyUSB0", "--steps", "5", "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert "/dev/ttyUSB0" in err and "add your user to the device's group" in err and "Traceback" not in err
    assert not out.exists()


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
    assert main(args) == 130
    assert f"robots stopped, {out} closed" in capsys.readouterr().err
    data = load_dataset(out)
    assert data.metadata["complete"] is True and len(data) > 0 and len(data) % 8 == 0
