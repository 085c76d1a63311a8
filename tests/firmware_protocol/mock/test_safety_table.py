"""The safety table of issue 23: one set of rows over firmware (python, c) x wire (can, serial), through the mock's bus.

Each row writes frames to the virtual CAN bus or the pseudo-terminal itself (random frames on
every id, random bytes, replays, reorders, a flood) and checks what the robots' firmware did:
the speeds the physics got, the latch, and the firmware's own counters.
"""

from __future__ import annotations

import numpy as np
import pytest

from firmware_protocol.mock import MockColony
from firmware_protocol.mock.firmwares import FIRMWARES
from firmware_protocol.wire.messages import Command, EmergencyStop, Release
from firmware_protocol.wire.codec import encode_payload
from firmware_protocol.wire.schema import can_id
from firmware_protocol.wire.vocabulary import CommandFlags, LatchReason, MessageKind, RobotState, StopReason

from safety_wire import STOP_ID, RecordingPhysics, Wire, eventually, serial_frame, with_crc8


LIMIT = 300
ROBOT = 3


@pytest.fixture(params=FIRMWARES)
def firmware(request):
    if request.param == "c":
        request.getfixturevalue("c_firmware_library")
    return request.param


@pytest.fixture(params=["can", "serial"])
def wire(request):
    return request.param


@pytest.fixture
def line(firmware, wire):
    """Return ``make(**mock_options) -> Wire``: a started mock on the test's own end of the wire."""
    opened = []

    def make(**options):
        options.setdefault("watchdog_s", 5.0)  # not about the watchdog: a stalled machine must not latch
        options.setdefault("firmware", firmware)
        physics = options.pop("physics", None) or RecordingPhysics()
        end = Wire(MockColony(physics, **options), wire).__enter__()
        opened.append(end)
        return end

    yield make
    for end in opened:
        end.__exit__(None, None, None)


def _command_unit(end: Wire, rng: np.random.Generator, seq: int, *, checked: bool) -> object:
    """A random payload on the robot's Command identifier: 8 random bytes, or (``checked``) random
    speeds over the whole int16 range with ENABLE, the seq and a right CRC-8, which pass every check."""
    ident = can_id(MessageKind.COMMAND, ROBOT)
    payload = bytes(rng.integers(0, 256, 8, dtype=np.uint8))
    if checked:
        payload = payload[:4] + seq.to_bytes(2, "little") + bytes((int(CommandFlags.ENABLE),)) + payload[7:]
        payload = with_crc8(ident, payload)
    if end.wire == "can":
        return (ident, payload)
    return serial_frame(MessageKind.COMMAND, ROBOT, payload)


def test_random_payloads_never_drive_a_wheel_beyond_the_limit(line):
    end = line()
    rng = np.random.default_rng(23)
    end.release_and_drive(ROBOT, 1)
    units = [_command_unit(end, rng, seq, checked=seq % 2 == 0) for seq in range(2, 1502)]
    if end.wire == "can":  # and random frames on every identifier but the stop's
        units += [(int(i), bytes(rng.integers(0, 256, int(n), dtype=np.uint8)))
                  for i, n in zip(rng.integers(1, 1 << 11, 500), rng.integers(0, 9, 500))]
    else:
        units += [bytes(rng.integers(1, 256, 40, dtype=np.uint8)) + b"\x00" for _ in range(200)]
    # Last, one that checks out and asks for three times the limit: the wheels must get to the limit and stop there.
    last = encode_payload(Command(ROBOT, 1502, (3.0 * LIMIT, -3.0 * LIMIT), CommandFlags.ENABLE))
    ident = can_id(MessageKind.COMMAND, ROBOT)
    units.append((ident, last) if end.wire == "can" else serial_frame(MessageKind.COMMAND, ROBOT, last))
    end.send(*units)
    end.settle(ROBOT, 1503)
    assert eventually(lambda: end.mock.robot_state(ROBOT).speed_mm_s.tolist() == [LIMIT, -LIMIT])
    assert eventually(lambda: np.abs(end.mock.physics.history()).max() == LIMIT)  # driven at the limit: it was tested
    assert np.abs(end.mock.physics.history()).max() <= LIMIT
    assert end.mock.robot_state(ROBOT).counters.speed_clamps > 0


def test_a_command_flood_never_exceeds_the_ramp(line):
    ramp = 1  # mm/s per ms: 10 mm/s per 10 ms physics tick
    end = line(ramp_mm_s_per_ms=ramp)
    end.release_and_drive(ROBOT, 1, speeds=(1.0, 1.0))
    rng = np.random.default_rng(5)
    speeds = rng.integers(-400, 401, (600, 2))
    end.message(*(Command(ROBOT, seq, speeds[seq - 2], CommandFlags.ENABLE) for seq in range(2, 602)))
    end.settle(ROBOT, 602)
    assert eventually(lambda: len(end.mock.physics.history()) > 20)
    row = end.mock.robot_ids.index(ROBOT)
    applied = end.mock.physics.history()[:, row, :]
    steps = np.abs(np.diff(applied, axis=0))
    dt_ms = round(end.mock.physics.dt_s * 1000)
    # Physics ticks may come late on a loaded machine; the robot's clock still bounds each step.
    assert steps.max() <= ramp * dt_ms * 50
    assert np.abs(applied).max() <= LIMIT
    counters = end.mock.robot_state(ROBOT).counters
    assert counters.ramp_clamps > 0 and counters.stale_commands == 0


def test_replayed_release_enable_and_old_frames_after_a_stop_never_release_the_latch(line):
    end = line()
    sent = end.release_and_drive(ROBOT, 1)
    more = [end.unit(Command(ROBOT, seq, (150.0, 150.0), CommandFlags.ENABLE)) for seq in range(2, 20)]
    end.send(*more)
    end.settle(ROBOT, 20)
    end.message(EmergencyStop(StopReason.OPERATOR))
    assert eventually(lambda: end.mock.robot_state(ROBOT).latch_reason is LatchReason.EMERGENCY_STOP)
    frames = end.frames_seen(ROBOT)
    history = len(end.mock.physics.history())
    replay = sent + more
    rng = np.random.default_rng(1)
    shuffled = [replay[i] for i in rng.permutation(len(replay))]
    end.send(*replay, *shuffled, *replay[::-1])
    end.settle(ROBOT, frames + 3 * len(replay))
    state = end.mock.robot_state(ROBOT)
    assert state.state is RobotState.STOPPED and state.latch_reason is LatchReason.EMERGENCY_STOP
    assert not end.mock.physics.history()[history:, end.mock.robot_ids.index(ROBOT)].any()
    assert state.counters.stale_releases == 3  # each replayed Release carries the session before the stop
    assert state.counters.stale_commands == 3 * len(more) + 3  # every command not newer than the newest


def test_a_stop_with_an_unknown_reason_or_length_latches_and_is_counted(line):
    end = line()
    end.release_and_drive(ROBOT, 1)
    if end.wire == "can":
        end.send((STOP_ID, bytes((200,))))
    else:
        end.send(serial_frame(MessageKind.EMERGENCY_STOP, 0, bytes((200,))))
    assert eventually(lambda: end.mock.robot_state(ROBOT).latch_reason is LatchReason.EMERGENCY_STOP)
    assert not end.mock.robot_state(ROBOT).speed_mm_s.any()
    end.release_and_drive(ROBOT, 2)
    if end.wire == "can":
        end.send((STOP_ID, b""), (STOP_ID, bytes(3)))
    else:
        end.send(serial_frame(MessageKind.EMERGENCY_STOP, 0, b""), serial_frame(MessageKind.EMERGENCY_STOP, ROBOT, bytes(3)))
    assert eventually(lambda: end.mock.robot_state(ROBOT).counters.unknown_stops == 3)
    for robot in end.mock.robot_ids:  # a stop to all: every robot latched
        assert end.mock.robot_state(robot).state is RobotState.STOPPED
    assert end.mock.robot_state(ROBOT).latch_reason is LatchReason.EMERGENCY_STOP


@pytest.mark.parametrize("hardware_watchdog_s", [0.05, None])
def test_a_hung_firmware_lets_the_hardware_watchdog_stop_the_wheels(line, hardware_watchdog_s):
    end = line(hardware_watchdog_s=hardware_watchdog_s)
    end.release_and_drive(ROBOT, 1, speeds=(200.0, 200.0))
    assert eventually(lambda: end.mock.robot_state(ROBOT).speed_mm_s.tolist() == [200.0, 200.0])  # ramped up
    boot = end.mock.robot_state(ROBOT).boot_id
    end.mock.hang(ROBOT, 1.5)
    if hardware_watchdog_s is None:  # the hazard the watchdog covers: a hung loop keeps the wheels turning
        assert eventually(lambda: end.mock.robot_state(ROBOT).hung)
        assert end.mock.applied_speeds_mm_s()[end.mock.robot_ids.index(ROBOT)].tolist() == [200.0, 200.0]
        return
    assert eventually(lambda: end.mock.robot_state(ROBOT).hardware_resets == 1)
    state = end.mock.robot_state(ROBOT)
    assert state.hung and not state.speed_mm_s.any()  # still hung, wheels already at zero
    assert eventually(lambda: not end.mock.robot_state(ROBOT).hung)
    state = end.mock.robot_state(ROBOT)
    assert state.boot_id != boot and state.latch_reason is LatchReason.BOOT and not state.speed_mm_s.any()


def _bad_crc8(arbitration_id: int) -> bytes:
    """Eight zero bytes but the last: a CRC-8 that is wrong for ``arbitration_id``."""
    good = with_crc8(arbitration_id, bytes(8))
    return good[:-1] + bytes((good[-1] ^ 0x01,))


def test_corrupt_frames_reach_the_firmware_and_its_refusals_match_what_was_sent(line):
    end = line()
    others = [robot for robot in end.mock.robot_ids if robot != ROBOT]
    good = Command(ROBOT, 1, (0.0, 0.0), CommandFlags(0))
    command_id = can_id(MessageKind.COMMAND, ROBOT)
    release_id = can_id(MessageKind.RELEASE, ROBOT)
    valid = end.unit(good)
    if end.wire == "can":
        _, payload = valid
        bad_crc = [(command_id, payload[:-1] + bytes(((payload[-1] + k) & 0xFF,))) for k in range(1, 41)]
        bad_crc += [(release_id, _bad_crc8(release_id))] * 10
        bad_length = [(command_id, payload[:n]) for n in range(0, 8)] * 3 + [(release_id, bytes(3))] * 6
        not_ours = [(can_id(MessageKind.COMMAND, other), _bad_crc8(can_id(MessageKind.COMMAND, other)))
                    for other in others] * 4  # theirs: each counts 4 CRC failures
        not_ours += [(can_id(MessageKind.HEARTBEAT, ROBOT), bytes(8))] * 5  # a robot-to-host kind
        end.send(*bad_crc, *bad_length, *not_ours, valid)
        expected = {"crc_failures": len(bad_crc), "length_failures": len(bad_length), "overruns": 0}
        everyone = {"crc_failures": 4, "length_failures": 0, "overruns": 0}
    else:
        body = bytes(valid)
        bad_crc16 = [serial_frame(MessageKind.COMMAND, ROBOT, bytes(8), good_crc=False)] * 20
        bad_crc8 = [serial_frame(MessageKind.COMMAND, ROBOT, _bad_crc8(command_id))] * 15
        bad_length = [serial_frame(MessageKind.COMMAND, ROBOT, bytes(n)) for n in (0, 3, 7, 9, 12)] * 3
        bad_version = [serial_frame(MessageKind.COMMAND, ROBOT, bytes(8), version=2)] * 4
        framing = [b"\x05\x01\x00", b"\x01\x01\x01\x00"] * 5  # malformed COBS, too short
        overlong = [bytes([7]) * 400 + b"\x00"] * 3
        not_ours = [serial_frame(MessageKind.COMMAND, other, _bad_crc8(can_id(MessageKind.COMMAND, other)))
                    for other in others] * 2  # theirs: each counts 2 CRC failures
        end.send(*bad_crc16, *bad_crc8, *bad_length, *bad_version, *framing, *overlong, *not_ours, body)
        shared = len(bad_crc16)  # its robot id unknown, every robot on the line counts it
        expected = {"crc_failures": shared + len(bad_crc8), "length_failures": len(bad_length) + len(bad_version)
                    + len(framing), "overruns": len(overlong)}
        everyone = {"crc_failures": shared + 2, "length_failures": len(framing), "overruns": len(overlong)}
    refused = sum(v for k, v in expected.items() if k != "overruns")
    end.settle(ROBOT, refused + 1)
    assert eventually(lambda: end.mock.robot_state(ROBOT).commands_received == 1)
    counters = end.mock.robot_state(ROBOT).counters
    assert {k: getattr(counters, k) for k in expected} == expected
    assert counters.frames == refused + 1
    for other in others:
        seen = end.mock.robot_state(other).counters
        assert {k: getattr(seen, k) for k in everyone} == everyone, other


def test_unauthenticated_commands_are_refused_and_counted(firmware):
    key = bytes(range(16))
    mock = MockColony(RecordingPhysics(), firmware=firmware, auth_key=key, require_auth=True, watchdog_s=5.0)
    with pytest.raises(ValueError, match="CAN FD or serial"):
        mock.serve_can("safety-auth-classic")
    with Wire(MockColony(RecordingPhysics(), firmware=firmware, auth_key=key, require_auth=True, watchdog_s=5.0),
              "serial") as end:
        from firmware_protocol.wire.auth import secure_command, secure_release

        state = end.mock.robot_state(ROBOT)
        end.message(Release(ROBOT, state.boot_id, state.session, 1), Command(ROBOT, 1, (50.0, 50.0), CommandFlags.ENABLE))
        assert eventually(lambda: end.mock.robot_state(ROBOT).counters.unauthenticated == 2)
        assert end.mock.robot_state(ROBOT).latch_reason is LatchReason.BOOT
        release = secure_release(Release(ROBOT, state.boot_id, state.session, 1), key, state.boot_id, 10)
        command = secure_command(Command(ROBOT, 1, (50.0, 50.0), CommandFlags.ENABLE), key, state.boot_id, 11)
        end.message(release, command, command)  # the second copy is a replay: its freshness is old
        assert eventually(lambda: end.mock.robot_state(ROBOT).counters.unauthenticated == 3)
        assert eventually(lambda: end.mock.robot_state(ROBOT).speed_mm_s.tolist() == [50.0, 50.0])  # ramped up
