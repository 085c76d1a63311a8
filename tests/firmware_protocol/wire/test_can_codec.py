"""CAN: identifiers and priority, exact lengths, the counting decoder and python-can messages."""

import can
import numpy as np
import pytest
from hypothesis import given, strategies as st
from protocol_strategies import PROPERTY, messages

from firmware_protocol import (
    CanDecoder,
    ChecksumError,
    Command,
    CommandFlags,
    DecodeError,
    DropReason,
    EmergencyStop,
    Heartbeat,
    MessageKind,
    ProtocolError,
    RobotState,
    SensorReport,
    UnknownMessageError,
    can_id,
    decode_can,
    encode_can,
    layout,
    to_can_message,
)
from firmware_protocol.codegen.vectors import load_vectors, message_from_json
from firmware_protocol.wire.crc import crc8
from firmware_protocol.wire.schema import checksum_input


def test_emergency_stop_has_the_lowest_identifier_of_all():
    stop_id, _ = encode_can(EmergencyStop())
    assert stop_id == 0x000
    others = [can_id(kind, robot) for kind in MessageKind if kind is not MessageKind.EMERGENCY_STOP for robot in range(1, 32)]
    assert min(others) > stop_id


def test_commands_win_arbitration_over_sensor_traffic_and_heartbeats():
    assert max(can_id(MessageKind.COMMAND, r) for r in range(1, 32)) < min(
        can_id(kind, r) for kind in MessageKind if kind > MessageKind.COMMAND for r in range(1, 32)
    )


def test_identifier_carries_kind_and_robot():
    assert encode_can(Command(3, 0, (0, 0)))[0] == 0x023
    assert encode_can(Heartbeat(8, RobotState.IDLE))[0] == 0x0C8


@pytest.mark.parametrize("case", load_vectors()["cases"], ids=lambda c: c["name"])
def test_golden_frames_both_ways(case):
    message = message_from_json(case["kind"], case["message"])
    assert encode_can(message) == (case["can"]["id"], bytes.fromhex(case["can"]["data"]))
    assert decode_can(case["can"]["id"], bytes.fromhex(case["can"]["data"]), is_fd=case["can"]["fd"]) == message


@pytest.mark.parametrize(
    ("arbitration_id", "data", "is_fd", "error"),
    [
        (0x7FF, bytes(8), False, UnknownMessageError),  # kind code 63
        (0x001, bytes(1), False, UnknownMessageError),  # emergency stop id with robot bits
        (0x020, bytes(8), False, UnknownMessageError),  # command to broadcast id
        (0x800, bytes(8), False, UnknownMessageError),  # not 11 bits
        (-1, bytes(8), False, UnknownMessageError),
        (0x021, bytes(7), False, DecodeError),  # command one byte short
        (0x021, bytes(9), False, DecodeError),  # command one byte long
        (0x021, bytes(8), False, ChecksumError),  # zeros do not check: the CRC-8 has a final XOR
        (0x081, bytes(16), False, DecodeError),  # FD-only report on classic CAN
        (0x021, bytes(12), True, DecodeError),
    ],
)
def test_decode_can_rejects_with_the_matching_error(arbitration_id, data, is_fd, error):
    with pytest.raises(error):
        decode_can(arbitration_id, data, is_fd=is_fd)


def test_decoder_drops_foreign_unknown_and_malformed_frames_and_counts_them():
    decoder = CanDecoder(robot_ids=range(1, 9))
    good_id, good = encode_can(Command(2, 1, (10, 10)))
    foreign_id, foreign = encode_can(Command(9, 1, (10, 10)))
    assert decoder.decode(good_id, good) == Command(2, 1, (10, 10))
    assert decoder.decode(foreign_id, foreign) is None
    assert decoder.decode(0x7E1, bytes(8)) is None
    assert decoder.decode(good_id, good[:-1]) is None
    assert decoder.decode(good_id, good[:-1] + bytes([good[-1] ^ 0x01])) is None  # CRC-8 broken
    bad_flags = good[:6] + b"\x80"
    assert decoder.decode(good_id, bad_flags + bytes([crc8(checksum_input(good_id, bad_flags + b"?"))])) is None
    assert decoder.decode(good_id, good, is_extended_id=True) is None
    assert decoder.decode(0, b"\x00") == EmergencyStop()
    assert decoder.decoded == 2
    assert decoder.dropped == {
        DropReason.FOREIGN_ROBOT: 1, DropReason.UNKNOWN_ID: 1, DropReason.LENGTH: 1,
        DropReason.INVALID: 1, DropReason.EXTENDED_ID: 1, DropReason.CHECKSUM: 1,
    }


def test_a_command_s_crc8_covers_its_identifier_so_another_robot_s_id_is_refused():
    arbitration_id, data = encode_can(Command(2, 1, (10, 10)))
    with pytest.raises(ChecksumError, match="CRC-8"):
        decode_can(arbitration_id + 1, data)  # the same bytes, as if for robot 3
    assert decode_can(arbitration_id, data) == Command(2, 1, (10, 10))


def test_every_single_bit_flip_of_a_command_payload_is_caught_by_its_crc8():
    arbitration_id, data = encode_can(Command(5, 300, (-120.0, 75.0), CommandFlags.ENABLE | CommandFlags.STOP))
    for bit in range(8 * len(data)):
        flipped = bytearray(data)
        flipped[bit // 8] ^= 1 << (bit % 8)
        with pytest.raises(ChecksumError):
            decode_can(arbitration_id, bytes(flipped))


def test_random_command_payloads_pass_the_crc8_about_once_in_256():
    rng = np.random.default_rng(7)
    trials = 20_000
    passed = sum(
        crc8(checksum_input(0x021, payload)) == payload[-1]
        for payload in (rng.integers(0, 256, 8, dtype=np.uint8).tobytes() for _ in range(trials))
    )
    assert 30 <= passed <= 130  # 78 expected


@PROPERTY
@given(st.integers(-10, 0x900), st.binary(max_size=70), st.booleans())
def test_random_frames_raise_only_protocol_errors_and_the_decoder_never_raises(arbitration_id, data, is_fd):
    try:
        decode_can(arbitration_id, data, is_fd=is_fd)
    except ProtocolError:
        pass
    decoder = CanDecoder()
    result = decoder.decode(arbitration_id, data, is_fd=is_fd)
    assert (result is None) == (decoder.decoded == 0) == (sum(decoder.dropped.values()) == 1)


@PROPERTY
@given(messages)
def test_can_round_trip_through_python_can_messages(message):
    frame = to_can_message(message)
    assert frame.is_extended_id is False
    assert frame.is_fd == layout(message.kind).fd_only
    decoded = CanDecoder(range(1, 9)).decode_message(frame)
    assert decoded == decode_can(*encode_can(message), is_fd=frame.is_fd)


def test_remote_and_error_frames_are_dropped():
    decoder = CanDecoder()
    remote = can.Message(arbitration_id=0x021, is_remote_frame=True, dlc=7, is_extended_id=False)
    assert decoder.decode_message(remote) is None
    assert decoder.dropped[DropReason.REMOTE_FRAME] == 1


def test_fd_sensor_report_travels_as_one_16_byte_fd_frame():
    frame = to_can_message(SensorReport(4, 2, np.arange(7)))
    assert (frame.arbitration_id, frame.dlc, frame.is_fd, frame.bitrate_switch) == (0x084, 16, True, True)
