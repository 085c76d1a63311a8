"""The C firmware (c/colony_firmware.c) in the mock: the Python firmware's behaviour, frame for frame."""

import can
import numpy as np
import pytest
from protocol_strategies import on_the_wire

from firmware_protocol import (
    Command,
    CommandFlags,
    EmergencyStop,
    FirmwareBuildError,
    HealthFlags,
    Heartbeat,
    Odometry,
    RobotState,
    SensorReport,
    SensorStatus,
    encode_can,
    encode_frame,
    to_can_message,
)
from firmware_protocol.mock import CRobotFirmware, MockRobotFirmware
from firmware_protocol.mock import c_library
from firmware_protocol.mock.c_firmware import range_codes

pytestmark = pytest.mark.usefixtures("c_firmware_library")

RANGES = np.array([100, 200, 300, 400, 500, 600, 700], np.float32)
TRAVEL = np.array([1000.0, 2000.0])
CLEAR = CommandFlags.ENABLE | CommandFlags.CLEAR_FAULTS
FLAG_CHOICES = [CommandFlags(bits) for bits in range(8)]
HEALTH_CHOICES = [HealthFlags(0)] * 6 + [
    HealthFlags.MOTOR_FAULT, HealthFlags.SENSOR_FAULT, HealthFlags.LOW_BATTERY, HealthFlags.BUS_ERROR,
    HealthFlags.MOTOR_FAULT | HealthFlags.LOW_BATTERY,
]


class AsMessages:
    """The C firmware behind the Python firmware's interface: messages go in as wire units, come out decoded."""

    def __init__(self, robot_id, wire, **options):
        self.c = CRobotFirmware(robot_id, **options)
        self.c.use_wire(wire)
        self.wire = wire
        self.frame_seq = 0

    def __getattr__(self, name):
        return getattr(self.c, name)

    @property
    def hardware(self):
        return self.c.hardware

    @hardware.setter
    def hardware(self, flags):
        self.c.hardware = flags

    def _unit(self, message):
        if self.wire.startswith("can"):
            return to_can_message(message)
        self.frame_seq += 1
        return encode_frame(message, frame_seq=self.frame_seq)

    def boot(self, now_s, travel_mm):
        return [sent.message for sent in self.c.boot(now_s, travel_mm)]

    def reboot(self, now_s, travel_mm):
        return self.boot(now_s, travel_mm)

    def receive(self, message, now_s, ranges_mm, travel_mm):
        return [sent.message for sent in self.c.receive_wire(self._unit(message), now_s, ranges_mm, travel_mm)]

    def poll(self, now_s, travel_mm):
        return [sent.message for sent in self.c.poll(now_s, travel_mm)]


def _steps(rng, count):
    """A seeded scenario: time steps, host messages, hardware health, reboots, sensor readings, travel."""
    now, travel, seq = 0.0, TRAVEL.copy(), 0
    for _ in range(count):
        # Whole milliseconds, never an elapsed time on a watchdog or heartbeat boundary (see the test).
        now += (int(rng.integers(1, 30)) if rng.random() < 0.9 else int(rng.integers(95, 250))) / 1000.0
        travel = travel + rng.integers(-20, 21, 2)
        ranges = rng.uniform(-50.0, 4300.0, 7)
        ranges[rng.random(7) < 0.1] = np.nan
        roll = rng.random()
        if roll < 0.75:
            seq = (seq + 1) & 0xFFFF
            speeds = rng.integers(-300, 301, 2).astype(float)
            event = Command(3, seq, speeds, FLAG_CHOICES[int(rng.integers(0, 8))] if rng.random() < 0.3 else CLEAR)
        elif roll < 0.8:
            event = EmergencyStop()
        elif roll < 0.9:
            event = HEALTH_CHOICES[int(rng.integers(0, len(HEALTH_CHOICES)))]
        elif roll < 0.92:
            event = "reboot"
        else:
            event = None  # the timers alone
        yield now, travel, ranges, event


@pytest.mark.parametrize("wire", ["can_fd", "serial"])
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_the_c_firmware_sends_what_the_python_firmware_sends_step_by_step(wire, seed):
    # Boundaries: the C clock counts whole ms, the Python one floats. A watchdog of 100.5 ms is
    # 100 ms in C and trips after 101 ms of silence in both; heartbeats (their schedule drifts by a
    # float's rounding) are left to the link tests, so the periodic one is 10 s away here.
    options = dict(watchdog_s=0.1005, heartbeat_s=10.0, odometry_every=3, seed=seed)
    python, c = MockRobotFirmware(3, **options), AsMessages(3, wire, **options)
    assert [on_the_wire(m) for m in python.boot(0.0, TRAVEL)] == c.boot(0.0, TRAVEL)
    kinds = set()
    for step, (now, travel, ranges, event) in enumerate(_steps(np.random.default_rng(seed), 3000)):
        if isinstance(event, HealthFlags):
            python.hardware = c.hardware = event
            expected, got = python.poll(now, travel), c.poll(now, travel)
        elif event == "reboot":
            expected, got = python.reboot(now, travel), c.reboot(now, travel)
        elif event is None:
            expected, got = python.poll(now, travel), c.poll(now, travel)
        else:
            expected, got = python.receive(event, now, ranges, travel), c.receive(event, now, ranges, travel)
        assert [on_the_wire(m) for m in expected] == got, f"step {step} at {now:.3f} s: {event!r}"
        assert (c.state, c.errors, c.last_command_seq, c.commands_received, c.boot_id) == (
            python.state, python.errors, python.last_command_seq, python.commands_received, python.boot_id,
        ), f"step {step}"
        assert np.array_equal(c.speed_mm_s, python.speed_mm_s), f"step {step}"
        kinds.update((type(m).__name__, getattr(m, "state", None)) for m in got)
    # The scenario reached every kind of answer and state, so the comparison covered them.
    states = {state for name, state in kinds if name == "Heartbeat"}
    assert {RobotState.BOOT, RobotState.STOPPED, RobotState.FAULT, RobotState.IDLE, RobotState.RUNNING} <= states
    assert {("SensorReport", None), ("Odometry", None)} <= kinds


def test_a_command_whose_crc8_fails_is_refused_counted_and_answered_by_nothing():
    robot = AsMessages(3, "can")
    robot.boot(0.0, TRAVEL)
    arbitration_id, data = encode_can(Command(3, 1, (50.0, 50.0), CLEAR))
    bad = can.Message(arbitration_id=arbitration_id, data=data[:-1] + bytes([data[-1] ^ 0x40]), is_extended_id=False)
    assert robot.c.receive_wire(bad, 0.01, RANGES, TRAVEL) == []
    assert robot.frames_refused == 1 and robot.commands_received == 0 and robot.state is RobotState.STOPPED
    other = can.Message(arbitration_id=arbitration_id + 1, data=data, is_extended_id=False)  # robot 4's id
    assert robot.c.receive_wire(other, 0.02, RANGES, TRAVEL) == [] and robot.frames_refused == 1
    good = can.Message(arbitration_id=arbitration_id, data=data, is_extended_id=False)
    out = robot.c.receive_wire(good, 0.03, RANGES, TRAVEL)
    assert [type(s.message).__name__ for s in out] == ["SensorLow", "SensorHigh", "Odometry"]
    assert robot.state is RobotState.RUNNING and robot.speed_mm_s.tolist() == [50.0, 50.0]


@pytest.mark.parametrize("payload", [b"", b"\x07", bytes(8)], ids=["empty", "bad reason", "long"])
def test_any_frame_on_the_emergency_stop_identifier_latches_the_c_firmware(payload):
    robot = AsMessages(3, "can")
    robot.boot(0.0, TRAVEL)
    robot.receive(Command(3, 1, (50.0, 50.0), CLEAR), 0.01, RANGES, TRAVEL)
    assert robot.state is RobotState.RUNNING
    out = robot.c.receive_wire(can.Message(arbitration_id=0, data=payload, is_extended_id=False), 0.02, RANGES, TRAVEL)
    assert robot.state is RobotState.STOPPED and not robot.speed_mm_s.any()
    assert [type(s.message) for s in out] == [Heartbeat] and out[0].message.state is RobotState.STOPPED


def test_serial_bytes_in_any_chunking_and_garbage_reach_the_c_decoder_as_frames():
    robot = AsMessages(3, "serial")
    robot.boot(0.0, TRAVEL)
    stream = b"\x13\x37\x00" + encode_frame(Command(3, 7, (20.0, -20.0), CLEAR)) + b"\x01" * 300 + b"\x00"
    stream += encode_frame(Command(5, 8, (1.0, 1.0), CLEAR)) + encode_frame(Command(3, 9, (30.0, 30.0)))
    sent = []
    for start in range(0, len(stream), 5):
        sent += robot.c.receive_wire(stream[start:start + 5], 0.01, RANGES, TRAVEL)
    reports = [s.message for s in sent if type(s.message) is SensorReport]
    assert [r.seq for r in reports] == [7, 9]  # robot 5's frame is another robot's on a shared line
    assert robot.speed_mm_s.tolist() == [30.0, 30.0]
    assert robot.frames_refused == 2  # the garbage and the overlong run, each one frame
    assert all(s.wire.endswith(b"\x00") and b"\x00" not in s.wire[:-1] for s in sent)


def test_a_motor_fault_holds_the_c_firmware_in_fault_until_cleared_with_the_fault_gone():
    robot = AsMessages(3, "can_fd")
    robot.boot(0.0, TRAVEL)
    robot.receive(Command(3, 1, (50.0, 50.0), CLEAR), 0.01, RANGES, TRAVEL)
    robot.hardware = HealthFlags.MOTOR_FAULT
    (beat,) = robot.poll(0.02, TRAVEL)
    assert beat.state is RobotState.FAULT and beat.errors == HealthFlags.MOTOR_FAULT and not robot.speed_mm_s.any()
    for seq, flags in ((2, CommandFlags.ENABLE), (3, CLEAR)):  # neither drives while the fault is there
        report, _ = robot.receive(Command(3, seq, (50.0, 50.0), flags), 0.02 + seq / 100, RANGES, TRAVEL)
        assert report.status == SensorStatus.FAULT and robot.state is RobotState.FAULT and not robot.speed_mm_s.any()
    robot.hardware = HealthFlags(0)
    report, _ = robot.receive(Command(3, 4, (50.0, 50.0), CommandFlags.ENABLE), 0.07, RANGES, TRAVEL)
    assert robot.state is RobotState.FAULT  # a mended motor still needs CLEAR_FAULTS
    report, odometry = robot.receive(Command(3, 5, (50.0, 50.0), CLEAR), 0.08, RANGES, TRAVEL)
    assert report.status == SensorStatus.MOTORS_ENABLED and robot.state is RobotState.RUNNING
    assert type(odometry) is Odometry and odometry.seq == 5


def test_range_codes_follow_the_python_firmware():
    codes = range_codes(np.array([0.4, 0.5, 2.5, -0.1, np.nan, 4093.4, 4093.5, np.inf]))
    assert codes.tolist() == [0, 1, 3, 4094, 4094, 4093, 4095, 4095]


def test_a_missing_compiler_or_library_is_a_clear_error(monkeypatch, tmp_path):
    monkeypatch.setenv("CC", str(tmp_path / "no-such-cc"))
    with pytest.raises(FirmwareBuildError, match="did not compile|cannot build"):
        c_library.build_library(tmp_path / "build")
    monkeypatch.setenv(c_library.LIBRARY_ENV, str(tmp_path / "missing.so"))
    with pytest.raises(FirmwareBuildError, match="names no file"):
        c_library.library_path()


@pytest.mark.parametrize("option", [dict(watchdog_s=70.0), dict(heartbeat_s=0.0001), dict(odometry_every=0)])
def test_settings_the_c_firmware_cannot_hold_are_refused(option):
    with pytest.raises(ValueError, match="CRobotFirmware"):
        CRobotFirmware(3, **option)
