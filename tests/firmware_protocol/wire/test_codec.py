"""Payload codec: golden vectors both ways, hand-computed bytes, round trips, invalid payloads."""

from collections import Counter

import pytest
from hypothesis import given

from firmware_protocol import (
    Command,
    DecodeError,
    EncodeError,
    MessageKind,
    Odometry,
    OutOfRange,
    SensorLow,
    UnknownMessageError,
    decode_payload,
    encode_payload,
    layout,
)
from firmware_protocol.wire.crc import crc8
from firmware_protocol.wire.schema import SCHEMA_HASH, PROTOCOL_VERSION, Role, can_id, checksum_input
from firmware_protocol.codegen.vectors import load_vectors, message_from_json

from protocol_strategies import PROPERTY, messages

VECTORS = load_vectors()
CASES = {case["name"]: case for case in VECTORS["cases"]}


def test_golden_vectors_belong_to_this_schema():
    assert (VECTORS["protocol_version"], VECTORS["schema_hash"]) == (PROTOCOL_VERSION, SCHEMA_HASH), (
        "the layout changed: review the new bytes, then `python -m firmware_protocol.generate --golden`"
    )


def test_golden_vectors_cover_every_kind_at_zero_max_and_typical():
    for kind in MessageKind:
        for variant in ("zero", "max", "typical"):
            assert any(c["kind"] == kind.name and c["name"].endswith(variant) for c in VECTORS["cases"]), (kind, variant)
    signed = [k for k in MessageKind if any(f.wire.signed for f in layout(k).fields)]
    for kind in signed:
        assert any(c["kind"] == kind.name and c["name"].endswith("min") for c in VECTORS["cases"]), kind


@pytest.mark.parametrize("name", sorted(CASES))
def test_golden_vector_encodes_to_its_bytes(name):
    case = CASES[name]
    message = message_from_json(case["kind"], case["message"])
    assert encode_payload(message).hex() == case["can"]["data"]


@pytest.mark.parametrize("name", sorted(CASES))
def test_golden_bytes_decode_to_their_message(name):
    case = CASES[name]
    decoded = decode_payload(MessageKind[case["kind"]], case["robot_id"], bytes.fromhex(case["can"]["data"]))
    assert decoded == message_from_json(case["kind"], case["message"])


def test_command_bytes_by_hand():
    # left 100 = 0x0064, right -100 = 0xFF9C, seq 5, flags ENABLE; little-endian; then the CRC-8/AUTOSAR
    # of identifier 0x021 (21 00) and those 7 bytes.
    body = bytes([0x64, 0x00, 0x9C, 0xFF, 0x05, 0x00, 0x01])
    assert crc8(b"123456789") == 0xDF  # the catalogue check value of CRC-8/AUTOSAR
    assert encode_payload(Command(1, 5, (100, -100))) == body + bytes([crc8(bytes([0x21, 0x00]) + body)])


def test_odometry_bytes_by_hand():
    # seq 0x1234, then i24 travel 1000 = 0x0003E8 and -2 = 0xFFFFFE, little-endian.
    payload = encode_payload(Odometry(4, 0x1234, (1000.0, -2.0)))
    assert payload == bytes([0x34, 0x12, 0xE8, 0x03, 0x00, 0xFE, 0xFF, 0xFF])


def test_sensor_low_bytes_by_hand():
    # seq 7 in bits 0..15, then 12-bit ranges 4095 (NO_ECHO), 2, 3, 4 from bit 16.
    payload = encode_payload(SensorLow(2, 7, (0, 2, 3, 4), no_echo=1))
    assert payload == bytes([0x07, 0x00, 0xFF, 0x2F, 0x00, 0x03, 0x40, 0x00])


@PROPERTY
@given(messages)
def test_decode_of_encode_is_within_half_a_unit(message):
    decoded = decode_payload(message.kind, message.robot_id, encode_payload(message))
    assert type(decoded) is type(message)
    for name in message.__slots__:
        mine, theirs = getattr(message, name), getattr(decoded, name)
        if name in ("speed_mm_s", "range_mm", "travel_mm"):
            assert max(abs(float(a) - float(b)) for a, b in zip(mine, theirs)) <= 0.5
        else:
            assert mine == theirs, name


@PROPERTY
@given(messages)
def test_decoded_messages_encode_to_the_same_bytes(message):
    payload = encode_payload(message)
    assert encode_payload(decode_payload(message.kind, message.robot_id, payload)) == payload


def test_saturation_policy_clamps_and_counts_or_raises():
    command = Command(1, 0, (40000.0, -40000.0))
    with pytest.raises(EncodeError, match="left_speed_mm_s"):
        encode_payload(command)
    counts: Counter[str] = Counter()
    payload = encode_payload(command, policy=OutOfRange.SATURATE, saturated=counts)
    assert decode_payload(MessageKind.COMMAND, 1, payload).speed_mm_s.tolist() == [32767.0, -32768.0]
    assert counts == Counter({"Command.left_speed_mm_s": 1, "Command.right_speed_mm_s": 1})


def test_a_range_beyond_the_largest_distance_saturates_to_it_not_to_a_sentinel():
    counts: Counter[str] = Counter()
    payload = encode_payload(SensorLow(1, 0, (9999, 0, 0, 0)), policy=OutOfRange.SATURATE, saturated=counts)
    decoded = decode_payload(MessageKind.SENSOR_LOW, 1, payload)
    assert decoded.range_mm[0] == 4093.0 and decoded.no_echo == 0
    assert counts["SensorLow.range_0_mm"] == 1


def test_encoding_something_else_raises_encode_error():
    with pytest.raises(EncodeError):
        encode_payload("not a message")  # type: ignore[arg-type]


@pytest.mark.parametrize(
    ("kind", "payload", "error"),
    [
        (MessageKind.COMMAND, bytes(6), DecodeError),
        (MessageKind.COMMAND, bytes(8), DecodeError),
        (MessageKind.COMMAND, bytes([0, 0, 0, 0, 0, 0, 0x08]), DecodeError),  # undefined flag bit
        (MessageKind.HEARTBEAT, bytes(7) + bytes([0x05]), DecodeError),  # state 5 is no RobotState
        (MessageKind.SENSOR_HIGH, bytes(7) + bytes([0x10]), DecodeError),  # reserved nibble set
        (MessageKind.EMERGENCY_STOP, bytes([9]), DecodeError),  # no StopReason 9
        (99, bytes(8), UnknownMessageError),
    ],
)
def test_invalid_payloads_raise_decode_errors(kind, payload, error):
    with pytest.raises(error):
        decode_payload(kind, 1, payload)


def test_every_reserved_field_is_checked():
    for kind in MessageKind:
        for f in layout(kind).fields:
            if f.role is Role.RESERVED:
                payload = (1 << f.start).to_bytes(layout(kind).length, "little")
                if layout(kind).checksum is not None:  # a correct CRC-8, so the reserved bit is what fails
                    payload = payload[:-1] + bytes((crc8(checksum_input(can_id(kind, 1), payload)),))
                with pytest.raises(DecodeError, match="reserved"):
                    decode_payload(kind, 1, payload)


@pytest.mark.parametrize(("kind", "robot_id"), [(MessageKind.COMMAND, 0), (MessageKind.COMMAND, 32),
                                                (MessageKind.COMMAND, "1"), (MessageKind.EMERGENCY_STOP, 3)])
def test_a_robot_id_that_cannot_send_the_kind_is_a_decode_error(kind, robot_id):
    with pytest.raises(DecodeError, match="robot id"):
        decode_payload(kind, robot_id, bytes(layout(kind).length))
