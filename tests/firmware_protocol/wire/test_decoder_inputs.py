"""Every public decoder takes only bytes-like data and int ids, and refuses the rest with DecodeTypeError."""

import tracemalloc
from array import array

import numpy as np
import pytest

from firmware_protocol import (
    CanDecoder,
    Command,
    DecodeError,
    MessageKind,
    SerialDecoder,
    decode_can,
    decode_frame,
    decode_payload,
    encode_can,
    encode_frame,
    encode_payload,
)
from firmware_protocol.errors import DecodeTypeError
from firmware_protocol.wire.schema import PROTOCOL_VERSION
from firmware_protocol.wire.cobs import cobs_decode

COMMAND = Command(2, 9, (150.0, -150.0))
PAYLOAD = encode_payload(COMMAND)
CAN_ID = encode_can(COMMAND)[0]
WIRE = encode_frame(COMMAND, frame_seq=3)

DECODERS = {
    "decode_payload": lambda data: decode_payload(MessageKind.COMMAND, 2, data),
    "decode_can": lambda data: decode_can(CAN_ID, data),
    "CanDecoder.decode": lambda data: CanDecoder().decode(CAN_ID, data),
    "decode_frame": decode_frame,
    "SerialDecoder.feed": lambda data: SerialDecoder().feed(data),
    "SerialDecoder.feed_frames": lambda data: SerialDecoder().feed_frames(data),
    "cobs_decode": cobs_decode,
}
NOT_BYTES = [7, 0, -1, 2**63, 10**8, True, None, 1.5, "abc", [0] * 7, (1, 2), np.zeros(7, np.uint8), {1: 2}]


@pytest.mark.parametrize("decoder", DECODERS.values(), ids=DECODERS.keys())
@pytest.mark.parametrize("data", NOT_BYTES, ids=lambda d: type(d).__name__ + repr(d)[:12])
def test_every_decoder_refuses_data_that_is_not_bytes_like(decoder, data):
    with pytest.raises(DecodeTypeError, match=rf"bytes, bytearray or memoryview, got {type(data).__name__}"):
        decoder(data)


def test_the_refusal_is_a_decode_error_and_a_type_error():
    for builtin in (DecodeError, TypeError):
        with pytest.raises(builtin):
            decode_can(CAN_ID, 7)


def test_an_int_given_as_can_data_is_not_taken_as_a_length():
    # bytes(7) is seven zero bytes: a valid all-zero Command if the int were accepted.
    with pytest.raises(DecodeTypeError, match="int"):
        decode_can(CAN_ID, len(PAYLOAD))
    with pytest.raises(DecodeTypeError):
        decode_payload(MessageKind.COMMAND, 2, len(PAYLOAD))


def test_a_huge_int_fed_to_the_serial_decoder_allocates_nothing():
    decoder = SerialDecoder()
    tracemalloc.start()
    try:
        with pytest.raises(DecodeTypeError):
            decoder.feed(10**8)
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert peak < 1 << 20
    assert decoder.pending == 0 and not decoder.dropped


@pytest.mark.parametrize("wrap", [bytes, bytearray, memoryview], ids=lambda w: w.__name__)
def test_bytes_bytearray_and_memoryview_are_accepted_by_every_decoder(wrap):
    assert decode_payload(MessageKind.COMMAND, 2, wrap(PAYLOAD)) == COMMAND
    assert decode_can(CAN_ID, wrap(PAYLOAD)) == COMMAND
    assert CanDecoder().decode(CAN_ID, wrap(PAYLOAD)) == COMMAND
    assert decode_frame(wrap(WIRE[:-1])).message == COMMAND
    assert SerialDecoder().feed(wrap(WIRE)) == [COMMAND]
    assert cobs_decode(wrap(WIRE[:-1]))[:3] == bytes([PROTOCOL_VERSION, MessageKind.COMMAND, 2])


def test_a_memoryview_of_wider_items_is_read_as_its_bytes():
    words = array("H", [0] * 4)
    words.frombytes(PAYLOAD + b"\x00\x00")
    view = memoryview(words)[4:]  # 8 payload bytes + 2 padding bytes, seen as 5 u16 items
    with pytest.raises(DecodeError, match="8 bytes, got 10"):
        decode_payload(MessageKind.COMMAND, 2, view)


@pytest.mark.parametrize("robot_id", [True, False, 1.0, "1", None, np.int64(2)], ids=repr)
def test_decode_payload_refuses_a_robot_id_that_is_not_an_int(robot_id):
    # True == 1 and hash(True) == hash(1): a set lookup alone lets it through as robot 1.
    with pytest.raises(DecodeTypeError, match=rf"robot id must be an int, got {type(robot_id).__name__}"):
        decode_payload(MessageKind.COMMAND, robot_id, PAYLOAD)
    with pytest.raises(DecodeTypeError):
        decode_payload(MessageKind.EMERGENCY_STOP, robot_id, bytes(1))


@pytest.mark.parametrize("kind", [True, 1.0, "COMMAND", None], ids=repr)
def test_decode_payload_refuses_a_kind_that_is_not_an_int(kind):
    with pytest.raises(DecodeTypeError, match="message kind must be an int"):
        decode_payload(kind, 2, PAYLOAD)


def test_decode_payload_takes_a_plain_int_kind():
    assert decode_payload(1, 2, PAYLOAD) == COMMAND


@pytest.mark.parametrize("arbitration_id", [True, 33.0, "0x21", None, np.int64(0x22)], ids=repr)
def test_can_decoders_refuse_an_identifier_that_is_not_an_int(arbitration_id):
    with pytest.raises(DecodeTypeError, match="CAN identifier must be an int"):
        decode_can(arbitration_id, PAYLOAD)
    decoder = CanDecoder()
    with pytest.raises(DecodeTypeError):
        decoder.decode(arbitration_id, PAYLOAD)
    assert not decoder.dropped and decoder.decoded == 0


def test_the_counting_decoders_raise_for_a_caller_s_wrong_type_instead_of_counting_a_drop():
    can_decoder, serial_decoder = CanDecoder(), SerialDecoder()
    with pytest.raises(DecodeTypeError):
        can_decoder.decode(CAN_ID, "abc")
    with pytest.raises(DecodeTypeError):
        serial_decoder.feed("abc")
    assert not can_decoder.dropped and not serial_decoder.dropped
