"""The C firmware (c/colony_firmware.c) through its ctypes binding: the robot's safety rules, with
every unit put to it as it is on the wire, corrupt ones too."""

import ctypes
import hashlib
import os
import struct

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from firmware_protocol import Command, CommandFlags, EmergencyStop, FirmwareBuildError, HealthFlags, RobotState
from firmware_protocol import SensorStatus, StopReason
from firmware_protocol import encode_can, encode_frame
from firmware_protocol.mock import CRobotFirmware
from firmware_protocol.mock import c_library
from firmware_protocol.mock.c_firmware import range_codes
from firmware_protocol.mock.robot_firmware import CanFrame, RobotFirmware
from firmware_protocol.wire.auth import secure_command, secure_release
from firmware_protocol.wire.cobs import cobs_encode
from firmware_protocol.wire.crc import crc16
from firmware_protocol.wire.messages import Release
from firmware_protocol.wire.serial_frame import decode_frame
from firmware_protocol.wire.can_codec import decode_can
from firmware_protocol.wire.vocabulary import LatchReason

pytestmark = pytest.mark.usefixtures("c_firmware_library")

RANGES = np.array([100, 200, 300, 400, 500, 600, 700], np.float32)
TRAVEL = np.array([1000.0, 2000.0])
DRIVE = CommandFlags.ENABLE
KEY = bytes(range(16))


class Robot:
    """One C robot on a wire, with the host's encoding at hand and a clock in whole ms."""

    def __init__(self, wire="can", **options):
        self.fw = CRobotFirmware(3, wire=wire, seed=7, **options)
        self.wire = wire
        self.ms = 0
        self.sent = self.decoded(self.fw.boot(0.0, TRAVEL))

    def unit(self, message):
        if self.wire == "serial":
            return encode_frame(message)
        ident, data = encode_can(message)
        return CanFrame(ident, bytes(data), self.wire == "can_fd")

    def put(self, unit, after_ms=1):
        self.ms += after_ms
        return self.decoded(self.fw.receive(unit, self.ms / 1000, RANGES, TRAVEL))

    def send(self, message, after_ms=1):
        return self.put(self.unit(message), after_ms)

    def tick(self, after_ms=1):
        self.ms += after_ms
        return self.decoded(self.fw.tick(self.ms / 1000, TRAVEL))

    def release(self, first_seq=1):
        snap = self.fw.snapshot()
        return self.send(Release(3, snap.boot_id, snap.session, first_seq))

    @staticmethod
    def decoded(units):
        return [decode_frame(u[:-1]).message if isinstance(u, bytes) else decode_can(u.arbitration_id, u.data, is_fd=u.fd)
                for u in units]

    @property
    def speed(self):
        return self.fw.speed_mm_s.tolist()

    @property
    def counters(self):
        return self.fw.snapshot().counters


def names(messages):
    return [type(m).__name__ for m in messages]


def test_the_binding_is_a_robot_firmware_and_boots_latched_with_its_hello():
    robot = Robot("can_fd", unique_id=0xDEADBEEF, build_id=0x123456)
    assert isinstance(robot.fw, RobotFirmware)
    assert names(robot.sent) == ["Heartbeat", "Status", "Identity", "ReceiveCounters", "SafetyCounters"]
    status, identity = robot.sent[1], robot.sent[2]
    snap = robot.fw.snapshot()
    assert snap.state is RobotState.STOPPED and snap.latch_reason is LatchReason.BOOT
    assert (status.boot_id, status.session, status.latch_reason) == (snap.boot_id, snap.session, LatchReason.BOOT)
    assert (identity.unique_id, identity.build_id, identity.protocol_version) == (0xDEADBEEF, 0x123456, 3)
    # Latched from boot: an ENABLE command is answered but drives nothing until a release.
    assert names(robot.send(Command(3, 1, (50.0, 50.0), DRIVE))) == ["SensorReport", "Odometry"]
    assert robot.speed == [0.0, 0.0]
    assert names(robot.release(first_seq=2)) == ["Status"] and robot.fw.state is RobotState.IDLE
    robot.send(Command(3, 2, (50.0, 50.0), DRIVE), after_ms=5)  # the ramp's clock starts at the release
    assert robot.speed == [50.0, 50.0] and robot.fw.latch_reason is LatchReason.NONE


def test_the_colony_s_firmware_table_makes_it_from_firmware_settings():
    from firmware_protocol.mock.firmwares import firmware_kind
    from firmware_protocol.mock.settings import FirmwareSettings

    fw = firmware_kind("c").make(3, FirmwareSettings(max_speed_mm_s=120, status_every=2), seed=np.random.SeedSequence(4),
                                 unique_id=77, wire="serial")
    assert isinstance(fw, RobotFirmware) and fw.settings.max_speed_mm_s == 120 and not fw.booted
    assert fw.last_kick_s == -np.inf and fw.next_event_s() == np.inf
    fw.boot(1.0, TRAVEL)
    fw.tick(1.001, TRAVEL)
    assert fw.last_kick_s == pytest.approx(1.001)  # a poll within its budget kicked
    fw.note_overrun(3)
    assert fw.snapshot().counters.overruns == 3 and fw.snapshot().counters.frames == 0


@pytest.mark.parametrize("length", [0, 1, 2, 5, 17, 64, 65, 100, 200])
def test_the_c_mac_is_keyed_blake2s_as_hashlib_computes_it(length):
    library = c_library.load_library()
    rng = np.random.default_rng(length)
    for _ in range(40):
        key, data = rng.bytes(16), rng.bytes(int(rng.integers(0, length + 1)))
        expected = int.from_bytes(hashlib.blake2s(data, key=key, digest_size=4).digest(), "little")
        assert library.colony_auth_tag(key, data, len(data)) == expected, (key.hex(), data.hex())


@settings(max_examples=60, deadline=None)
@given(st.lists(st.tuples(st.integers(0, 120), st.integers(-32768, 32767), st.integers(-32768, 32767),
                          st.sampled_from([0, 1, 1, 1, 2, 3]), st.sampled_from(["command", "tick", "release", "stop"])),
                min_size=1, max_size=60),
       st.sampled_from(["can", "serial"]))
def test_arbitrary_command_sequences_never_exceed_the_speed_limit_nor_the_ramp(steps, wire):
    robot = Robot(wire, max_speed_mm_s=250, ramp_mm_s_per_ms=7)
    previous, changed_ms, seq = [0.0, 0.0], 0, 0
    for after_ms, left, right, flags, what in steps:
        if what == "command":
            seq += 1
            robot.send(Command(3, seq & 0xFFFF, (float(left), float(right)), CommandFlags(flags)), after_ms)
        elif what == "release":
            robot.release(first_seq=(seq + 1) & 0xFFFF)
        elif what == "stop":
            robot.send(EmergencyStop(), after_ms)
        else:
            robot.tick(after_ms)
        speed = robot.speed
        assert max(abs(v) for v in speed) <= 250
        if speed != previous:
            if speed != [0.0, 0.0]:
                allowed = 7 * (robot.ms - changed_ms)
                assert all(abs(a - b) <= allowed for a, b in zip(speed, previous)), (previous, speed, allowed)
            previous, changed_ms = speed, robot.ms


def test_random_payloads_on_the_command_id_never_drive_a_wheel_beyond_the_limit():
    robot = Robot("can")
    robot.release()
    rng = np.random.default_rng(3)
    ident = encode_can(Command(3, 1, (0.0, 0.0)))[0]
    fastest, driven = 0.0, 0
    for k in range(20000):
        if k % 2:
            data = rng.bytes(8)
        else:  # valid frames with any speeds: the CRC passes, only the clamp stands between them and the wheels
            speeds = rng.integers(-32768, 32768, 2).astype(float)
            data = encode_can(Command(3, k & 0xFFFF, speeds, DRIVE))[1]
        robot.fw.receive(CanFrame(ident, bytes(data)), k / 1000, RANGES, TRAVEL)
        speed = np.abs(robot.fw.speed_mm_s).max()
        fastest = max(fastest, speed)
        driven += speed > 0
    assert driven > 1000 and fastest == 300.0
    counters = robot.counters
    assert counters.speed_clamps > 1000 and counters.crc_failures > 9000


@pytest.mark.parametrize("wire", ["can", "serial"])
def test_a_replayed_release_or_enable_never_releases_a_latch(wire):
    robot = Robot(wire)
    old = [robot.unit(Release(3, robot.fw.boot_id, robot.fw.session, 1))]
    robot.put(old[0])
    for seq in range(1, 6):
        old.append(robot.unit(Command(3, seq, (100.0, 100.0), DRIVE)))
        robot.put(old[-1], after_ms=20)
    assert robot.speed == [100.0, 100.0]
    session = robot.fw.session
    robot.send(EmergencyStop())
    assert robot.fw.state is RobotState.STOPPED and robot.fw.session == session + 1
    for unit in old * 3:  # the host's frames before the stop, over and over
        assert [m for m in robot.put(unit) if type(m).__name__.startswith("Sensor")] == []
        assert robot.speed == [0.0, 0.0] and robot.fw.state is RobotState.STOPPED
    counters = robot.counters
    assert counters.stale_releases == 3 and counters.stale_commands == 15
    # A release of the current session does it, and only commands after first_seq count.
    robot.release(first_seq=100)
    robot.put(old[-1])
    assert robot.speed == [0.0, 0.0]
    robot.send(Command(3, 100, (80.0, 80.0), DRIVE), after_ms=5)
    assert robot.speed == [80.0, 80.0]


@pytest.mark.parametrize("wire", ["can", "serial"])
@pytest.mark.parametrize("payload", [b"", b"\x07", b"\xff", bytes(8), b"\x00\x01"], ids=["empty", "7", "255", "long", "two"])
def test_a_stop_with_an_unknown_reason_or_length_latches_and_is_counted(wire, payload):
    robot = Robot(wire)
    robot.release()
    robot.send(Command(3, 1, (50.0, 50.0), DRIVE))
    if wire == "can":
        unit = CanFrame(0, payload)
    else:
        raw = struct.pack("<BBBH", 3, 0, 0, 9) + payload
        unit = cobs_encode(raw + crc16(raw).to_bytes(2, "big")) + b"\x00"
    out = robot.put(unit)
    assert robot.fw.state is RobotState.STOPPED and robot.speed == [0.0, 0.0]
    assert names(out)[:2] == ["Heartbeat", "Status"] and out[1].latch_reason is LatchReason.EMERGENCY_STOP
    assert robot.counters.unknown_stops == 1 and out[1].unknown_stops == 1
    robot.send(EmergencyStop())  # a known reason: latched again, not counted
    assert robot.counters.unknown_stops == 1


@pytest.mark.parametrize("wire", ["can", "serial"])
def test_a_stop_latches_in_the_receive_interrupt_with_the_ring_full(wire):
    robot = Robot(wire)
    robot.release()
    robot.send(Command(3, 1, (120.0, 120.0), DRIVE))
    robot.fw.hold_receive(True)  # the main loop is busy: nothing leaves the ring
    for seq in range(2, 40):
        robot.send(Command(3, seq, (120.0, 120.0), DRIVE))
    assert robot.counters.overruns > 0 and robot.speed == [120.0, 120.0]
    robot.send(EmergencyStop())
    assert robot.speed == [0.0, 0.0]  # braked in the interrupt, the main loop still held
    robot.fw.hold_receive(False)
    out = robot.tick()
    assert robot.fw.state is RobotState.STOPPED and robot.fw.latch_reason is LatchReason.EMERGENCY_STOP
    assert "Status" in names(out) and robot.speed == [0.0, 0.0]
    if wire == "can":  # 38 commands while held: 16 fit the ring, 22 were dropped and reported
        assert (robot.counters.overruns, robot.counters.frames) == (22, 1 + 1 + 16 + 1)


@pytest.mark.parametrize("wire", ["can", "serial"])
def test_a_release_queued_before_a_stop_does_not_undo_it(wire):
    robot = Robot(wire)
    robot.fw.hold_receive(True)  # the main loop is busy: the release and command wait in the ring
    robot.release(first_seq=1)
    robot.send(Command(3, 1, (120.0, 120.0), DRIVE))
    robot.send(EmergencyStop())  # braked in the interrupt, ahead of the frames queued before it
    assert robot.speed == [0.0, 0.0]
    robot.fw.hold_receive(False)
    robot.tick()
    assert robot.fw.state is RobotState.STOPPED and robot.fw.latch_reason is LatchReason.EMERGENCY_STOP
    assert robot.speed == [0.0, 0.0]


def test_a_poll_over_its_budget_does_not_kick_the_hardware_watchdog():
    robot = Robot("can", poll_budget_ms=5)
    robot.tick()
    kicks, kicked_at = robot.fw.kicks, robot.fw.last_kick_s
    assert kicks >= 1 and kicked_at == pytest.approx(robot.ms / 1000)
    robot.fw.hang(0.006)  # a HAL call that takes 6 ms
    robot.tick()
    assert robot.fw.kicks == kicks and robot.fw.last_kick_s == kicked_at
    robot.fw.hang(0.005)  # within budget
    robot.tick()
    assert robot.fw.kicks == kicks + 1


def test_a_hung_hal_call_while_driving_latches_on_the_software_watchdog_too():
    robot = Robot("can")
    robot.release()
    robot.send(Command(3, 1, (60.0, 60.0), DRIVE))
    robot.fw.hang(0.5)
    robot.tick()
    assert robot.speed == [0.0, 0.0] and robot.fw.latch_reason is LatchReason.WATCHDOG
    assert robot.counters.watchdog_trips == 1 and HealthFlags.WATCHDOG_TRIPPED in robot.fw.errors


@pytest.mark.parametrize("wire", ["can_fd", "serial"])
def test_a_robot_that_requires_authentication_takes_only_fresh_authentic_frames(wire):
    robot = Robot(wire, auth_key=KEY, require_auth=True)
    boot, session = robot.fw.boot_id, robot.fw.session
    robot.send(Release(3, boot, session, 1))
    robot.send(Command(3, 1, (50.0, 50.0), DRIVE))
    assert robot.fw.state is RobotState.STOPPED and robot.counters.unauthenticated == 2
    wrong = secure_release(Release(3, boot, session, 1), bytes(16), boot, 10)
    robot.send(wrong)
    assert robot.fw.state is RobotState.STOPPED and robot.counters.unauthenticated == 3
    robot.send(secure_release(Release(3, boot, session, 1), KEY, boot, 10))
    assert robot.fw.state is RobotState.IDLE
    good = secure_command(Command(3, 1, (50.0, 50.0), DRIVE), KEY, boot, 11)
    robot.send(good, after_ms=5)
    assert robot.speed == [50.0, 50.0]
    robot.send(secure_command(Command(3, 2, (90.0, 90.0), DRIVE), KEY, boot, 11))  # freshness not above the last
    robot.send(secure_command(Command(3, 3, (90.0, 90.0), DRIVE), KEY, boot ^ 1, 12))  # signed for another boot
    assert robot.speed == [50.0, 50.0] and robot.counters.unauthenticated == 5
    robot.send(EmergencyStop())  # the stop needs no MAC
    assert robot.fw.state is RobotState.STOPPED


def test_require_auth_on_classic_can_is_refused():
    with pytest.raises(ValueError, match="CAN FD or serial"):
        CRobotFirmware(3, wire="can", auth_key=KEY, require_auth=True)


@pytest.mark.parametrize("wire", ["can", "serial"])
def test_refused_counts_match_what_was_sent(wire):
    robot = Robot(wire)
    robot.release()
    rng = np.random.default_rng(5)
    crc, length = 0, 0
    for seq in range(1, 41):
        message = Command(3, seq, (10.0, 10.0), DRIVE)
        if wire == "can":
            ident, data = encode_can(message)
            data = bytearray(data)
            if seq % 2:
                data[int(rng.integers(0, 7))] ^= 1 << int(rng.integers(0, 8))
                crc += 1
            else:
                data = data[:int(rng.integers(0, 8))]
                length += 1
            unit = CanFrame(ident, bytes(data))
        else:
            frame = bytearray(encode_frame(message))
            if seq % 2:
                frame[3] ^= 0x10 if frame[3] ^ 0x10 else 0x20  # a payload byte, never to a delimiter
                crc += 1
            else:
                frame = frame[:5] + b"\x00"  # cut short
                length += 1
            unit = bytes(frame)
        assert robot.put(unit) == [] or wire == "serial"
    before = robot.counters
    assert (before.crc_failures, before.length_failures) == (crc, length)
    assert before.frames == 1 + 40  # the release, then every damaged frame


def test_status_identity_and_counters_follow_every_status_every_th_heartbeat():
    robot = Robot("can_fd", status_every=3, heartbeat_s=0.05)
    robot.release()
    robot.send(Command(3, 1, (0.0, 0.0), CommandFlags(0)))  # released, idle
    beats = []
    for _ in range(7):
        beats.append(names(robot.tick(after_ms=50)))
    periodic = ["Heartbeat", "Status", "Identity", "ReceiveCounters", "SafetyCounters"]
    assert sorted(beats).count(periodic) == 2 and ["Heartbeat"] in beats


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


@pytest.mark.parametrize("option", [dict(watchdog_s=70.0), dict(heartbeat_s=0.0001), dict(odometry_every=0),
                                    dict(max_speed_mm_s=40000), dict(ramp_mm_s_per_ms=0), dict(auth_key=b"short")])
def test_settings_the_c_firmware_cannot_hold_are_refused(option):
    with pytest.raises(ValueError, match="CRobotFirmware"):
        CRobotFirmware(3, **option)


# --- Rules pinned down exactly (each kills hand-made mutants of the C code: tests/firmware_protocol/c/hand_mutations.py)


def _toward(applied, target, step):
    return [t if abs(t - a) <= step else a + step * (1 if t > a else -1) for a, t in zip(applied, target)]


def test_the_ramp_moves_both_wheels_to_the_target_at_its_rate_on_polls_alone():
    robot = Robot("can")
    robot.release()
    robot.send(Command(3, 1, (0.0, 0.0), CommandFlags(0)), after_ms=30)  # idle: the ramp's clock starts here
    expected = [0.0, 0.0]
    for seq, target, after_ms in ((2, [200.0, 60.0], 2), (3, [-50.0, 60.0], 1)):
        robot.send(Command(3, seq, tuple(target), DRIVE), after_ms)
        expected = _toward(expected, target, 20 * after_ms)
        assert robot.speed == expected
        while expected != target:  # only polls from here on, every 1 ms as next_event_s asks
            assert robot.fw.next_event_s() == pytest.approx((robot.ms + 1) / 1000)
            robot.tick()
            expected = _toward(expected, target, 20)
            assert robot.speed == expected, robot.ms
        assert robot.fw.next_event_s() > (robot.ms + 1) / 1000 + 1e-9  # reached: no more 1 ms ticks
    assert (robot.counters.ramp_clamps, robot.counters.speed_clamps) == (2, 0)


def test_the_limit_and_the_ramp_count_exactly_the_commands_they_cut():
    robot = Robot("can")
    robot.release()
    robot.send(Command(3, 1, (300.0, -300.0), DRIVE), after_ms=50)  # exactly at the limit, reachable at once
    assert robot.speed == [300.0, -300.0]
    assert (robot.counters.speed_clamps, robot.counters.ramp_clamps) == (0, 0)
    robot.send(Command(3, 2, (-1000.0, 300.0), DRIVE), after_ms=30)  # -1000 cut to -300; both exactly one step away
    assert robot.speed == [-300.0, 300.0]
    assert (robot.counters.speed_clamps, robot.counters.ramp_clamps) == (1, 0)
    robot.send(Command(3, 3, (300.0, 300.0), DRIVE), after_ms=1)
    assert robot.speed == [-280.0, 300.0]
    assert (robot.counters.speed_clamps, robot.counters.ramp_clamps) == (1, 1)


def test_the_ramp_step_counts_at_most_watchdog_ms():
    robot = Robot("can", ramp_mm_s_per_ms=1)  # watchdog 100 ms
    robot.release()
    robot.send(Command(3, 1, (250.0, -250.0), DRIVE), after_ms=500)
    assert robot.speed == [100.0, -100.0]
    robot.tick()
    assert robot.speed == [101.0, -101.0]


def test_braking_is_immediate_and_the_ramp_counts_from_the_brake():
    robot = Robot("can")
    robot.release()
    robot.send(Command(3, 1, (100.0, 100.0), DRIVE), after_ms=50)
    assert robot.speed == [100.0, 100.0]
    robot.send(Command(3, 2, (100.0, 100.0), CommandFlags(0)), after_ms=2)  # no ENABLE: zero at once
    assert robot.speed == [0.0, 0.0] and robot.fw.state is RobotState.IDLE
    robot.send(Command(3, 3, (300.0, 300.0), DRIVE), after_ms=2)
    assert robot.speed == [40.0, 40.0]  # 2 ms since the brake, not since the last ramp step


def test_a_stop_command_latches_for_host_stop_tells_the_host_and_moves_the_session_once():
    robot = Robot("can")
    robot.release()
    robot.send(Command(3, 1, (100.0, 100.0), DRIVE), after_ms=50)
    session = robot.fw.session
    out = robot.send(Command(3, 2, (100.0, 100.0), CommandFlags.STOP | DRIVE))
    assert robot.speed == [0.0, 0.0] and robot.fw.state is RobotState.STOPPED
    assert robot.fw.latch_reason is LatchReason.HOST_STOP and robot.fw.session == (session + 1) & 0xFFFF
    assert names(out) == ["Heartbeat", "Status", "Identity", "SensorLow", "SensorHigh", "Odometry"]
    assert (out[1].latch_reason, out[1].session) == (LatchReason.HOST_STOP, robot.fw.session)
    robot.send(Command(3, 3, (0.0, 0.0), CommandFlags.STOP))  # already latched: the session stays
    robot.send(EmergencyStop())
    assert robot.fw.session == (session + 1) & 0xFFFF and robot.fw.latch_reason is LatchReason.EMERGENCY_STOP
    robot.send(Command(3, 4, (100.0, 100.0), DRIVE))
    assert robot.speed == [0.0, 0.0]


def test_a_motor_fault_is_told_at_once_and_holds_through_stops_and_releases():
    robot = Robot("can")
    robot.release()
    robot.send(Command(3, 1, (100.0, 100.0), DRIVE), after_ms=50)
    robot.fw.hardware = HealthFlags.MOTOR_FAULT
    out = robot.tick()
    assert robot.speed == [0.0, 0.0] and robot.fw.state is RobotState.FAULT
    assert names(out)[:2] == ["Heartbeat", "Status"] and out[0].state is RobotState.FAULT
    assert out[1].latch_reason is LatchReason.MOTOR_FAULT
    out = robot.send(EmergencyStop())
    assert robot.fw.state is RobotState.FAULT and out[0].state is RobotState.FAULT
    assert robot.fw.latch_reason is LatchReason.EMERGENCY_STOP
    robot.release()  # the fault is still there
    assert robot.fw.state is RobotState.FAULT
    robot.fw.hardware = HealthFlags(0)
    robot.release()
    assert robot.fw.state is RobotState.IDLE and robot.fw.latch_reason is LatchReason.NONE


def test_a_new_health_flag_is_told_once_at_once_and_bus_error_with_the_next_heartbeat_only():
    robot = Robot("can")  # hello at 0 ms, heartbeats every 100 ms
    robot.fw.hardware = HealthFlags.SENSOR_FAULT
    out = robot.tick(after_ms=10)
    assert names(out)[0] == "Heartbeat" and out[0].errors == HealthFlags.SENSOR_FAULT  # next one due at 110 ms
    assert robot.tick(after_ms=10) == []  # told already
    robot.fw.hardware = HealthFlags.SENSOR_FAULT | HealthFlags.BUS_ERROR
    assert robot.tick(after_ms=10) == []  # a bus error waits for the heartbeat
    robot.fw.hardware = HealthFlags.SENSOR_FAULT
    assert robot.tick(after_ms=79) == []
    out = robot.tick(after_ms=1)
    assert names(out)[0] == "Heartbeat" and out[0].errors == HealthFlags.SENSOR_FAULT | HealthFlags.BUS_ERROR
    out = robot.tick(after_ms=100)
    assert names(out)[0] == "Heartbeat" and out[0].errors == HealthFlags.SENSOR_FAULT  # reported once


def test_the_freshness_window_is_half_the_seq_space():
    robot = Robot("can")
    robot.release(first_seq=101)  # newest is 100
    assert robot.send(Command(3, 100 + 0x8000, (0.0, 0.0), CommandFlags(0))) == []
    assert robot.counters.stale_commands == 1
    assert names(robot.send(Command(3, 100 + 0x7FFF, (0.0, 0.0), CommandFlags(0))))[0] == "SensorLow"
    assert robot.send(Command(3, 100 + 0x7FFF, (0.0, 0.0), CommandFlags(0))) == []
    assert robot.counters.stale_commands == 2 and robot.fw.last_command_seq == 100 + 0x7FFF


@pytest.mark.parametrize("seq", [0, 1, 0x8000, 0xFFFF])
def test_the_first_command_after_boot_is_fresh_whatever_its_seq(seq):
    robot = Robot("can")
    assert names(robot.send(Command(3, seq, (0.0, 0.0), DRIVE))) == ["SensorLow", "SensorHigh", "Odometry"]
    assert robot.fw.last_command_seq == seq and robot.counters.stale_commands == 0


def test_a_release_after_boot_makes_only_commands_from_first_seq_on_fresh():
    robot = Robot("can")
    robot.release(first_seq=100)
    assert robot.send(Command(3, 50, (80.0, 80.0), DRIVE), after_ms=50) == []
    assert robot.speed == [0.0, 0.0] and robot.counters.stale_commands == 1
    robot.send(Command(3, 100, (80.0, 80.0), DRIVE))
    assert robot.speed == [80.0, 80.0]


def test_a_release_while_released_is_answered_and_ignored():
    robot = Robot("can")
    robot.release()
    robot.send(Command(3, 10, (50.0, 50.0), DRIVE), after_ms=50)
    out = robot.release(first_seq=1)
    assert names(out) == ["Status"] and robot.fw.state is RobotState.RUNNING and robot.speed == [50.0, 50.0]
    assert robot.send(Command(3, 5, (90.0, 90.0), DRIVE)) == [] and robot.speed == [50.0, 50.0]
    assert robot.counters.stale_releases == 0


def test_odometry_follows_every_odometry_every_th_command_and_counts_from_boot():
    robot = Robot("can", odometry_every=3)  # booted at travel (1000, 2000)
    odometry = []
    for seq in range(1, 8):
        robot.ms += 1
        units = robot.fw.receive(robot.unit(Command(3, seq, (0.0, 0.0), CommandFlags(0))), robot.ms / 1000, RANGES,
                                 np.array([1500.0, 2600.0]))
        odometry += [(m.seq, m.travel_mm.tolist()) for m in robot.decoded(units) if type(m).__name__ == "Odometry"]
    assert odometry == [(3, [500.0, 600.0]), (6, [500.0, 600.0])]


def test_the_watchdog_trips_one_ms_after_watchdog_ms_and_every_obeyed_command_restarts_it():
    robot = Robot("can")  # watchdog 100 ms
    robot.release()
    for seq in range(1, 11):
        robot.send(Command(3, seq, (50.0, 50.0), DRIVE), after_ms=60)
        assert robot.fw.state is RobotState.RUNNING, seq
    robot.tick(after_ms=100)
    assert robot.fw.state is RobotState.RUNNING and robot.speed == [50.0, 50.0]
    out = robot.tick()
    assert robot.fw.state is RobotState.STOPPED and robot.speed == [0.0, 0.0]
    assert names(out)[:2] == ["Heartbeat", "Status"] and out[1].latch_reason is LatchReason.WATCHDOG
    assert HealthFlags.WATCHDOG_TRIPPED in robot.fw.errors and out[1].watchdog_trips == 1
    robot.release(first_seq=11)
    assert robot.fw.state is RobotState.IDLE and HealthFlags.WATCHDOG_TRIPPED not in robot.fw.errors


def test_the_stop_input_latches_is_told_once_and_holds_off_releases():
    robot = Robot("can")
    robot.fw.stop_input = True  # pressed while latched for BOOT: a new reason, told
    out = robot.tick()
    assert names(out)[:2] == ["Heartbeat", "Status"] and out[1].latch_reason is LatchReason.STOP_INPUT
    robot.fw.stop_input = False
    robot.release()
    robot.send(Command(3, 1, (100.0, 100.0), DRIVE), after_ms=50)
    robot.fw.stop_input = True
    out = robot.tick()
    assert robot.speed == [0.0, 0.0] and robot.fw.state is RobotState.STOPPED
    assert names(out)[:2] == ["Heartbeat", "Status"] and robot.fw.latch_reason is LatchReason.STOP_INPUT
    assert robot.tick() == []  # still pressed: told already
    assert names(robot.release(first_seq=2)) == ["Status"]
    assert robot.fw.state is RobotState.STOPPED and robot.counters.stale_releases == 0
    robot.fw.stop_input = False
    robot.release(first_seq=2)
    assert robot.fw.state is RobotState.IDLE


def test_heartbeats_keep_their_schedule_and_counters_follow_every_status_every_th():
    robot = Robot("can", status_every=3)  # latched from boot: Status and Identity with every heartbeat
    latched = ["Heartbeat", "Status", "Identity"]
    periodic = [*latched, "ReceiveCounters", "SafetyCounters"]
    # (after ms, what it sends): due every 100 ms from the hello at 0, which carries the counters and
    # counts as the first of every status_every; a late poll does not move the schedule.
    for after_ms, expected in ((99, []), (1, latched), (103, latched), (96, []), (1, periodic), (100, latched),
                               (100, latched), (100, periodic)):
        assert names(robot.tick(after_ms)) == expected, robot.ms


def test_the_counters_sent_carry_what_the_interrupt_and_the_hal_counted():
    robot = Robot("can_fd", status_every=1)
    note_bus_off = robot.fw._lib.colony_fw_note_bus_off
    note_bus_off.argtypes, note_bus_off.restype = [ctypes.c_void_p], None
    boot, session = robot.fw.boot_id, robot.fw.session
    robot.send(Release(3, boot, session ^ 1, 1))
    robot.send(Release(3, boot ^ 1, session, 1))
    robot.send(Release(3, boot, session, 1))
    for seq in (1, 2, 2):
        robot.send(Command(3, seq, (10.0, 10.0), DRIVE))
    robot.fw.hold_receive(True)
    for seq in range(3, 23):  # 16 fit the ring, 4 are dropped
        robot.send(Command(3, seq, (10.0, 10.0), DRIVE))
    robot.send(EmergencyStop(reason=200))  # taken in the interrupt
    robot.fw.hold_receive(False)
    robot.tick()
    note_bus_off(robot.fw._fw)
    note_bus_off(robot.fw._fw)
    out = robot.tick(after_ms=100)
    assert names(out) == ["Heartbeat", "Status", "Identity", "ReceiveCounters", "SafetyCounters"]
    status, received, safety = out[1], out[3], out[4]
    counters = robot.counters
    assert (received.frames, received.overruns) == (counters.frames, counters.overruns) == (3 + 3 + 16 + 1, 4)
    assert (safety.stale_releases, safety.stale_commands) == (2, 1)
    assert (status.unknown_stops, status.bus_off_count, counters.bus_off_count) == (1, 2, 2)


def test_a_sensor_report_says_motors_enabled_only_while_running_and_keeps_no_echo_and_blocked():
    robot = Robot("can_fd")
    robot.release()
    ranges = np.array([100, 5000, np.nan, 400, 500, 600, 700], np.float32)  # 5000: no echo; nan: blocked

    def report(seq, flags):
        robot.ms += 50
        units = robot.fw.receive(robot.unit(Command(3, seq, (20.0, 20.0), flags)), robot.ms / 1000, ranges, TRAVEL)
        return next(m for m in robot.decoded(units) if type(m).__name__ == "SensorReport")

    idle = report(1, CommandFlags(0))
    assert SensorStatus.MOTORS_ENABLED not in idle.status and (idle.no_echo, idle.blocked) == (0b10, 0b100)
    assert SensorStatus.MOTORS_ENABLED in report(2, DRIVE).status


def _serial_stop(robot_id, payload, damage=False):
    raw = struct.pack("<BBBH", 3, 0, robot_id, 9) + payload
    check = crc16(raw) ^ (1 if damage else 0)
    return cobs_encode(raw + check.to_bytes(2, "big")) + b"\x00"


def test_a_stop_addressed_to_this_robot_latches_and_one_with_a_bad_crc_does_not():
    robot = Robot("serial")
    robot.release()
    robot.send(Command(3, 1, (60.0, 60.0), DRIVE), after_ms=50)
    robot.put(_serial_stop(4, b"\x00"))  # another robot's
    robot.put(_serial_stop(3, b"\x00", damage=True))
    assert robot.fw.state is RobotState.RUNNING and robot.counters.crc_failures == 1
    robot.put(_serial_stop(3, b"\x00"))
    assert robot.fw.state is RobotState.STOPPED and robot.fw.latch_reason is LatchReason.EMERGENCY_STOP


@pytest.mark.parametrize("wire", ["can", "serial"])
def test_the_main_loop_takes_stops_as_the_interrupt_does_when_the_hal_has_no_interrupt_path(wire):
    # colony_fw_on_can / colony_fw_on_serial straight from the "main loop", no receive interrupt in between.
    robot = Robot(wire)
    lib, fw = robot.fw._lib, robot.fw._fw

    def main_loop(unit):
        if wire == "can":
            lib.colony_fw_on_can(fw, unit.arbitration_id, unit.data, len(unit.data), 0)
        else:
            lib.colony_fw_on_serial(fw, unit, len(unit))
        return robot.decoded(robot.fw._take())

    snap = robot.fw.snapshot()
    main_loop(robot.unit(Release(3, snap.boot_id, snap.session, 1)))
    main_loop(robot.unit(Command(3, 1, (60.0, 60.0), DRIVE)))
    assert robot.fw.state is RobotState.RUNNING
    frames = robot.counters.frames
    stop = CanFrame(0, b"\x00\x01") if wire == "can" else _serial_stop(3, b"\x00\x01")  # known byte, wrong length
    out = main_loop(stop)
    assert robot.fw.state is RobotState.STOPPED and robot.speed == [0.0, 0.0] and names(out)[:2] == ["Heartbeat", "Status"]
    assert (robot.counters.unknown_stops, robot.counters.frames) == (1, frames + 1)
    for reason in StopReason:
        main_loop(robot.unit(EmergencyStop(reason)))
    assert (robot.counters.unknown_stops, robot.counters.frames) == (1, frames + 1 + len(StopReason))


@pytest.mark.parametrize("wire", ["can", "serial"])
def test_a_stop_with_a_known_reason_is_not_counted_unknown(wire):
    robot = Robot(wire)
    for reason in StopReason:
        robot.send(EmergencyStop(reason))
    assert robot.counters.unknown_stops == 0 and robot.fw.latch_reason is LatchReason.EMERGENCY_STOP


def test_an_overlong_serial_frame_is_dropped_and_counted_an_overrun_only():
    robot = Robot("serial")
    robot.release()
    before = robot.counters
    robot.put(b"\x55" * 20)
    robot.put(b"\x55" * 20 + b"\x00")
    after = robot.counters
    # never received whole, like a frame the receive ring dropped: an overrun, not a frame
    assert (after.overruns, after.frames) == (before.overruns + 1, before.frames)
    assert (after.length_failures, after.crc_failures) == (before.length_failures, before.crc_failures)
    assert names(robot.send(Command(3, 1, (0.0, 0.0), DRIVE))) == ["SensorReport", "Odometry"]


def test_a_reboot_starts_the_counters_the_seq_and_the_freshness_afresh():
    robot = Robot("serial", auth_key=KEY, require_auth=True)
    boot, session = robot.fw.boot_id, robot.fw.session
    robot.send(secure_release(Release(3, boot, session, 1), KEY, boot, 1000))
    robot.send(secure_command(Command(3, 500, (50.0, 50.0), DRIVE), KEY, boot, 1001), after_ms=50)
    robot.send(Command(3, 501, (50.0, 50.0), DRIVE))  # unauthenticated
    assert robot.speed == [50.0, 50.0] and robot.counters.unauthenticated == 1
    robot.ms += 1
    robot.decoded(robot.fw.boot(robot.ms / 1000, TRAVEL))
    counters = robot.counters
    assert (counters.unauthenticated, counters.frames, counters.speed_clamps) == (0, 0, 0)
    boot, session = robot.fw.boot_id, robot.fw.session
    robot.send(secure_release(Release(3, boot, session, 1), KEY, boot, 5))  # freshness from 0 again
    assert robot.fw.state is RobotState.IDLE
    robot.send(secure_command(Command(3, 3, (40.0, 40.0), DRIVE), KEY, boot, 6), after_ms=50)  # seq below the old boot's
    assert robot.speed == [40.0, 40.0]


def test_a_mac_differing_in_any_byte_is_refused():
    robot = Robot("can_fd", auth_key=KEY, require_auth=True)
    boot, session = robot.fw.boot_id, robot.fw.session
    good = secure_release(Release(3, boot, session, 1), KEY, boot, 10)
    ident, data = encode_can(good)
    for byte in range(12, 16):  # the MAC's 4 bytes
        damaged = bytearray(data)
        damaged[byte] ^= 0x80
        robot.put(CanFrame(ident, bytes(damaged), True))
        assert robot.fw.state is RobotState.STOPPED, byte
    assert robot.counters.unauthenticated == 4
    robot.put(CanFrame(ident, bytes(data), True))
    assert robot.fw.state is RobotState.IDLE


def test_init_refuses_require_auth_on_classic_can_and_a_limit_beyond_the_wire():
    library = c_library.load_library()
    memory = ctypes.create_string_buffer(int(library.colony_mock_robot_size()))

    def init(wire, require_auth, max_speed=300):
        return library.colony_mock_robot_init(ctypes.addressof(memory), 3, wire, 100, 100, 1, 0, 3, max_speed, 20, 10,
                                              5, 0, KEY, require_auth, 0)

    assert init(0, 1) != 0 and init(1, 1) == 0 and init(2, 1) == 0 and init(0, 0) == 0
    assert init(0, 0, 32767) == 0 and init(0, 0, 32768 & 0xFFFF) != 0 and init(0, 0, 0) != 0
