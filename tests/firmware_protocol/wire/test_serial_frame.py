"""Serial framing: golden frames, CRC on every bit, chunking, truncation, garbage and resync."""

import tracemalloc

import pytest
from hypothesis import given, strategies as st
from protocol_strategies import PROPERTY, messages, on_the_wire

from firmware_protocol import (
    MAX_FRAME_LENGTH,
    ChecksumError,
    Command,
    DecodeError,
    DropReason,
    EncodeError,
    ProtocolError,
    SerialDecoder,
    UnknownMessageError,
    VersionMismatchError,
    decode_frame,
    encode_frame,
)
from firmware_protocol.wire.cobs import cobs_decode, cobs_encode
from firmware_protocol.wire.crc import crc8, crc16
from firmware_protocol.wire.schema import PROTOCOL_VERSION
from firmware_protocol.codegen.vectors import load_vectors, message_from_json

COMMAND = Command(2, 9, (150.0, -150.0))


def _reframe(raw: bytes) -> bytes:
    return cobs_encode(raw + crc16(raw).to_bytes(2, "big"))


@pytest.mark.parametrize("case", load_vectors()["cases"], ids=lambda c: c["name"])
def test_golden_frames_both_ways(case):
    message = message_from_json(case["kind"], case["message"])
    wire = bytes.fromhex(case["serial"]["bytes"])
    assert encode_frame(message, frame_seq=case["serial"]["frame_seq"]) == wire
    frame = decode_frame(wire[:-1])
    assert (frame.frame_seq, frame.message) == (case["serial"]["frame_seq"], message)


def test_frame_layout_by_hand():
    raw = cobs_decode(encode_frame(COMMAND, frame_seq=0x0102)[:-1])
    assert raw[:5] == bytes([PROTOCOL_VERSION, 1, 2, 0x02, 0x01])
    assert raw[5:-3] == bytes([0x96, 0x00, 0x6A, 0xFF, 0x09, 0x00, 0x01])
    assert raw[-3] == crc8(bytes([0x22, 0x00]) + raw[5:-3])  # the payload's own CRC-8, as on CAN
    assert int.from_bytes(raw[-2:], "big") == crc16(raw[:-2])


def test_frame_seq_is_range_checked():
    with pytest.raises(EncodeError, match="frame_seq"):
        encode_frame(COMMAND, frame_seq=65536)


@pytest.mark.parametrize(
    ("raw", "error"),
    [
        (bytes([PROTOCOL_VERSION + 1, 1, 2, 0, 0]) + bytes(8), VersionMismatchError),
        (bytes([PROTOCOL_VERSION, 42, 2, 0, 0]) + bytes(8), UnknownMessageError),
        (bytes([PROTOCOL_VERSION, 1, 0, 0, 0]) + bytes(8), UnknownMessageError),  # command to the broadcast id
        (bytes([PROTOCOL_VERSION, 1, 2, 0, 0]) + bytes(7), DecodeError),
        (bytes([PROTOCOL_VERSION, 1, 1, 0, 0]) + bytes(8), ChecksumError),  # the command's CRC-8 (zeros: 0x7B)
        (bytes([PROTOCOL_VERSION, 1, 2, 0]), DecodeError),
    ],
)
def test_frames_with_a_valid_crc_but_bad_contents_raise_the_matching_error(raw, error):
    with pytest.raises(error):
        decode_frame(_reframe(raw))


@PROPERTY
@given(messages, st.integers(0, 0xFFFF))
def test_every_single_bit_flip_of_a_frame_is_caught_by_the_crc(message, frame_seq):
    raw = cobs_decode(encode_frame(message, frame_seq=frame_seq)[:-1])
    for bit in range(8 * len(raw)):
        flipped = bytearray(raw)
        flipped[bit // 8] ^= 1 << (bit % 8)
        # A flip in the kind byte may name a kind of another length: refused by the length, before the CRC.
        with pytest.raises(DecodeError if bit // 8 == 1 else ChecksumError):
            decode_frame(cobs_encode(flipped))


@pytest.mark.parametrize("zeros", [1, 2, 3, 8])
def test_zero_bytes_appended_after_the_crc_are_refused_by_the_length_check(zeros):
    raw = cobs_decode(encode_frame(COMMAND, frame_seq=4)[:-1])
    # Without a final XOR a CRC-16 checks M + crc(M) + 00 00 too: only the length tells it apart.
    assert crc16(raw + bytes(zeros)[:zeros - 2]) == int.from_bytes(bytes(zeros)[-2:], "big") or zeros < 2
    padded = cobs_encode(raw + bytes(zeros))
    with pytest.raises(DecodeError, match="payload must be 8 bytes"):
        decode_frame(padded)
    decoder = SerialDecoder()
    assert decoder.feed(padded + b"\x00") == []
    assert decoder.dropped == {DropReason.LENGTH: 1}


@PROPERTY
@given(messages, st.integers(0, 0xFFFF))
def test_every_single_bit_flip_on_the_wire_is_dropped_and_counted(message, frame_seq):
    wire = encode_frame(message, frame_seq=frame_seq)
    trailer = encode_frame(COMMAND, frame_seq=1)
    for bit in range(8 * len(wire)):
        flipped = bytearray(wire)
        flipped[bit // 8] ^= 1 << (bit % 8)
        decoder = SerialDecoder()
        delivered = decoder.feed(bytes(flipped) + trailer + trailer)
        # A flipped delimiter glues the next frame to this one; both are lost, the one after survives.
        assert delivered == [COMMAND] * (1 if bit // 8 == len(wire) - 1 else 2)
        assert sum(decoder.dropped.values()) >= 1


@PROPERTY
@given(st.lists(messages, min_size=1, max_size=6), st.data())
def test_any_chunking_of_a_stream_delivers_every_message_in_order(batch, data):
    stream = b"".join(encode_frame(m, frame_seq=i) for i, m in enumerate(batch))
    cuts = sorted(data.draw(st.lists(st.integers(0, len(stream)), max_size=10)))
    decoder = SerialDecoder()
    delivered = []
    for start, end in zip([0, *cuts], [*cuts, len(stream)]):
        delivered += decoder.feed_frames(stream[start:end])
    assert [f.message for f in delivered] == [on_the_wire(m) for m in batch]
    assert [f.frame_seq for f in delivered] == list(range(len(batch)))
    assert not decoder.dropped and decoder.pending == 0


@PROPERTY
@given(st.lists(messages, min_size=1, max_size=4), st.data())
def test_a_truncated_stream_delivers_exactly_the_complete_frames(batch, data):
    frames = [encode_frame(m) for m in batch]
    stream = b"".join(frames)
    cut = data.draw(st.integers(0, len(stream)))
    decoder = SerialDecoder()
    delivered = decoder.feed(stream[:cut])
    complete = 0
    while complete < len(frames) and len(b"".join(frames[: complete + 1])) <= cut:
        complete += 1
    assert delivered == [on_the_wire(m) for m in batch[:complete]]
    assert not decoder.dropped
    decoder.reset()
    assert decoder.feed(frames[0]) == [on_the_wire(batch[0])]


def test_garbage_before_a_frame_is_dropped_once_and_the_frame_survives():
    decoder = SerialDecoder()
    wire = encode_frame(COMMAND)
    assert decoder.feed(b"\x13\x37\xff\x00" + wire) == [COMMAND]
    assert sum(decoder.dropped.values()) == 1


def test_buffer_is_capped_and_the_decoder_resynchronises_at_the_next_delimiter():
    decoder = SerialDecoder()
    assert decoder.feed(b"\x01" * (MAX_FRAME_LENGTH * 10)) == []
    assert decoder.pending <= MAX_FRAME_LENGTH
    assert decoder.feed(b"\x01" * 100 + b"\x00" + encode_frame(COMMAND)) == [COMMAND]
    assert decoder.dropped == {DropReason.TOO_LONG: 1}


def _peak_bytes_of(work) -> int:
    tracemalloc.start()
    try:
        work()
        return tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()


@pytest.mark.parametrize("filler", [b"\x00", b"\x01"], ids=["delimiters", "garbage"])
def test_a_large_chunk_costs_no_memory_beyond_one_frame(filler):
    # 10 MB of delimiters (empty frames) or of bytes with no delimiter: the decoder holds one
    # frame at most, so nothing proportional to the chunk may be allocated.
    chunk = filler * 10_000_000 + encode_frame(COMMAND)
    decoder = SerialDecoder()
    delivered = []
    peak = _peak_bytes_of(lambda: delivered.extend(decoder.feed(chunk)))
    assert peak < 1 << 20
    assert delivered == ([COMMAND] if filler == b"\x00" else [])
    assert decoder.dropped == ({} if filler == b"\x00" else {DropReason.TOO_LONG: 1})
    assert decoder.feed(encode_frame(COMMAND)) == [COMMAND]


def test_empty_frames_are_ignored_and_foreign_robots_are_counted():
    decoder = SerialDecoder(robot_ids=[1])
    assert decoder.feed(b"\x00\x00" + encode_frame(COMMAND) + b"\x00") == []
    assert decoder.dropped == {DropReason.FOREIGN_ROBOT: 1}


def test_corrupted_frame_is_counted_as_a_checksum_drop():
    wire = bytearray(encode_frame(COMMAND))
    wire[3] ^= 0x40
    decoder = SerialDecoder()
    assert decoder.feed(bytes(wire)) == []
    assert decoder.dropped == {DropReason.CHECKSUM: 1}


def test_other_version_is_counted_as_a_version_drop():
    decoder = SerialDecoder()
    decoder.feed(_reframe(bytes([7, 1, 2, 0, 0]) + bytes(8)) + b"\x00")
    assert decoder.dropped == {DropReason.VERSION: 1}


@PROPERTY
@given(st.binary(max_size=300))
def test_random_bytes_never_raise_from_the_stream_decoder(noise):
    decoder = SerialDecoder()
    decoder.feed(noise)
    assert decoder.pending <= MAX_FRAME_LENGTH
    try:
        decode_frame(noise)
    except ProtocolError:
        pass
