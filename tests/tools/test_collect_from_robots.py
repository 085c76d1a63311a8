"""tools/collect_from_robots.py end to end against the mock colony, over CAN and serial."""

import re

import numpy as np
import pytest
from tool_runs import capture_links, capture_mocks, eventually, number

from colony import cli, load_dataset
from colony.hardware.mock import simulated_colony
from colony.control.mlp import MLPController
from firmware_protocol.mock import FaultPlan
from tools.collect_from_robots import _parser, main, parse_faults


@pytest.mark.parametrize("wire", ["can", "serial"])
def test_collect_train_and_drive_with_the_trained_controller(wire, firmware, tmp_path, capsys):
    data = tmp_path / "rule.cds"
    # A long mock watchdog: this test is about the data path, and a stalled VM must not latch robots.
    assert main(["--mock", wire, "--mock-firmware", firmware, "--steps", "60", "--out", str(data), "--quiet",
                 "--mock-watchdog-s", "2"]) == 0
    out = capsys.readouterr().out
    missing = number(out, "readings missing")
    assert "emergency stop confirmed by robots 1-8" in out and "NOT confirmed" not in out
    assert sum(line.startswith("collect_from_robots: robot ") and "unique id 0x" in line and "protocol 3" in line
               for line in out.splitlines()) == 8
    recorded = load_dataset(data)
    assert len(recorded) == 8 * 60 and recorded.metadata["source"] == "hardware"
    assert recorded.metadata["mock_firmware"] == firmware
    assert recorded.metadata["complete"] is True
    np.testing.assert_array_equal(recorded.robot, np.tile(np.arange(1, 9), 60))  # robot ids, in row order
    x, y = recorded.training_arrays()
    assert len(x) == len(recorded) - missing and len(x) > 0.5 * len(recorded)
    assert ((x >= 0) & (x <= 5.0)).all()
    weights = tmp_path / "net.npz"
    assert cli.main(["train", str(data), "--out", str(weights), "--trials", "30000", "--quiet"]) == 0
    assert MLPController.load(weights).n_inputs == 7
    driven = tmp_path / "neural.cds"
    assert main(["--mock", wire, "--mock-firmware", firmware, "--steps", "30", "--controller", str(weights),
                 "--out", str(driven), "--quiet", "--mock-watchdog-s", "2"]) == 0
    again = load_dataset(driven)
    assert len(again) == 8 * 30
    np.testing.assert_allclose(
        MLPController.load(weights).act(again.observations[again.valid]), again.actions[again.valid], atol=1e-6
    )
    assert "240 rows written" in capsys.readouterr().out


@pytest.mark.parametrize(
    ("argv", "phrase"),
    [
        (["--interface", "socketcan", "--channel", "nosuchcan0"], "cannot open CAN interface"),
        (["--serial", "/dev/nonexistent-tty"], "cannot open serial port"),
        (["--mock", "can", "--controller", "missing.npz"], "neither one of 'rule', 'random'"),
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
        # A period longer than half the robots' watchdog trips them between two commands.
        (["--mock", "can", "--rate", "5"], "100 ms command watchdog: use --rate 20 Hz or more"),
        (["--mock", "can", "--rate", "1e-9"], "use --rate 20 Hz or more"),
        (["--mock", "can", "--rate", "5", "--mock-watchdog-s", "0.3"], "use --rate 6.67 Hz or more"),
        (["--serial", "/dev/ttyUSB0", "--rate", "5"], "--watchdog-s"),
        # Cells the range sensors cannot resolve (1 mm steps) would record constant rows.
        (["--mock", "can", "--cell-mm", "1e-9"], "--cell-mm 1e-09 mm is below the 20 mm"),
        (["--mock", "can", "--mock-faults", "unplug=3"], "ROBOT:AT:DURATION"),
        (["--mock", "can", "--robots", "1-100000000"], "--robots = '1-100000000': allowed is ids like 1-8"),
        (["--mock", "can", "--robots", "0,1"], "each an integer from 1 to 31"),
        (["--mock", "can", "--bus-log", "/no-such-dir/bus.asc"], "the folder '/no-such-dir' does not exist"),
        # One port per robot: each carries one robot's traffic, which fits 115200 baud at 50 Hz.
        ([arg for i in range(8) for arg in ("--serial", f"/dev/no-such-tty{i}")] + ["--baudrate", "115200"],
         "cannot open serial port"),
    ],
)
def test_clear_errors_not_tracebacks_and_the_out_file_untouched(argv, phrase, tmp_path, capsys):
    out = tmp_path / "e.cds"
    out.write_bytes(b"an earlier run")
    # --force: even a run allowed to replace the file leaves it as it was when the run fails.
    args = argv + ["--out", str(out), "--quiet", "--force"]
    if "--steps" not in args:
        args += ["--steps", "5"]
    assert main(args) == 2
    err = capsys.readouterr().err
    assert phrase in err and "Traceback" not in err
    assert out.read_bytes() == b"an earlier run"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["e.cds"]  # no temporary file left behind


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


def test_robots_are_stopped_when_the_out_file_cannot_be_opened(tmp_path, capsys, monkeypatch):
    import tools.collect_from_robots as tool
    from colony.learning.dataset import DatasetError

    def unwritable(path, *args, **kwargs):
        raise DatasetError(f"cannot create dataset file {str(path)!r}: [Errno 28] No space left on device")

    monkeypatch.setattr(tool, "DatasetWriter", unwritable)  # the disk fills up between the checks and the file
    mock = simulated_colony("empty", seed=1, watchdog_s=2.0)
    (port,) = mock.serve_serial(shared=True)
    with mock:
        out = tmp_path / "x.cds"
        assert main(["--serial", port, "--steps", "5", "--out", str(out), "--quiet", "--watchdog-s", "2"]) == 2
        assert "No space left" in capsys.readouterr().err
        assert eventually(lambda: all(mock.robot_state(i).commands_received == 1 for i in mock.robot_ids))
    assert list(tmp_path.iterdir()) == []


def test_a_bad_controller_file_is_refused_clearly(tmp_path, capsys):
    bad = tmp_path / "bad.npz"
    bad.write_bytes(b"not a zip")
    assert main(["--mock", "can", "--steps", "5", "--controller", str(bad), "--out", str(tmp_path / "x.cds")]) == 2
    assert "bad.npz" in capsys.readouterr().err


def test_parse_faults():
    assert parse_faults("drop=0.05, corrupt_serial=0.01") == {"drop": 0.05, "corrupt_serial": 0.01}
    assert parse_faults(None) == {}
    every_field = "drop=0.1,duplicate=0.2,reorder=0.3,delay_s=0:0.002,corrupt_serial=0.4,truncate_serial=0.5," \
                  "bus_error_every=5,unplug=3:1:0.5,unplug=5:2.5:1,seed=3"
    assert FaultPlan(**parse_faults(every_field)) == FaultPlan(
        drop=0.1, duplicate=0.2, reorder=0.3, delay_s=(0.0, 0.002), corrupt_serial=0.4, truncate_serial=0.5,
        bus_error_every=5, unplug=((3, 1.0, 0.5), (5, 2.5, 1.0)), seed=3,
    )


def test_the_robot_column_holds_robot_ids(tmp_path):
    out = tmp_path / "x.cds"
    assert main(["--mock", "can", "--robots", "9-16", "--steps", "5", "--out", str(out), "--quiet",
                 "--mock-watchdog-s", "2"]) == 0
    data = load_dataset(out)
    np.testing.assert_array_equal(data.robot, np.tile(np.arange(9, 17), 5))
    assert data.metadata["robot_ids"] == list(range(9, 17))


_UNITS = {"--bitrate": "bit/s", "--baudrate": "baud", "--steps": "cycles", "--duration": " s", "--rate": "Hz",
          "--cell-mm": "mm", "--flush-s": " s", "--watchdog-s": " s"}


def test_every_flag_has_a_help_text_with_its_default_and_unit():
    for action in _parser()._actions:
        if action.dest == "help":
            continue
        flag = action.option_strings[0]
        assert action.help and "default" in action.help, f"{flag}: {action.help!r}"
        if flag in _UNITS:
            assert _UNITS[flag] in action.help, f"{flag} does not name its unit {_UNITS[flag]!r}: {action.help!r}"


def test_integer_and_pair_faults_and_a_seed_reach_the_mock(tmp_path):
    out = tmp_path / "x.cds"
    args = ["--mock", "can", "--steps", "5", "--out", str(out), "--quiet",
            "--mock-faults", "bus_error_every=5,delay_s=0:0.001,seed=3"]
    assert main(args) == 0 and len(load_dataset(out)) == 40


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


def test_without_out_the_robots_are_driven_and_nothing_is_written(tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    made = capture_mocks(monkeypatch)
    assert main(["--mock", "can", "--steps", "40", "--quiet", "--mock-watchdog-s", "2"]) == 0
    printed = capsys.readouterr().out
    assert "drive only (no --out, nothing recorded)" in printed and "rows written" not in printed
    assert list(tmp_path.iterdir()) == []
    assert made and made[0].robot_state(1).commands_received >= 40  # driven all the same
    driven = re.search(r"(\d+) of 320 robot-cycles driven on a fresh reading", printed)
    assert driven and int(driven.group(1)) > 160, printed


def test_a_drive_only_run_may_still_log_the_bus(tmp_path, capsys):
    log = tmp_path / "bus.asc"
    assert main(["--mock", "can", "--steps", "10", "--quiet", "--mock-watchdog-s", "2", "--bus-log", str(log)]) == 0
    assert log.stat().st_size > 0 and sorted(p.name for p in tmp_path.iterdir()) == ["bus.asc"]


@pytest.fixture()
def no_can_config(monkeypatch, tmp_path):
    """python-can's configuration emptied: no CAN_* variables, a home folder without ~/.canrc, a clean cwd."""
    for name in ("CAN_INTERFACE", "CAN_CHANNEL", "CAN_BITRATE", "CAN_CONFIG"):
        monkeypatch.delenv(name, raising=False)
    home = tmp_path / "home"
    home.mkdir()
    monkeypatch.setenv("HOME", str(home))
    monkeypatch.chdir(tmp_path)
    import can.util

    monkeypatch.setattr(can.util, "CONFIG_FILES", [str(home / ".canrc")])
    return home


@pytest.mark.parametrize("source", ["environment", "canrc"])
def test_without_interface_the_tool_uses_python_can_s_configuration(source, no_can_config, monkeypatch, tmp_path):
    from firmware_protocol.mock import MockColony
    from wires import unique_channel
    from constant_physics import ConstantPhysics

    channel = unique_channel()
    if source == "environment":
        monkeypatch.setenv("CAN_INTERFACE", "virtual")
        monkeypatch.setenv("CAN_CHANNEL", channel)
    else:
        (no_can_config / ".canrc").write_text(f"[default]\ninterface = virtual\nchannel = {channel}\n")
    mock = MockColony(ConstantPhysics(), watchdog_s=2.0)
    mock.serve_can(channel)
    out = tmp_path / "configured.cds"
    with mock:
        assert main(["--steps", "10", "--out", str(out), "--quiet", "--watchdog-s", "2"]) == 0
        assert mock.robot_state(1).commands_received >= 10
    assert load_dataset(out).metadata["transport"] == "can:virtual"


@pytest.mark.parametrize(
    ("config", "phrase"),
    [
        ({}, "python-can's configuration: CAN_INTERFACE and CAN_CHANNEL, or ~/.canrc"),
        ({"CAN_INTERFACE": "virtual"}, "'virtual' needs a channel"),
        ({"CAN_INTERFACE": "no-such-interface", "CAN_CHANNEL": "x"}, "names an interface it does not know"),
        ({"CAN_CONFIG": "{not json"}, "cannot read python-can's configuration"),
    ],
)
def test_an_incomplete_python_can_configuration_is_a_clear_error(config, phrase, no_can_config, monkeypatch, capsys):
    for name, value in config.items():
        monkeypatch.setenv(name, value)
    assert main(["--steps", "5", "--quiet"]) == 2
    err = capsys.readouterr().err
    assert phrase in err and "Traceback" not in err


@pytest.mark.parametrize(
    ("argv", "phrase"),
    [
        (["--serial", "/dev/ttyUSB0", "--mock-firmware", "c"], "--mock-firmware chooses the mock robots' firmware"),
        (["--mock", "can", "--mock-faults", "health=3:1:melted"], "ROBOT:AT:FLAGS"),
        (["--mock", "can", "--mock-faults", "health=3:1"], "ROBOT:AT:FLAGS"),
        (["--mock", "can", "--mock-faults", "health=40:1:motor_fault"], "not in"),
        (["--mock", "can", "--mock-faults", "health=3:-1:low_battery"], "at_s must be a finite number"),
    ],
)
def test_firmware_and_health_options_are_checked(argv, phrase, tmp_path, capsys):
    assert main([*argv, "--steps", "5", "--out", str(tmp_path / "x.cds"), "--quiet"]) == 2
    err = capsys.readouterr().err
    assert phrase in err and "Traceback" not in err and not (tmp_path / "x.cds").exists()


@pytest.mark.parametrize(("flags", "limit_s"), [([], 0.03), (["--mock-watchdog-s", "0.14"], 0.05),
                                               (["--mock-watchdog-s", "2"], 0.06), (["--rate", "100"], 0.03),
                                               (["--rate", "100", "--mock-watchdog-s", "0.07"], 0.025)])
def test_a_late_robot_is_waited_for_until_stale_and_half_its_watchdog_less_a_period(flags, limit_s, monkeypatch,
                                                                                     tmp_path):
    links = capture_links(monkeypatch)
    assert main(["--mock", "can", "--steps", "3", "--out", str(tmp_path / "x.cds"), "--quiet", *flags]) == 0
    (link,) = links
    assert link.config.wait_limit_s == pytest.approx(limit_s) and link.config.deadline_s < limit_s


def test_a_ppo_policy_trained_in_simulation_drives_the_mock_robots(tmp_path, capsys):
    from colony.control.policy import PolicyController
    from colony.rl.ppo import PPOSettings, train_ppo

    trained, _ = train_ppo("maze", 12, 16, 0, PPOSettings(timesteps=256, num_worlds=1, robots_per_world=4,
                                                            n_steps=32, batch_size=64, n_epochs=1))
    path = tmp_path / "ppo.npz"
    trained.save(path)
    out = tmp_path / "ppo.cds"
    assert main(["--mock", "can", "--steps", "500", "--controller", str(path), "--out", str(out),
                 "--quiet", "--mock-watchdog-s", "2"]) == 0
    printed = capsys.readouterr().out
    assert "NOT confirmed" not in printed and "4000 of 4000 rows valid (100%)" in printed
    recorded = load_dataset(out)
    assert len(recorded) == 8 * 500 and recorded.metadata["controller"] == str(path)
    # Every row is valid, on a loaded machine too: the link waits for the robots that answer late (until
    # they would be stale), so each row holds its own cycle's reading and the time its commands went out.
    assert recorded.valid.all() and np.isfinite(recorded.observations).all()
    assert (np.diff(recorded.times.reshape(500, 8)[:, 0]) > 0).all()
    policy = PolicyController.load(path)
    # The policy chose every row's speeds (cells/s, as the dataset keeps them).
    np.testing.assert_allclose(recorded.actions, policy.act(recorded.observations), atol=1e-6)
    assert np.abs(recorded.actions).max() > 0  # a barely trained policy drives slowly, but drives
