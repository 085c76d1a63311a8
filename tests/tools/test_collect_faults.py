"""The collection tool against a faulty colony: counts that match what was injected, stops explained, rejoins."""

import re
import time

import numpy as np
import pytest
from tool_runs import capture_links, capture_mocks, number

from colony import load_dataset
from firmware_protocol.host.link_config import LinkConfig
from tools.collect_from_robots import main

@pytest.fixture()
def counted(monkeypatch):
    """The tool's link counters and its mock's injected faults, taken as the run ends, once the robots
    are silenced and frames in flight have arrived (so both counts are final)."""
    made, snapshots = capture_mocks(monkeypatch), []

    def settle(link):
        mock = made[-1]
        for robot_id in mock.robot_ids:
            mock.silence(robot_id)
        time.sleep(0.2)
        snapshots.append((link.counters, mock.injected))

    capture_links(monkeypatch, before_stop=settle)
    return snapshots


def test_faults_never_reach_the_recording_and_every_one_is_counted(counted, firmware, tmp_path, capsys):
    out = tmp_path / "faulty.cds"
    args = ["--mock", "serial", "--mock-firmware", firmware, "--duration", "3", "--out", str(out), "--quiet",
            "--mock-watchdog-s", "2", "--mock-faults", "drop=0.05,corrupt_serial=0.02"]
    assert main(args) == 0
    data = load_dataset(out)
    printed = capsys.readouterr().out
    (counters, injected), = counted
    # Every reading lost on the wire is a missing reading, no more (late ones apart). (Decoder drops are
    # not compared: the mock's first heartbeats go out before the tool opens its port.)
    assert injected.damaged_reports > 0
    assert counters.reports_missing - counters.late_reports == injected.damaged_reports
    assert number(printed, "readings missing") == counters.reports_missing
    # The loop keeps its 50 Hz period through the faults: every slot of the 3 s either ran or was
    # skipped (a host stall skips slots instead of bunching them), and the tool says how many it skipped,
    # but for the slots the last cycle spent waiting for a lost report (until the robot would be stale: no cycle
    # after it counts them).
    cycles, skipped = len(data) // 8, number(printed, "slots skipped")
    assert 149 - LinkConfig().stale_after <= cycles + skipped and cycles <= 151
    assert (~data.valid).sum() == counters.reports_missing  # every missing reading is recorded as missing ...
    assert np.isnan(data.observations[~data.valid]).all()  # ... as NaN, never as zeros
    valid = data.observations[data.valid]
    assert np.isfinite(valid).all() and ((valid >= 0) & (valid <= 5.0)).all()
    # A missing robot is told to stand still, not driven on a guess.
    assert (data.actions[~data.valid] == 0).all()


def stall_once(monkeypatch, at_cycle, seconds):
    """The host stalls before its ``at_cycle``-th cycle (0-based), as a busy machine does."""
    from firmware_protocol.host.link import Link

    cycle, calls = Link.cycle, []

    def stalled(link, speeds):
        calls.append(None)
        if len(calls) == at_cycle + 1:
            time.sleep(seconds)
        return cycle(link, speeds)

    monkeypatch.setattr(Link, "cycle", stalled)


def test_a_host_stall_trips_every_watchdog_and_the_tool_says_so(monkeypatch, firmware, tmp_path, capsys):
    # Three times the robots' 250 ms watchdog (long enough that this machine's own stalls do not trip it).
    stall_once(monkeypatch, 10, 0.75)
    out = tmp_path / "stalled.cds"
    assert main(["--mock", "can", "--mock-firmware", firmware, "--steps", "40", "--out", str(out), "--quiet",
                 "--mock-watchdog-s", "0.25"]) == 0
    data = load_dataset(out)
    printed = capsys.readouterr().out
    assert number(printed, "watchdog trips") == 8 and number(printed, "re-enables") == 0
    assert f"{data.valid.sum()} of 320 rows valid" in printed
    assert not data.valid[data.step >= 10].any()  # stopped robots' rows are never passed off as driven
    assert np.isnan(data.observations[~data.valid]).all() and (data.actions[~data.valid] == 0).all()
    assert "robots 1-8 stopped at step 10" in printed and "watchdog" in printed
    assert "--reenable would have resumed them" in printed


def test_with_reenable_the_robots_are_driven_again_after_a_stall(monkeypatch, tmp_path, capsys):
    stall_once(monkeypatch, 10, 0.75)
    out = tmp_path / "resumed.cds"
    assert main(["--mock", "can", "--steps", "60", "--out", str(out), "--quiet", "--reenable",
                 "--mock-watchdog-s", "0.25"]) == 0
    data = load_dataset(out)
    printed = capsys.readouterr().out
    assert number(printed, "watchdog trips") >= 8 and number(printed, "re-enables") >= 8
    assert data.valid[data.step >= 50].mean() > 0.5
    assert "would have resumed" not in printed


@pytest.mark.parametrize("wire", ["can", "serial"])
def test_an_unplugged_robot_rejoins_and_is_counted(wire, firmware, counted, tmp_path, capsys):
    out = tmp_path / "unplugged.cds"
    # Robot 3 off the wire for 1 s, from 1 s after the mock started: its watchdog trips, it goes OFFLINE.
    args = ["--mock", wire, "--mock-firmware", firmware, "--duration", "3.5", "--out", str(out), "--quiet",
            "--reenable", "--mock-faults", "unplug=3:1:1"]
    assert main(args) == 0
    data = load_dataset(out)
    printed = capsys.readouterr().out
    (counters, injected), = counted
    assert number(printed, "rejoins") == counters.rejoins == 1 and injected.unplugs == 1
    assert counters.reports_missing - counters.late_reports == injected.damaged_reports
    three = data.robot == 3
    last_steps = data.step >= data.step.max() - 25
    assert data.valid[three & last_steps].any() and not data.valid[three].all()  # driven again after its rejoin
    assert "robot 3 stopped at step" in printed and "went silent" in printed


@pytest.mark.parametrize("wire", ["can", "serial"])
def test_a_robot_reporting_a_motor_fault_is_never_driven_again_and_the_summary_says_why(
    wire, firmware, counted, tmp_path, capsys,
):
    out = tmp_path / "fault.cds"
    args = ["--mock", wire, "--mock-firmware", firmware, "--duration", "2", "--out", str(out), "--quiet",
            "--reenable", "--mock-watchdog-s", "2", "--mock-faults", "health=3:0.8:motor_fault,health=6:0.5:low_battery"]
    assert main(args) == 0
    data = load_dataset(out)
    printed = capsys.readouterr().out
    (counters, injected), = counted
    assert counters.faults == 1 and injected.health == 2 and number(printed, "faults") == 1
    stopped = re.search(r"robot 3 stopped at step (\d+) \([^)]*\): they reported a hardware fault.*: MOTOR_FAULT", printed)
    assert stopped, printed
    at, three = int(stopped.group(1)), data.robot == 3
    assert 0 < at < data.step.max() - 10 and data.valid[three & (data.step < at)].any()
    assert not data.valid[three & (data.step >= at)].any()  # --reenable never re-enables a FAULT
    assert (data.actions[three & (data.step > at)] == 0).all()  # told to stand still from then on
    assert data.valid[(data.robot == 6) & (data.step > at)].mean() > 0.8  # a low battery is reported, not stopped
    assert "robot 3 in FAULT when the run ended" in printed and "robot 6 reported LOW_BATTERY" in printed
