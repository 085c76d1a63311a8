"""``colony mock-robots``: the mock colony in a process of its own, driven and killed like hardware's host."""

import queue
import re
import signal
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

from colony.cli import main

TOOL = Path(__file__).resolve().parents[3] / "tools" / "collect_from_robots.py"
WATCHDOG_S = 0.1
TICK_S = 0.02
"""The mock's physics tick (SimPhysics' default RobotSpec dt): the world moves in steps of it."""
_TRIP = re.compile(r"robot (\d+): watchdog tripped; wheels at zero ([0-9.]+) s after its last command")

# A host in a process of its own, driving robots 1-8 over udp_multicast until it is killed.
_CAN_HOST = """
import sys, can, numpy as np
from firmware_protocol import CanTransport, Link, LinkConfig
bus = can.Bus(interface="udp_multicast", channel=sys.argv[1], port=int(sys.argv[2]), fd=False)
with Link(CanTransport(bus), LinkConfig(hello_timeout_s=20.0)) as link:
    link.start()
    while True:
        link.cycle(np.full((8, 2), 150.0))
"""


class Lines:
    """A process's stdout, line by line, read on a thread so a test can wait with a timeout."""

    def __init__(self, proc):
        self.proc = proc
        self.seen: list[str] = []
        self._queue: queue.Queue = queue.Queue()
        threading.Thread(target=self._read, daemon=True).start()

    def _read(self):
        for line in self.proc.stdout:
            self._queue.put(line.rstrip("\n"))
        self._queue.put(None)

    def until(self, predicate, timeout_s=60.0):
        """Read lines until ``predicate(all lines so far)`` holds; return the lines."""
        deadline = time.monotonic() + timeout_s
        while not predicate(self.seen):
            try:
                line = self._queue.get(timeout=max(0.0, deadline - time.monotonic()))
            except queue.Empty:
                raise AssertionError(f"timed out; the process printed {self.seen}") from None
            if line is None:
                raise AssertionError(f"the process ended (status {self.proc.wait()}); it printed {self.seen}")
            self.seen.append(line)
        return self.seen


def start_mock_robots(*options):
    proc = subprocess.Popen(
        [sys.executable, "-m", "colony.cli", "mock-robots", "--world", "empty", "--watchdog-s", str(WATCHDOG_S),
         *options],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
    )
    return proc, Lines(proc)


def driven(lines):
    return {int(m.group(1)) for line in lines if (m := re.match(r"robot (\d+): driven by a host", line))}


def trips(lines):
    return {int(m.group(1)): float(m.group(2)) for line in lines if (m := _TRIP.match(line))}


def check_killed_host_leaves_every_robot_stopped(robots, lines, host):
    lines.until(lambda seen: driven(seen) == set(range(1, 9)))
    host.send_signal(signal.SIGKILL)
    host.wait(timeout=30)
    stopped = trips(lines.until(lambda seen: len(trips(seen)) == 8, timeout_s=30.0))
    # Measured in the robots' process: the end of the last physics tick that turned each robot's
    # wheels, after the last command it obeyed. A tick starting at the watchdog's expiry or later
    # never drives, so the wheels are at zero within the watchdog time, to the world's tick.
    assert all(after <= WATCHDOG_S + TICK_S + 1e-3 for after in stopped.values()), stopped
    robots.send_signal(signal.SIGTERM)
    assert robots.wait(timeout=30) == 0
    assert lines.until(lambda seen: seen[-1:] == ["colony mock-robots: stopped"])


def test_a_killed_host_leaves_every_serial_mock_robot_stopped_within_its_watchdog(firmware, tmp_path):
    robots, lines = start_mock_robots("--serial", "--firmware", firmware)
    try:
        printed = lines.until(lambda seen: any(line.startswith("serial: ") for line in seen))
        assert f"{firmware} firmware" in printed[0]
        (port,) = [line.split(": ", 1)[1] for line in printed if line.startswith("serial: ")]
        tool = subprocess.Popen(
            [sys.executable, str(TOOL), "--serial", port, "--watchdog-s", str(WATCHDOG_S), "--duration", "120",
             "--out", str(tmp_path / "run.cds"), "--quiet"],
            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
        )
        try:
            check_killed_host_leaves_every_robot_stopped(robots, lines, tool)
        finally:
            tool.kill()
            tool.communicate()
    finally:
        robots.kill()
        robots.communicate()


def free_udp_port():
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as probe:
        probe.bind(("", 0))
        return probe.getsockname()[1]


def test_a_killed_host_leaves_every_udp_multicast_mock_robot_stopped_within_its_watchdog(firmware):
    port = str(free_udp_port())  # udp_multicast echoes across the machine: a port of this test's own
    robots, lines = start_mock_robots("--can", "--port", port, "--firmware", firmware)
    try:
        printed = lines.until(lambda seen: any(line.startswith("can: ") for line in seen))
        (channel,) = [re.search(r"--channel (\S+)", line).group(1) for line in printed if line.startswith("can: ")]
        host = subprocess.Popen([sys.executable, "-c", _CAN_HOST, channel, port],
                                stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        try:
            check_killed_host_leaves_every_robot_stopped(robots, lines, host)
        finally:
            host.kill()
            host.communicate()
    finally:
        robots.kill()
        robots.communicate()


@pytest.mark.parametrize(
    ("argv", "phrase"),
    [
        (["--can", "--per-robot"], "--per-robot is for --serial"),
        (["--serial", "--port", "5000"], "are for --can"),
    ],
)
def test_options_of_the_other_wire_are_refused(argv, phrase, capsys):
    assert main(["mock-robots", *argv]) == 2
    assert phrase in capsys.readouterr().err


@pytest.mark.parametrize(("option", "value"), [("--robots", "1-100000000"), ("--robots", "0-3"), ("--port", "70000"),
                                               ("--watchdog-s", "0"), ("--robots", "2,2"), ("--max-speed-mm-s", "0"),
                                               ("--max-speed-mm-s", "32768"), ("--ramp-mm-s-per-ms", "2.5"),
                                               ("--hardware-watchdog-s", "0"), ("--hardware-watchdog-s", "61")])
def test_bad_values_are_refused_naming_the_option(option, value, capsys):
    with pytest.raises(SystemExit) as exit_:
        main(["mock-robots", "--serial", option, value])
    assert exit_.value.code == 2 and option in capsys.readouterr().err


def test_the_firmware_limits_and_the_hardware_watchdog_reach_the_mock(monkeypatch, capsys):
    from colony.hardware import mock as hardware_mock

    made = []
    original = hardware_mock.simulated_colony

    def recording(*args, **options):
        made.append(options)
        return original(*args, **options)

    monkeypatch.setattr(hardware_mock, "simulated_colony", recording)
    assert main(["mock-robots", "--serial", "--world", "empty", "--duration", "0.2", "--max-speed-mm-s", "150",
                 "--ramp-mm-s-per-ms", "5", "--hardware-watchdog-s", "off"]) == 0
    assert {k: made[0][k] for k in ("max_speed_mm_s", "ramp_mm_s_per_ms", "hardware_watchdog_s")} == {
        "max_speed_mm_s": 150, "ramp_mm_s_per_ms": 5, "hardware_watchdog_s": None}
    assert "speed limit 150 mm/s, ramp 5 mm/s per ms, hardware watchdog off" in capsys.readouterr().out


def test_every_flag_has_a_help_text_with_its_default():
    from colony.cli import _parser

    sub = next(a for a in _parser()._actions if a.dest == "command").choices["mock-robots"]
    for action in sub._actions:
        if action.dest != "help":
            assert action.help and "default" in action.help, action.option_strings


def test_a_c_firmware_that_cannot_be_built_is_a_clear_error(monkeypatch, tmp_path, capsys):
    from firmware_protocol.mock.c_library import LIBRARY_ENV

    monkeypatch.delenv(LIBRARY_ENV, raising=False)
    monkeypatch.setenv("COLONY_C_FIRMWARE_CACHE", str(tmp_path / "cache"))
    monkeypatch.setenv("CC", str(tmp_path / "no-such-compiler"))
    assert main(["mock-robots", "--serial", "--firmware", "c", "--duration", "1"]) == 2
    err = capsys.readouterr().err
    assert "cannot start the mock robots" in err and "C firmware" in err and "Traceback" not in err


@pytest.mark.parametrize(("text", "seconds"), [("0.05", 0.05), ("0.001", 0.001), ("60", 60.0), (" off ", None),
                                              ("None", None)])
def test_hardware_watchdog_takes_seconds_in_its_bounds_or_off(text, seconds):
    from colony.commands.mock_robots import _hardware_watchdog

    assert _hardware_watchdog(text) == seconds


@pytest.mark.parametrize("text", ["0", "0.0009", "60.5", "soon", "nan"])
def test_hardware_watchdog_outside_its_bounds_is_refused_saying_off_is_allowed(text):
    import argparse

    from colony.commands.mock_robots import _hardware_watchdog

    with pytest.raises(argparse.ArgumentTypeError, match=r"\(or off, for no hardware watchdog\)"):
        _hardware_watchdog(text)


def test_robot_models_and_the_arena_reach_the_mock(monkeypatch, capsys):
    from colony.hardware import mock as hardware_mock
    from colony.sim.robot_model import preset

    made = []
    original = hardware_mock.simulated_colony

    def recording(*args, **options):
        made.append((args, options))
        return original(*args, **options)

    monkeypatch.setattr(hardware_mock, "simulated_colony", recording)
    assert main(["mock-robots", "--serial", "--robots", "1-3", "--map", "bench", "--robot-model", "worn,ir-sensors",
                 "--duration", "0.2"]) == 0
    (world,), options = made[0]
    assert world.name == "bench" and options["poses"].tolist() == [[5.5, 4.5, 0.0]] * 3
    assert options["robot_model"] == (preset("worn"), preset("ir-sensors"), preset("worn"))
    assert "robots 1-3, arena bench (seed 0), robot model worn, ir-sensors, python firmware" in capsys.readouterr().out
    assert main(["mock-robots", "--serial", "--robot-model-vary", "--duration", "0.2"]) == 2
    assert "give one" in capsys.readouterr().err
